"""Paired comparison of two ``coopfdi evaluate`` results on the same seeds (``coopfdi compare``).

Two policies evaluated on the same seeds meet the same robots with the same faults at the same
onsets, so their figures can be compared robot by robot: the episode-to-episode spread (how
many faults an episode draws, how hard its arena is) cancels out. :func:`compare` gives, for A
minus B, the difference of each figure and a 95 % interval from a paired bootstrap over episodes
(episodes drawn with replacement, the same draw for both policies):

* ``accuracy``: per fault class, ``healthy`` included, and ``all faulty``: the share of
  robot-episodes whose final diagnosis is exactly the fault (:attr:`RobotRecord.correct`).
* ``time_to_correct_s``: per class and ``overall``, over the robots that *both* policies diagnose
  right (:attr:`RobotRecord.time_to_correct_s`). The evaluate table's own figure is over the robots
  each policy gets right, so two policies of different accuracy are averaged over different
  robots there; here over the same ones.
* ``time_to_diagnosis_s``: per class and ``overall``, over every faulty robot whose fault began in
  the episode, an undiagnosed one counting until the episode's end
  (:attr:`RobotRecord.time_to_diagnosis_s`); the same robots for both by construction.
* ``episode_return``: the team's return per episode.

Each figure: ``{"n", "a", "b", "diff", "ci": [low, high]}`` (``n``: robots, or episodes for the
return); ``None`` values where no robot qualifies. Deterministic given ``seed``.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping

import numpy as np

from .records import FAULT_CLASSES, RobotRecord, fault_class

__all__ = ["compare", "format_comparison"]


def _episodes(result: object, name: str) -> list[list[RobotRecord]]:
    if not isinstance(result, Mapping):
        raise TypeError(
            f"{name}: expected an evaluate result (a mapping, as `coopfdi evaluate` writes it), "
            f"got {type(result).__name__}"
        )
    seeds = result.get("seeds")
    if not (isinstance(seeds, list) and len(seeds) == 2 and all(isinstance(x, int) for x in seeds)):
        raise ValueError(f"{name}: expected 'seeds', the first and last seed [S, S + N - 1], got {seeds!r}")
    records = result.get("records")
    if not isinstance(records, list) or not records or not all(isinstance(ep, list) for ep in records):
        raise ValueError(
            f"{name}: expected 'records', a non-empty list of episodes (lists of robot records), "
            f"got {type(records).__name__}"
        )
    return [[RobotRecord.from_dict(r) for r in ep] for ep in records]


def _check_same_robots(a: Mapping, b: Mapping, ea: list, eb: list) -> None:
    if a.get("seeds") != b.get("seeds") or len(ea) != len(eb):
        raise ValueError(
            f"compare: expected two evaluations on the same seeds, got seeds {a.get('seeds')} "
            f"({len(ea)} episodes) and {b.get('seeds')} ({len(eb)} episodes)"
        )
    for k, (pa, pb) in enumerate(zip(ea, eb)):
        if len(pa) != len(pb):
            raise ValueError(f"compare: episode {k} has {len(pa)} robots in A and {len(pb)} in B")
        for i, (ra, rb) in enumerate(zip(pa, pb)):
            if ra.fault != rb.fault or ra.onset_s != rb.onset_s:
                raise ValueError(
                    f"compare: episode {k}, robot {i}: expected the same fault in both, got "
                    f"{ra.fault!r} at {ra.onset_s} s in A and {rb.fault!r} at {rb.onset_s} s in B"
                )


class _Paired:
    """Per-episode sums of A's and B's values and of the count, for ratio-of-sums statistics."""

    def __init__(self, n_episodes: int):
        self.a, self.b, self.n = (np.zeros(n_episodes) for _ in range(3))

    def add(self, k: int, a: float, b: float) -> None:
        self.a[k] += a
        self.b[k] += b
        self.n[k] += 1

    def figure(self, draws: np.ndarray) -> dict:
        n = int(self.n.sum())
        if n == 0:
            return {"n": 0, "a": None, "b": None, "diff": None, "ci": [None, None]}
        a, b = self.a.sum() / n, self.b.sum() / n
        counts = self.n[draws].sum(axis=1)
        ok = counts > 0
        diffs = (self.a[draws].sum(axis=1)[ok] - self.b[draws].sum(axis=1)[ok]) / counts[ok]
        low, high = np.percentile(diffs, [2.5, 97.5])
        return {"n": n, "a": float(a), "b": float(b), "diff": float(a - b), "ci": [float(low), float(high)]}


def compare(a: Mapping, b: Mapping, resamples: int = 4000, seed: int = 0) -> dict:
    """A minus B on every figure, with paired bootstrap intervals (see the module docstring)."""
    for name, value, minimum in (("resamples", resamples, 100), ("seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
            raise ValueError(f"{name}: expected an int >= {minimum}, got {value!r}")
    ea, eb = _episodes(a, "A"), _episodes(b, "B")
    _check_same_robots(a, b, ea, eb)
    n_ep = len(ea)
    classes = list(FAULT_CLASSES)
    acc = {c: _Paired(n_ep) for c in classes + ["all faulty"]}
    ttc = {c: _Paired(n_ep) for c in classes[1:] + ["overall"]}
    ttd = {c: _Paired(n_ep) for c in classes[1:] + ["overall"]}
    ret = _Paired(n_ep)
    for k, (pa, pb) in enumerate(zip(ea, eb)):
        ret.add(k, sum(r.episode_return for r in pa), sum(r.episode_return for r in pb))
        for ra, rb in zip(pa, pb):
            cls = fault_class(ra.fault)
            acc[cls].add(k, ra.correct, rb.correct)
            if ra.fault is None:
                continue
            acc["all faulty"].add(k, ra.correct, rb.correct)
            ta, tb = ra.time_to_correct_s, rb.time_to_correct_s
            if ta is not None and tb is not None:
                for key in (cls, "overall"):
                    ttc[key].add(k, ta, tb)
            da, db = ra.time_to_diagnosis_s, rb.time_to_diagnosis_s
            if da is not None and db is not None:
                for key in (cls, "overall"):
                    ttd[key].add(k, da, db)
    draws = np.random.default_rng(int(seed)).integers(n_ep, size=(int(resamples), n_ep))
    return {
        "a": a.get("policy"),
        "b": b.get("policy"),
        "seeds": a.get("seeds"),
        "episodes": n_ep,
        "resamples": int(resamples),
        "accuracy": {c: p.figure(draws) for c, p in acc.items()},
        "time_to_correct_s": {c: p.figure(draws) for c, p in ttc.items()},
        "time_to_diagnosis_s": {c: p.figure(draws) for c, p in ttd.items()},
        "episode_return": ret.figure(draws),
    }


def _row(label: str, fig: dict, percent: bool = False) -> str:
    scale, digits = (100.0, 1) if percent else (1.0, 2)

    def f(v, signed=False):
        return "-" if v is None else f"{scale * v:{'+' if signed else ''}.{digits}f}"

    ci = "-" if fig["ci"][0] is None else f"[{f(fig['ci'][0], True)}, {f(fig['ci'][1], True)}]"
    return f"{label:34s} {fig['n']:5d} {f(fig['a']):>7s} {f(fig['b']):>7s} {f(fig['diff'], True):>7s}  {ci}"


def format_comparison(c: dict) -> str:
    """The comparison as a plain-text table."""
    lines = [
        f"coopfdi compare: A = {c['a']}, B = {c['b']}, {c['episodes']} episodes, seeds "
        f"{c['seeds'][0]}..{c['seeds'][1]}; A - B with 95 % paired bootstrap intervals "
        f"({c['resamples']} resamples of the episodes)",
        f"{'figure':34s} {'n':>5s} {'A':>7s} {'B':>7s} {'A - B':>7s}  interval",
    ]
    for cls, fig in c["accuracy"].items():
        lines.append(_row(f"accuracy, {cls} (%)", fig, percent=True))
    for cls, fig in c["time_to_correct_s"].items():
        lines.append(_row(f"time to correct, {cls} (s)", fig))
    for cls, fig in c["time_to_diagnosis_s"].items():
        lines.append(_row(f"time to diagnosis, {cls} (s)", fig))
    lines.append(_row("episode return (team)", c["episode_return"]))
    lines.append(
        "(time to correct: over the robots both diagnose right; time to diagnosis: over every faulty "
        "robot, an undiagnosed one counting until the episode's end)"
    )
    return "\n".join(lines)
