"""The layer-1 and layer-2 campaigns on the batched env: many runs in one array step, the same records.

``coopfdi reproduce --backend batched`` runs the layer-1 runs of either plant and the (open-loop)
layer-2 runs of the kinematic plant here, all of a chunk as the teams of one
:func:`coopfdi_env.batched_env` in exact seed mode, and every other task (the pymunk plant's
layer 2, the closed-loop layer 2, the bumper) as ``--backend local`` does. A layer-1 run is one
team of :func:`coopfdi_env.runner.layer1.layer1_rollouts`, the loop the scalar runner's
``layer1_rollout`` runs with one team; the paper's bank is one detector over all the runs of a
batch, any other detector (``cusum``, a plugin) one instance per run. A layer-2 run is what
:func:`coopfdi_env.runner.layer2.layer2_run` makes of it: its team is teleported into the same
meetings (``BatchSim.teleport``) and stepped at rest, all runs in lockstep (:func:`layer2_batch`).
Team k is the scalar env of its run's seed, bit for bit, so the records are equal
(``tests/runner/test_batched_runner.py``).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

from coopfdi_env.fdi.models import BankParams

from .layer1 import layer1_env, layer1_rollouts
from .tasks import (
    detector_specs,
    draw_scenario,
    layer1_detectors,
    layer1_draw,
    layer1_fault_fields,
    learned_bundle,
    task_key,
)

__all__ = ["batchable", "run_batch", "layer1_batch", "layer2_batch"]


def batchable(config: dict, task: Sequence) -> bool:
    """Whether ``task`` runs on the batched env: a layer-1 run of either plant (any detectors that do
    not override the commands, as every layer-1 campaign's: the probe is off there), or a layer-2 run
    (open loop, teleported meetings) of the kinematic plant."""
    return task[0] == "layer1" or (task[0] == "layer2" and task[1] == "kinematic")


def run_batch(config: dict, tasks: Sequence[Sequence], seed_mode: str = "exact") -> list[dict]:
    """The records of batchable ``tasks`` (any mix), each campaign and variant as its own batch, in order."""
    groups: dict[tuple, list[int]] = {}
    for i, t in enumerate(tasks):
        if not batchable(config, t):
            raise ValueError(f"run_batch: expected layer-1 tasks or layer-2 tasks of the kinematic plant, got {t!r}")
        groups.setdefault((t[0], t[1], t[2]), []).append(i)
    out: list[dict | None] = [None] * len(tasks)
    for (campaign, _, _), idx in groups.items():
        run = layer1_batch if campaign == "layer1" else layer2_batch
        for i, rec in zip(idx, run(config, [tasks[i] for i in idx], seed_mode)):
            out[i] = rec
    return out


def _detectors(config: dict, n: int, plant: str) -> list[tuple[str, Any, bool]]:
    """(name, detector, batched) per detector spec of the campaign: the paper's bank as one detector
    over the n runs (its rows do not depend on each other, ``tests/fdi/test_bank_rows.py``), any
    other as n copies of the scalar runner's instance, one per run (the scalar code exactly); the learned
    detector (``--learned MODEL``) as one detector over the n runs too (its rows do not depend on each
    other: the classifier scores each row alone, the rule keeps per-row state; the records equal the
    scalar runner's, ``tests/runner/test_learned_reproduce.py``), sharing the process's model."""
    from coopfdi_env.fdi.detectors import make_detector

    from .learned_model import LEARNED_SPEC, learned_detector

    specs = detector_specs(config)
    protos = layer1_detectors(config, plant)
    sim = layer1_env(plant, config["layer1_noise"]).sim
    out = []
    for spec in specs:
        if getattr(protos[spec], "probes", False):
            raise ValueError(f"layer1_batch: detector {spec!r} overrides the commands; run it with --backend local")
        if spec == LEARNED_SPEC and config.get("learned") is not None:
            det = learned_detector(learned_bundle(config), robot=sim.robot, dt_s=sim.dt_s, noise=sim.noise, n_robots=n)
            out.append((spec, det, True))
        elif spec in _ROW_WISE:
            bank = BankParams(**config["layer1_bank"])
            det = make_detector(spec, robot=sim.robot, dt_s=sim.dt_s, noise=sim.noise, n_robots=n, params=bank)
            out.append((spec, det, True))
        else:
            out.append((spec, [copy.deepcopy(protos[spec]) for _ in range(n)], False))
    return out


_ROW_WISE = ("bank", "bank_posterior")  # the Kalman bank: one detector for every run of the batch


def layer1_batch(config: dict, tasks: Sequence[Sequence], seed_mode: str = "exact") -> list[dict]:
    """The records of the layer-1 ``tasks`` (``batchable``; one plant), as ``run_task`` gives them: the
    runs as the teams of one batch (:func:`coopfdi_env.runner.layer1.layer1_rollouts`).

    ``seed_mode="fast"`` draws the batch's noise from one generator: the records are then equal in
    distribution only (docs/batched.md compares the two tables)."""
    plants = {t[1] for t in tasks}
    for task in tasks:
        if not batchable(config, task) or task[0] != "layer1":
            raise ValueError(f"layer1_batch: expected layer-1 tasks, got {task!r}")
    if len(plants) != 1:
        raise ValueError(f"layer1_batch: expected the tasks of one plant, got {sorted(plants)}")
    (plant,) = plants
    scenarios = [layer1_draw(config, t[3]) for t in tasks]  # (seed, mode or fault specs)
    runs = layer1_rollouts(
        scenarios, _detectors(config, len(tasks), plant), plant=plant, noise=config["layer1_noise"],
        onset_range_s=tuple(config["layer1_onset_range_s"]), after_onset_s=config["layer1_after_onset_s"],
        healthy_s=config["layer1_healthy_s"], seed_mode=seed_mode,
    )  # fmt: skip
    return [
        {
            "key": task_key(task),
            "campaign": "layer1",
            "plant": plant,
            "variant": task[2],
            "index": task[3],
            "seed": run.seed,
            **layer1_fault_fields(run.fault),
            "onset_s": run.onset_s,
            "steps": run.steps,
            "planned_steps": run.planned_steps,
            "detectors": {name: o.as_dict() for name, o in run.outcomes.items()},
        }
        for task, run in zip(tasks, runs)
    ]


def layer2_batch(config: dict, tasks: Sequence[Sequence], seed_mode: str = "exact") -> list[dict]:
    """The records of the layer-2 ``tasks`` of the kinematic plant (one sample count), as ``run_task``
    gives them: the runs as the teams of one batch (:func:`coopfdi_env.runner.layer2.layer2_runs`).
    ``seed_mode="fast"``: records equal in distribution only (docs/batched.md compares the tables)."""
    from coopfdi_env.fdi.cooperative import CoopParams

    from .layer2 import layer2_runs

    variants = {t[2] for t in tasks}
    if len(variants) != 1 or not all(t[0] == "layer2" and t[1] == "kinematic" for t in tasks):
        raise ValueError(
            f"layer2_batch: expected layer-2 tasks of the kinematic plant, one sample count, got {tasks!r}"
        )
    sample_count = variants.pop()
    params = CoopParams(**{**config["layer2_params"], "sample_count": sample_count})
    scenarios = [tuple(reversed(draw_scenario(config, "layer2", t[3]))) for t in tasks]  # (seed, mode)
    runs = layer2_runs(
        scenarios, plant="kinematic", noise=config["layer2_noise"], sample_count=None, rounds=config["layer2_rounds"],
        params=params, seed_mode=seed_mode,
    )  # fmt: skip
    records = []
    for task, run in zip(tasks, runs):
        rec = run.as_dict()
        rec["reports"] = [dict(r) for r in rec["reports"]]
        records.append({"key": task_key(task), "campaign": "layer2", "plant": "kinematic", "variant": sample_count,
                        "index": task[3], **rec})  # fmt: skip
    return records
