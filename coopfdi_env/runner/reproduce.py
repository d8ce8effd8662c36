"""``coopfdi reproduce``: plan the runs, execute them, stream them to ``runs.jsonl``, aggregate.

See the package docstring (:mod:`coopfdi_env.runner`) for the outputs and docs/results_schema.md
for ``results.json``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

from coopfdi_env.fdi.cooperative import CooperativeDiagnoser
from coopfdi_env.sim.config import noise_preset

from .common import Interrupted, check_out_dir, need_matplotlib, progress_bars
from .config import Execution, ReproduceConfig
from .execute import chunked, execute
from .metrics import bumper_summary, layer1_summary, layer2_closed_summary, layer2_summary
from .paper import PAPER
from .store import RunStore
from .tasks import Task, pairwise_setup, task_key

__all__ = ["SCHEMA", "Interrupted", "plan", "check_out_dir", "reproduce", "aggregate"]

SCHEMA = "coopfdi.reproduce/1"
_CHUNK = {"pairwise": 1, "layer1": 10, "layer2": 20, "bumper": 40, "layer2_closed": 4}
BUMPER_PLANT = "pymunk"
CLOSED_PLANT = "pymunk"
CLOSED_SKIPPED = "the closed-loop meetings run on the pymunk plant, among pillars and robots that collide"
BUMPER_SKIPPED = (
    "the kinematic plant has no contact dynamics (a move into a wall is cancelled, the wheels "
    "keep turning freely), so a collision cannot look like a slipping or stuck wheel there"
)


LAYER2_SHARED = (
    "not run again on this plant: the robots stand still in their meeting poses while they measure, "
    "so the plant never enters a layer-2 reading and the records are identical on both plants "
    "(run with --layer2-every-plant to run it anyway)"
)


def plan(config: ReproduceConfig) -> list[Task]:
    """Every task of the reproduction, in submission order (long single tasks first)."""
    tasks: list[Task] = []
    if "layer2" in config.campaigns:
        tasks += [("pairwise", "-", sc, 0) for sc in config.layer2_sample_counts]
    if "layer1" in config.campaigns:
        tasks += [("layer1", p, "", k) for k in range(config.runs) for p in config.plants]
    if "layer2" in config.campaigns:
        tasks += [
            ("layer2", p, sc, k)
            for sc in config.layer2_sample_counts
            for k in range(config.runs)
            for p in config.layer2_plants
        ]
    if "bumper" in config.campaigns and BUMPER_PLANT in config.plants:
        tasks += [("bumper", BUMPER_PLANT, "", k) for k in range(config.runs)]
    if "layer2_closed" in config.campaigns and CLOSED_PLANT in config.plants:
        tasks += [("layer2_closed", CLOSED_PLANT, "", k) for k in range(config.closed_runs)]
    return tasks


def reproduce(
    config: ReproduceConfig, execution: Execution, out: Path | str, echo: Callable[[str], None] | None = None
) -> dict:
    """Run (or resume) every campaign of ``config``; write runs.jsonl, results.json, report.md, figures.

    Returns the results dict (the content of results.json).
    """
    from . import report

    echo = echo or (lambda s: None)
    t0 = time.perf_counter()
    if config.figures:
        need_matplotlib()
    out = check_out_dir(Path(out))
    tasks = plan(config)
    cfg = config.as_dict()
    store = RunStore(out / "runs.jsonl", config.fingerprint(), execution.resume)
    resumed = sum(task_key(t) in store.records for t in tasks)
    todo = [t for t in tasks if task_key(t) not in store.records]
    if execution.max_new_runs is not None:
        todo = todo[: execution.max_new_runs]
    chunks = []
    for campaign in ("pairwise", "layer2_closed", "layer1", "layer2", "bumper"):  # the long runs first
        chunks += chunked([t for t in todo if t[0] == campaign], _CHUNK[campaign])
    counts: dict[str, int] = {}
    done: dict[str, int] = {}
    for t in tasks:
        counts[t[0]] = counts.get(t[0], 0) + 1
        if task_key(t) in store.records:
            done[t[0]] = done.get(t[0], 0) + 1
    if resumed:
        echo(f"resuming: {resumed} of {len(tasks)} runs already in {out / 'runs.jsonl'}")
    bars = progress_bars(counts, done, execution.progress)
    try:
        for records in execute(
            cfg, chunks, workers=execution.workers, backend=execution.backend, ray_address=execution.ray_address
        ):
            store.add(records)
            bar = bars.get(records[0]["campaign"]) if records else None
            if bar is not None:
                bar.update(len(records))
    finally:
        for bar in bars.values():
            bar.close()
        store.close()
    missing = [t for t in tasks if task_key(t) not in store.records]
    if missing:
        raise Interrupted(
            f"stopped with {len(missing)} of {len(tasks)} runs left; "
            f"continue with --resume (records so far: {out / 'runs.jsonl'})"
        )
    t_runs = time.perf_counter() - t0
    results = aggregate(config, [store.records[task_key(t)] for t in tasks])
    if config.figures:
        from . import figures

        results["traces"] = figures.record_traces(config)
        results["figures"] = figures.write_figures(results, out)
    results["execution"] = {
        "workers": execution.workers,
        "backend": execution.backend,
        "ray_address": execution.ray_address,
        "out": str(out),
        "resumed_runs": resumed,
        "new_runs": len(todo),
        "runs_wall_s": round(t_runs, 3),
        "wall_s": round(time.perf_counter() - t0, 3),
    }
    (out / "report.md").write_text(report.render(results))
    results["execution"]["wall_s"] = round(time.perf_counter() - t0, 3)
    (out / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    return results


def aggregate(config: ReproduceConfig, records: list[dict]) -> dict:
    """The results dict (less ``traces``, ``figures``, ``execution``) from every record of the plan."""
    by: dict[tuple, list[dict]] = {}
    for rec in records:
        by.setdefault((rec["campaign"], rec["plant"], rec["variant"]), []).append(rec)
    plants: dict[str, dict] = {}
    order = sorted(config.plants, key=lambda p: p not in config.layer2_plants)  # measured ones first
    for plant in order:
        section: dict = {}
        if "layer1" in config.campaigns:
            recs = by.get(("layer1", plant, ""), [])
            comparison = {spec: layer1_summary(recs, spec) for spec in config.detectors}
            section["layer1"] = comparison[config.detector]
            section["layer1_comparison"] = comparison
        if "layer2" in config.campaigns and plant not in config.layer2_plants:
            measured = config.layer2_plants[0]
            section["layer2"] = {**plants[measured]["layer2"], "measured_on": measured, "note": LAYER2_SHARED}
            section["layer2_by_sample_count"] = {
                sc: {**v, "measured_on": measured} for sc, v in plants[measured]["layer2_by_sample_count"].items()
            }
        elif "layer2" in config.campaigns:
            by_count = {}
            for sc in config.layer2_sample_counts:
                diag, _ = pairwise_setup(config.as_dict(), sc)
                predicted = {
                    "sonar": diag.false_alarm_sonar,
                    "compass": diag.false_alarm_compass,
                    "n_sonar": diag.n_sonar,
                    "n_compass": diag.n_compass,
                }
                summary = layer2_summary(by.get(("layer2", plant, sc), []), predicted)
                summary["sample_count"] = sc
                by_count[sc] = summary
            by_count = {sc: {**v, "measured_on": plant} for sc, v in by_count.items()}
            section["layer2"] = by_count[config.layer2_sample_counts[0]]
            section["layer2_by_sample_count"] = by_count
        if "layer2_closed" in config.campaigns:
            if plant == CLOSED_PLANT:
                diag = CooperativeDiagnoser(3, noise_preset(config.layer2_noise), config.closed_params)
                predicted = {
                    "sonar": diag.false_alarm_sonar,
                    "compass": diag.false_alarm_compass,
                    "n_sonar": diag.n_sonar,
                    "n_compass": diag.n_compass,
                }
                section["layer2_closed"] = layer2_closed_summary(by.get(("layer2_closed", plant, ""), []), predicted)
            else:
                section["layer2_closed"] = {"skipped": CLOSED_SKIPPED}
        if "bumper" in config.campaigns:
            if plant == BUMPER_PLANT:
                section["bumper"] = bumper_summary(by.get(("bumper", plant, ""), []), config.bumper_max_steps)
            else:
                section["bumper"] = {"skipped": BUMPER_SKIPPED}
        plants[plant] = section
    plants = {p: plants[p] for p in config.plants}
    results = {"schema": SCHEMA, "config": config.as_dict(), "paper": PAPER, "plants": plants}
    if "layer2" in config.campaigns:
        results["pairwise"] = {}
        for sc in config.layer2_sample_counts:
            rec = by[("pairwise", "-", sc)][0]
            results["pairwise"][sc] = rec["sensors"]
    return results
