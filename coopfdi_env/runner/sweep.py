"""``coopfdi sweep``: the tuning trade-off of paper section 3.2, over P_DT, P_IS and the noise level.

For each noise scale s (``paper_layer1`` with its encoder and rate-channel sigmas times s; the
bank is told the same noise), ``runs`` seeded layer-1 rollouts (the scenario draws of
``coopfdi reproduce``'s layer-1 campaign, probe off) are run once to their planned end, with
the bank's probabilities recorded at every step. The probabilities do not depend on P_DT or
P_IS (only the decisions do), so every (P_DT, P_IS) point is scored on the same rollouts by
replaying the paper's decision rule on them (:func:`coopfdi_env.runner.layer1.replay_decisions`, pinned against
ContinuousDetector by the tests).

Per point: the false-alarm rate (runs with a detection before the onset or in a healthy run,
over all runs), the mean detection and isolation times, missed detections and the share of
correct final diagnoses. Written as ``sweep.csv`` and ``sweep.json`` (data first) and the plot
``sweep_tradeoff.png``.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import numbers
import time
from dataclasses import dataclass
from pathlib import Path

from coopfdi_env._checks import integer
from coopfdi_env.fdi.models import N_HYPOTHESES, BankParams

from .common import Interrupted, check_out_dir, need_matplotlib, progress_bars, pyplot
from .config import PLANTS, Execution
from .execute import chunked, execute
from .layer1 import point_key
from .store import RunStore

__all__ = ["SweepConfig", "sweep", "CSV_COLUMNS"]

CSV_COLUMNS = (
    "plant",
    "noise_scale",
    "p_detect",
    "p_isolate",
    "runs",
    "false_alarms",
    "false_alarm_rate",
    "detection_time_s",
    "isolation_time_s",
    "missed_detections",
    "missed_percent",
    "correct_percent",
)


def _probabilities(name: str, values: object, low: float, high: float) -> tuple[float, ...]:
    if isinstance(values, (str, bytes)) or not isinstance(values, (tuple, list)) or not values:
        raise TypeError(f"{name}: expected a non-empty list of numbers, got {values!r}")
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not (low < v < high):
            raise ValueError(f"{name}: expected values in ({low:g}, {high:g}), got {v!r}")
        out.append(float(v))
    return tuple(sorted(set(out)))


@dataclass(frozen=True)
class SweepConfig:
    """A grid over P_DT, P_IS and the layer-1 noise scale."""

    p_detect: tuple[float, ...] = (0.001, 0.01, 0.05, 0.2, 0.5)
    p_isolate: tuple[float, ...] = (0.9, 0.99, 0.999)
    noise_scales: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0)
    runs: int = 200
    """Rollouts per noise scale (the same seeds at every scale)."""
    plant: str = "pymunk"
    seed: int = 0
    detect_steps: int = 3
    onset_range_s: tuple[float, float] = (1.0, 6.0)
    after_onset_s: float = 6.0
    healthy_s: float = 30.0

    def __post_init__(self) -> None:
        floor = BankParams().prob_floor
        object.__setattr__(self, "p_detect", _probabilities("p_detect", self.p_detect, floor, 1.0))
        top = 1.0 - (N_HYPOTHESES - 1) * floor
        object.__setattr__(self, "p_isolate", _probabilities("p_isolate", self.p_isolate, 0.0, top))
        scales = self.noise_scales
        if isinstance(scales, (str, bytes)) or not isinstance(scales, (tuple, list)) or not scales:
            raise TypeError(f"noise_scales: expected a non-empty list of numbers > 0, got {scales!r}")
        for v in scales:
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not (v > 0 and math.isfinite(v)):
                raise ValueError(f"noise_scales: expected numbers > 0, got {v!r}")
        object.__setattr__(self, "noise_scales", tuple(sorted({float(v) for v in scales})))
        object.__setattr__(self, "runs", integer(self.runs, "runs", 1))
        object.__setattr__(self, "seed", integer(self.seed, "seed", 0))
        object.__setattr__(self, "detect_steps", integer(self.detect_steps, "detect_steps", 1))
        if self.plant not in PLANTS:
            raise ValueError(f"plant: expected one of {', '.join(PLANTS)}, got {self.plant!r}")
        bad = [(d, i) for d in self.p_detect for i in self.p_isolate if not d < i]
        if bad:
            raise ValueError(f"expected every P_IS above every P_DT (the bank requires P_DT < P_IS), got pairs {bad}")

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def _summaries(config: SweepConfig, records: dict[str, dict]) -> list[dict]:
    rows = []
    for scale in config.noise_scales:
        recs = sorted((r for r in records.values() if r["variant"] == f"{scale:g}"), key=lambda r: r["index"])
        for pd in config.p_detect:
            for pi in config.p_isolate:
                key = point_key(pd, pi)
                fa = missed = correct = 0
                det, iso = [], []
                for r in recs:
                    o = r["points"][key]
                    fa += o["false_alarm"]
                    correct += o["isolated"] == r["fault"]
                    if r["fault"] is not None:
                        if o["detection_s"] is not None:
                            det.append(o["detection_s"])
                        elif not o["false_alarm"]:
                            missed += 1
                        if o["isolation_s"] is not None and o["isolated"] == r["fault"]:
                            iso.append(o["isolation_s"])
                faulty = sum(r["fault"] is not None for r in recs)
                rows.append(
                    {
                        "plant": config.plant,
                        "noise_scale": scale,
                        "p_detect": pd,
                        "p_isolate": pi,
                        "runs": len(recs),
                        "false_alarms": fa,
                        "false_alarm_rate": round(fa / len(recs), 6),
                        "detection_time_s": round(math.fsum(det) / len(det), 4) if det else None,
                        "isolation_time_s": round(math.fsum(iso) / len(iso), 4) if iso else None,
                        "missed_detections": missed,
                        "missed_percent": round(100.0 * missed / faulty, 3) if faulty else None,
                        "correct_percent": round(100.0 * correct / len(recs), 3),
                    }
                )
    return rows


def _plot(config: SweepConfig, rows: list[dict], path: Path) -> None:
    """Top: false alarms against detection time (P_DT moves along a line; P_IS does not enter
    detection). Bottom: wrong final diagnoses against isolation time, one line per P_IS."""
    plt = pyplot()
    scales = config.noise_scales
    fig, axes = plt.subplots(2, len(scales), figsize=(3.6 * len(scales), 6.4), squeeze=False)
    markers = ["o", "s", "^", "D", "v"]
    for c, scale in enumerate(scales):
        top, bottom = axes[0, c], axes[1, c]
        for m, pi in enumerate(config.p_isolate):
            pts = [r for r in rows if r["noise_scale"] == scale and r["p_isolate"] == pi]
            det = [r for r in pts if r["detection_time_s"] is not None]
            if m == 0:
                xs = [r["detection_time_s"] for r in det]
                ys = [100.0 * r["false_alarm_rate"] for r in det]
                top.plot(xs, ys, marker="o", lw=1, color="k")
                for r, x, y in zip(det, xs, ys):
                    top.annotate(f"{r['p_detect']:g}", (x, y), fontsize=6, xytext=(3, 3), textcoords="offset points")
            iso = [r for r in pts if r["isolation_time_s"] is not None]
            bottom.plot(
                [r["isolation_time_s"] for r in iso],
                [100.0 - r["correct_percent"] for r in iso],
                marker=markers[m % len(markers)],
                lw=1,
                label=f"P_IS {pi:g}",
            )
        top.set_title(f"noise x {scale:g}", fontsize=9)
        top.set_xlabel("mean detection time, s", fontsize=8)
        bottom.set_xlabel("mean isolation time, s", fontsize=8)
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
    axes[0, 0].set_ylabel("runs with a false alarm, %", fontsize=8)
    axes[1, 0].set_ylabel("wrong final diagnosis, % of runs", fontsize=8)
    axes[1, 0].legend(fontsize=7)
    fig.suptitle(
        f"Layer 1 tuning trade-off, {config.plant} plant (labels: P_DT; {config.runs} runs per noise level)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def sweep(config: SweepConfig, execution: Execution, out: Path | str, plot: bool = True) -> dict:
    """Run the sweep; write sweep.csv, sweep.json (and runs.jsonl, sweep_tradeoff.png) into ``out``."""
    from .tasks import task_key

    t0 = time.perf_counter()
    if plot:
        need_matplotlib()
    out = check_out_dir(Path(out))
    cfg = config.as_dict()
    fingerprint = {k: v for k, v in cfg.items() if k != "runs"}
    fingerprint["kind"] = "sweep"
    store = RunStore(out / "runs.jsonl", fingerprint, execution.resume)
    tasks = [("sweep", config.plant, f"{s:g}", k) for s in config.noise_scales for k in range(config.runs)]
    todo = [t for t in tasks if task_key(t) not in store.records]
    if execution.max_new_runs is not None:
        todo = todo[: execution.max_new_runs]
    bars = progress_bars({"sweep": len(tasks)}, {"sweep": len(tasks) - len(todo)}, execution.progress)
    try:
        for records in execute(
            {**cfg, "kind": "sweep"},
            chunked(todo, 10),
            workers=execution.workers,
            backend=execution.backend,
            ray_address=execution.ray_address,
        ):
            store.add(records)
            if "sweep" in bars:
                bars["sweep"].update(len(records))
    finally:
        for bar in bars.values():
            bar.close()
        store.close()
    if any(task_key(t) not in store.records for t in tasks):
        raise Interrupted(f"stopped before every run was done; continue with --resume ({out / 'runs.jsonl'})")
    rows = _summaries(config, {task_key(t): store.records[task_key(t)] for t in tasks})
    with open(out / "sweep.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if row[k] is None else row[k] for k in CSV_COLUMNS})
    result = {"schema": "coopfdi.sweep/1", "config": cfg, "points": rows}
    if plot:
        _plot(config, rows, out / "sweep_tradeoff.png")
        result["figure"] = "sweep_tradeoff.png"
    result["execution"] = {
        "workers": execution.workers,
        "backend": execution.backend,
        "wall_s": round(time.perf_counter() - t0, 3),
    }
    (out / "sweep.json").write_text(json.dumps(result, indent=1) + "\n")
    return result
