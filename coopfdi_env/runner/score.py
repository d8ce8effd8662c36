"""``coopfdi score``: any detector's per-step outputs against a dataset split's truth (docs/dataset.md).

A prediction file (Parquet or CSV) has one row per row of the split: ``episode``, ``robot``, ``t``
(s) or ``step``, ``detected`` (bool) and ``isolated`` (a fault name or code, empty / None / -1 for
none). :func:`score` reduces each robot's run (one episode, one robot) to its first detection, its
first isolation and its final isolation, with the layer-1 campaign's rules
(:func:`coopfdi_env.runner.metrics.layer1_summary`):

* a false alarm: the first detection before the onset, or any detection of a healthy robot;
* the detection delay: the first detection at or after the onset, minus the onset;
* a missed detection: a faulty robot never detected;
* the isolation: the isolated fault at the run's last step (the confusion matrix, the isolation
  accuracy); its time: the first isolation, at or after the onset, minus the onset, counted where
  the final isolation is right;

and counts false-alarm events (``detected`` rising while the robot is healthy: before its onset,
or all along) per hour of healthy operation.

The unseen split's robots may have a fault that is incipient or intermittent, or two faults
(its files' ``profile``, ``fault2``, ``onset2_s`` columns): the onset of a run is its earliest
fault's (the robot is healthy before it; delays count from it, whatever the profile: an
incipient fault's slow growth and an intermittent fault's off periods are the detector's to
bear), and the final isolation is right if it names any of the robot's faults. The confusion
matrix's rows stay the first fault's, so a two-fault run that named its second fault counts as
right off the diagonal; ``per_kind`` scores the runs by kind (abrupt, incipient, intermittent:
one fault of that profile; ``two_faults``). On the paper splits (one abrupt fault) these rules are
the campaign's, figure for figure. :func:`load_predictions` and :func:`load_truth` read
the files; every check raises a ``ValueError`` naming what was expected and what came.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from coopfdi_env.sim.faults import FAULTS, PROFILES

from .dataset_schema import DT_S, SETTINGS, SPLITS, _pyarrow, dataset_path
from .metrics import _stats

__all__ = ["CLASSES", "KINDS", "load_truth", "load_predictions", "score", "format_score"]

CLASSES = ("none", *FAULTS)  # truth rows and isolation columns: none, then the fault codes 0..
_TRUTH_COLUMNS = ("episode", "robot", "step", "t", "fault", "onset_s")
_EXTENDED_TRUTH = ("profile", "fault2", "onset2_s", "profile2")  # the unseen split's files (docs/dataset.md)
KINDS = ("abrupt", "incipient", "intermittent", "two_faults")  # per_kind: a run's profile, or two faults
_REFERENCE = {"detected": "l1_detected", "isolated": "l1_isolated"}


def load_truth(data: Path, split: str, setting: str | None = None, reference: bool = False) -> dict:
    """The truth columns of ``data/{setting}-{split}.parquet`` (``setting`` None: the one setting whose
    file for ``split`` is in ``data``), as arrays, with ``"setting"``; ``reference``: also the layer-1
    reference columns, as a prediction table (``"predictions"``). The unseen split's files add
    ``profile``, ``fault2``, ``onset2_s`` and ``profile2`` (the paper splits' have none of them)."""
    if split not in SPLITS:
        raise ValueError(f"--split: expected one of {', '.join(SPLITS)}, got {split!r}")
    data = Path(data)
    if setting is None:
        found = [s for s in SETTINGS if dataset_path(data, s, split).exists()]
        if len(found) != 1:
            raise ValueError(
                f"--data: expected one dataset file for split {split!r} in {str(data)!r} "
                f"({' or '.join(dataset_path(data, s, split).name for s in SETTINGS)}), got "
                + (f"{len(found)}: {', '.join(found)}; pass --setting" if found else "none")
            )
        setting = found[0]
    if setting not in SETTINGS:
        raise ValueError(f"--setting: expected one of {', '.join(SETTINGS)}, got {setting!r}")
    path = dataset_path(data, setting, split)
    if not path.exists():
        raise ValueError(f"--data: expected {path.name} in {str(data)!r} (coopfdi dataset --out), got no such file")
    _, pq = _pyarrow()
    names = set(pq.read_schema(path).names)
    extended = [c for c in _EXTENDED_TRUTH if c in names]
    cols = list(_TRUTH_COLUMNS) + extended + (list(_REFERENCE.values()) if reference else [])
    table = pq.read_table(path, columns=cols)
    out = {c: table.column(c).to_numpy() for c in (*_TRUTH_COLUMNS, *extended)}
    meta = table.schema.metadata or {}
    names = json.loads(meta.get(b"coopfdi.fault_names", json.dumps(list(FAULTS)).encode()))
    if tuple(names) != FAULTS:
        raise ValueError(f"{path.name}: expected the fault names {list(FAULTS)}, got {names} (another version?)")
    out["setting"] = setting
    if reference:
        out["predictions"] = {
            "episode": out["episode"],
            "robot": out["robot"],
            "step": out["step"],
            "detected": table.column("l1_detected").to_numpy(),
            "isolated": table.column("l1_isolated").to_numpy(),
        }
    return out


def load_predictions(path: Path) -> dict:
    """A prediction file's columns as arrays: Parquet (``.parquet``, ``.pq``) or CSV (anything else)."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"PREDICTIONS: expected a Parquet or CSV file, got {str(path)!r} (no such file)")
    pa, pq = _pyarrow()
    if path.suffix.lower() in (".parquet", ".pq"):
        table = pq.read_table(path)
    else:
        from pyarrow import csv

        options = csv.ConvertOptions(strings_can_be_null=True, column_types={"isolated": pa.string()})
        try:
            table = csv.read_csv(path, convert_options=options)
        except pa.ArrowInvalid as err:
            raise ValueError(f"PREDICTIONS: expected a CSV file with a header row, got {str(path)!r} ({err})") from None
    out = {}
    for name in table.column_names:
        col = table.column(name)
        out[name] = col.to_pylist() if pa.types.is_string(col.type) or pa.types.is_null(col.type) else col.to_numpy()
    return out


def _int_column(pred: dict, name: str) -> np.ndarray:
    raw = np.asarray(pred[name])
    if raw.dtype.kind not in "iu" and not (
        raw.dtype.kind == "f" and np.all(np.isfinite(raw)) and np.all(raw == np.round(raw))
    ):
        raise ValueError(
            f"predictions: column {name!r}: expected integers, got {raw.dtype} values like {raw[:3].tolist()}"
        )
    return raw.astype(np.int64)


def _isolated_codes(values) -> np.ndarray:
    """Fault codes (-1 none) from names or codes; empty, None, NaN and -1 are none."""
    arr = np.asarray(values, dtype=object) if isinstance(values, list) else np.asarray(values)
    if arr.dtype.kind in "iu":
        codes = arr.astype(np.int64)
    elif arr.dtype.kind == "f":
        codes = np.where(np.isnan(arr), -1, arr).astype(np.int64)
        if not np.all(np.isnan(arr) | (arr == np.round(arr))):
            raise ValueError("predictions: column 'isolated': expected fault names or integer codes, got fractions")
    else:
        index = {name: k for k, name in enumerate(FAULTS)}
        codes = np.empty(len(arr), dtype=np.int64)
        for r, v in enumerate(arr.tolist()):
            if (
                v is None
                or (isinstance(v, float) and math.isnan(v))
                or (isinstance(v, str) and v.strip() in ("", "none"))
            ):
                codes[r] = -1
            elif isinstance(v, str) and v.strip() in index:
                codes[r] = index[v.strip()]
            elif isinstance(v, str) and v.strip().lstrip("-").isdigit():
                codes[r] = int(v.strip())
            else:
                raise ValueError(
                    f"predictions: column 'isolated', row {r}: expected a fault name ({', '.join(FAULTS)}), "
                    f"a code -1..{len(FAULTS) - 1} or empty for none, got {v!r}"
                )
    bad = (codes < -1) | (codes >= len(FAULTS))
    if bad.any():
        r = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"predictions: column 'isolated', row {r}: expected a code -1..{len(FAULTS) - 1}, got {int(codes[r])}"
        )
    return codes


def _align(truth: dict, pred: dict, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(detected, isolated codes) in the truth's row order; a ValueError for any mismatch of rows."""
    missing = [c for c in ("episode", "robot", "detected", "isolated") if c not in pred]
    if "t" not in pred and "step" not in pred:
        missing.append("t (or step)")
    if missing:
        raise ValueError(
            f"predictions: expected columns episode, robot, t (or step), detected, isolated; missing "
            f"{', '.join(missing)} (got {', '.join(pred)})"
        )
    episode, robot = _int_column(pred, "episode"), _int_column(pred, "robot")
    if "step" in pred:
        step = _int_column(pred, "step")
    else:
        t = np.asarray(pred["t"], dtype=np.float64)
        step = np.rint(t / dt).astype(np.int64)
        off = np.abs(t - step * dt) > 1e-6
        if off.any():
            r = int(np.flatnonzero(off)[0])
            raise ValueError(f"predictions: column 't', row {r}: expected a multiple of {dt} s, got {float(t[r])!r}")
    det = np.asarray(pred["detected"])
    if det.dtype.kind == "b":
        detected = det
    elif det.dtype.kind in "iu" and np.isin(det, (0, 1)).all():
        detected = det.astype(bool)
    else:
        raise ValueError(
            f"predictions: column 'detected': expected booleans (or 0/1), got {det.dtype} values like "
            f"{det[:3].tolist() if det.ndim else det!r}"
        )
    iso = _isolated_codes(pred["isolated"])
    episodes = np.unique(truth["episode"])
    unknown = np.setdiff1d(np.unique(episode), episodes)
    if unknown.size:
        raise ValueError(
            f"predictions: expected the split's episodes {int(episodes[0])}..{int(episodes[-1])}, got episode "
            f"{int(unknown[0])}" + (f" and {unknown.size - 1} more unknown" if unknown.size > 1 else "")
        )
    absent = np.setdiff1d(episodes, np.unique(episode))
    if absent.size:
        raise ValueError(
            f"predictions: expected every episode of the split ({episodes.size}), got none for episode "
            f"{int(absent[0])}" + (f" and {absent.size - 1} more" if absent.size > 1 else "")
        )
    t_order = np.lexsort((truth["step"], truth["robot"], truth["episode"]))
    p_order = np.lexsort((step, robot, episode))
    tk = np.stack([truth["episode"][t_order], truth["robot"][t_order], truth["step"][t_order]], axis=1).astype(np.int64)
    pk = np.stack([episode[p_order], robot[p_order], step[p_order]], axis=1)
    m = min(len(tk), len(pk))
    diff = np.flatnonzero(np.any(tk[:m] != pk[:m], axis=1))
    if diff.size or len(tk) != len(pk):
        r = int(diff[0]) if diff.size else m
        want = tuple(int(v) for v in tk[r]) if r < len(tk) else "no more rows"
        got = tuple(int(v) for v in pk[r]) if r < len(pk) else "no more rows"
        raise ValueError(
            f"predictions: expected one row per (episode, robot, step) of the split's truth ({len(tk)} rows); "
            f"the sorted rows differ at (episode, robot, step) {want}: got {got} ({len(pk)} rows)"
        )
    d_out = np.empty(len(tk), dtype=bool)
    i_out = np.empty(len(tk), dtype=np.int64)
    d_out[t_order] = detected[p_order]
    i_out[t_order] = iso[p_order]
    return d_out, i_out


def _r(x, nd=4):
    return None if x is None else round(float(x), nd)


def score(truth: dict, predictions: dict, dt: float = DT_S, per_run: bool = False) -> dict:
    """The scores of ``predictions`` (columns as :func:`load_predictions` gives them) against ``truth``
    (:func:`load_truth`); see the module docstring and docs/dataset.md for each figure.

    ``per_run=True`` adds ``result["per_run"]``: one ``[episode, robot, right, false_alarm]`` row per
    run, in (episode, robot) order (``right``: the final isolation right; the verdicts the figures
    count, for paired comparisons of two detectors on the same runs)."""
    detected, isolated = _align(truth, predictions, dt)
    order = np.lexsort((truth["step"], truth["robot"], truth["episode"]))
    ep, rb = truth["episode"][order], truth["robot"][order]
    t, fault, onset = truth["t"][order], truth["fault"][order].astype(np.int64), truth["onset_s"][order]
    det, iso = detected[order], isolated[order]
    two = "fault2" in truth
    if two:  # a second fault: the run's onset is the earlier one, either fault is a right isolation
        fault2 = truth["fault2"][order].astype(np.int64)
        onset = np.fmin(onset, np.where(fault2 >= 0, truth["onset2_s"][order], np.nan))
    kinds = "profile" in truth
    profile = truth["profile"][order].astype(np.int64) if kinds else None
    per_kind = {k: {"runs": 0, "false_alarm_runs": 0, "missed": 0, "delays": [], "correct": 0} for k in KINDS}
    starts = np.flatnonzero(np.r_[True, (ep[1:] != ep[:-1]) | (rb[1:] != rb[:-1])])
    ends = np.r_[starts[1:], len(ep)]
    k = len(CLASSES)
    confusion = [[0] * k for _ in range(k)]
    per = {c: {"runs": 0, "false_alarm_runs": 0, "missed": 0, "delays": [], "iso_times": [], "correct": 0}
           for c in CLASSES}  # fmt: skip
    events = 0
    healthy_steps = 0
    fa_healthy = fa_before = missed = detected_not_isolated = 0
    right_runs = 0
    verdicts = []
    for a, b in zip(starts.tolist(), ends.tolist()):
        f = int(fault[a])
        o = float(onset[a]) if f >= 0 else None
        robot_faults = {f, int(fault2[a])} - {-1} if two else {f} - {-1}
        kind = None
        if kinds and f >= 0:
            kind = "two_faults" if len(robot_faults) > 1 else PROFILES[int(profile[a])]
        tt, dd, ii = t[a:b], det[a:b], iso[a:b]
        cls = CLASSES[f + 1]
        cell = per[cls]
        cell["runs"] += 1
        hits = np.flatnonzero(dd)
        first = float(tt[hits[0]]) if hits.size else None
        isos = np.flatnonzero(ii >= 0)
        first_iso = float(tt[isos[0]]) if isos.size else None
        final = int(ii[-1])
        confusion[f + 1][final + 1] += 1
        healthy = np.ones(b - a, dtype=bool) if o is None else tt < o
        healthy_steps += int(healthy.sum())
        rising = dd & ~np.r_[False, dd[:-1]]
        events += int(np.count_nonzero(rising & healthy))
        false_alarm = first is not None and (o is None or first < o)
        right = final in robot_faults if robot_faults else final < 0
        verdicts.append([int(ep[a]), int(rb[a]), bool(right), bool(false_alarm)])
        k_cell = per_kind[kind] if kind is not None else None
        if k_cell is not None:
            k_cell["runs"] += 1
            k_cell["false_alarm_runs"] += int(false_alarm)
            k_cell["correct"] += int(right)
        if false_alarm:
            cell["false_alarm_runs"] += 1
            if o is None:
                fa_healthy += 1
            else:
                fa_before += 1
        if right:
            cell["correct"] += 1
            right_runs += 1
        if o is None:
            continue
        if first is not None and first >= o:
            cell["delays"].append(round(first - o, 6))
            if k_cell is not None:
                k_cell["delays"].append(round(first - o, 6))
        elif first is None:
            cell["missed"] += 1
            missed += 1
            if k_cell is not None:
                k_cell["missed"] += 1
        if first_iso is not None and first_iso >= o and right:
            cell["iso_times"].append(round(first_iso - o, 6))
        if first is not None and first >= o and final < 0:
            detected_not_isolated += 1
    runs = len(starts)
    faulty_runs = sum(per[c]["runs"] for c in FAULTS)
    hours = healthy_steps * dt / 3600.0
    all_delays = [d for c in FAULTS for d in per[c]["delays"]]
    per_class = {}
    for c in CLASSES:
        cell = per[c]
        n = cell["runs"]
        if not n:
            continue
        per_class[c] = {
            "runs": n,
            "false_alarm_runs": cell["false_alarm_runs"],
            "isolation_accuracy": _r(cell["correct"] / n),
        }
        if c != "none":
            per_class[c].update(
                missed_detections=cell["missed"],
                missed_detection_rate=_r(cell["missed"] / n),
                detection_delay_s=_stats(cell["delays"]),
                isolation_time_s=_stats(cell["iso_times"]),
            )
    out_kinds = {}
    for name, cell in per_kind.items():
        if cell["runs"]:
            out_kinds[name] = {
                "runs": cell["runs"],
                "false_alarm_runs": cell["false_alarm_runs"],
                "missed_detections": cell["missed"],
                "missed_detection_rate": _r(cell["missed"] / cell["runs"]),
                "detection_delay_s": _stats(cell["delays"]),
                "isolation_accuracy": _r(cell["correct"] / cell["runs"]),
            }
    result = {
        "runs": runs,
        "episodes": int(np.unique(ep).size),
        "healthy_runs": per["none"]["runs"],
        "faulty_runs": faulty_runs,
        "overall": {
            "false_alarm_runs": fa_healthy + fa_before,
            "false_alarms_healthy_runs": fa_healthy,
            "false_alarms_before_onset": fa_before,
            "false_alarm_events": events,
            "healthy_hours": _r(hours, 6),
            "false_alarms_per_hour": _r(events / hours) if hours else None,
            "false_alarms_per_run": _r(events / runs) if runs else None,
            "missed_detections": missed,
            "missed_detection_rate": _r(missed / faulty_runs) if faulty_runs else None,
            "detected_not_isolated": detected_not_isolated,
            "detection_delay_s": _stats(all_delays),
            "isolation_accuracy": _r(sum(per[c]["correct"] for c in FAULTS) / faulty_runs) if faulty_runs else None,
            "correct_percent": _r(100.0 * right_runs / runs, 2) if runs else None,
        },
        "per_class": per_class,
        "classes": list(CLASSES),
        "confusion_counts": confusion,
    }
    if kinds:
        result["per_kind"] = out_kinds
    if per_run:
        result["per_run"] = verdicts
    return result


def format_score(result: dict) -> str:
    """The scores as text tables (per class, overall, the confusion matrix's non-empty rows and columns)."""
    o = result["overall"]
    lines = [
        f"{result['runs']} robot runs ({result['episodes']} episodes): {result['healthy_runs']} healthy, "
        f"{result['faulty_runs']} faulty",
        "",
        f"{'class':20s} {'runs':>5s} {'FA runs':>7s} {'missed':>7s} {'delay mean':>10s} {'median':>7s} "
        f"{'p90':>7s} {'iso acc':>7s}",
    ]

    def f(x, nd=2):
        return "-" if x is None else f"{x:.{nd}f}"

    for c, v in result["per_class"].items():
        d = v.get("detection_delay_s", {})
        lines.append(
            f"{c:20s} {v['runs']:5d} {v['false_alarm_runs']:7d} {f(v.get('missed_detection_rate'), 3):>7s} "
            f"{f(d.get('mean')):>10s} {f(d.get('median')):>7s} {f(d.get('p90')):>7s} {f(v['isolation_accuracy'], 3):>7s}"
        )
    if result.get("per_kind"):
        lines += ["", f"{'kind (faulty runs)':20s} {'runs':>5s} {'FA runs':>7s} {'missed':>7s} {'delay mean':>10s} "
                  f"{'median':>7s} {'p90':>7s} {'iso acc':>7s}"]  # fmt: skip
        for c, v in result["per_kind"].items():
            d = v["detection_delay_s"]
            lines.append(
                f"{c:20s} {v['runs']:5d} {v['false_alarm_runs']:7d} {f(v['missed_detection_rate'], 3):>7s} "
                f"{f(d.get('mean')):>10s} {f(d.get('median')):>7s} {f(d.get('p90')):>7s} "
                f"{f(v['isolation_accuracy'], 3):>7s}"
            )
    d = o["detection_delay_s"]
    lines += [
        "",
        f"false alarms: {o['false_alarm_runs']} runs ({o['false_alarms_healthy_runs']} healthy, "
        f"{o['false_alarms_before_onset']} before the onset); {o['false_alarm_events']} events in "
        f"{o['healthy_hours']:.3f} h of healthy operation = {f(o['false_alarms_per_hour'])} per hour, "
        f"{f(o['false_alarms_per_run'], 3)} per run",
        f"missed detections: {o['missed_detections']} (rate {f(o['missed_detection_rate'], 3)}); detection delay "
        f"mean {f(d['mean'])} s, median {f(d['median'])} s, p90 {f(d['p90'])} s (n {d['n']})",
        f"isolation accuracy (faulty runs, final isolation): {f(o['isolation_accuracy'], 3)}; all runs right: "
        f"{f(o['correct_percent'])} %",
        "",
        "confusion (rows truth, columns final isolation):",
    ]
    m = result["confusion_counts"]
    rows = [r for r in range(len(m)) if any(m[r])]
    cols = [c for c in range(len(m)) if any(m[r][c] for r in range(len(m)))]
    names = result["classes"]
    lines.append(f"{'':20s} " + " ".join(f"{names[c][:10]:>10s}" for c in cols))
    for r in rows:
        lines.append(f"{names[r]:20s} " + " ".join(f"{m[r][c]:10d}" for c in cols))
    return "\n".join(lines)
