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

import numpy as np

from coopfdi_env.fdi.models import BankParams
from coopfdi_env.sim.world import meeting_poses
from coopfdi_env.wrappers.batched import batched_env

from .layer1 import layer1_env, layer1_rollouts
from .tasks import draw_scenario, layer1_detectors, task_key

_DT = 0.1  # the layer-1 env's control interval (SingleRobotEnv's default)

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
    other as n copies of the scalar runner's instance, one per run (the scalar code exactly)."""
    from coopfdi_env.fdi.detectors import make_detector

    specs = tuple(dict.fromkeys([config["detector"], *config["compare"]]))
    protos = layer1_detectors(config, plant)
    sim = layer1_env(plant, config["layer1_noise"]).sim
    out = []
    for spec in specs:
        if getattr(protos[spec], "probes", False):
            raise ValueError(f"layer1_batch: detector {spec!r} overrides the commands; run it with --backend local")
        if spec in _ROW_WISE:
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
    scenarios = [tuple(reversed(draw_scenario(config, "layer1", t[3]))) for t in tasks]  # (seed, mode)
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
            "fault": run.fault,
            "onset_s": run.onset_s,
            "steps": run.steps,
            "planned_steps": run.planned_steps,
            "detectors": {name: o.as_dict() for name, o in run.outcomes.items()},
        }
        for task, run in zip(tasks, runs)
    ]


class _Layer2Team:
    """One layer-2 run's schedule, step by step (what ``layer2_run``'s loop does, in lockstep with a batch)."""

    def __init__(self, rng, order: list, n_readings: int):
        self.rng, self.order, self.n_readings = rng, order, n_readings
        self.next, self.previous, self.phase, self.count, self.done, self.steps = 0, None, "pair", 0, 0, 0
        self.poses: dict | None = None

    def before_step(self, sim, k: int, diagnoser, lo: float, hi: float, misalignment_deg: float) -> None:
        """Draws and teleports before the batch's step (``layer2_run``: a new pair's poses, the
        back-to-back step of a pair meeting again, then the poses of the meeting)."""
        if self.phase == "pair":
            pair = self.order[self.next]
            distance = float(self.rng.uniform(lo, hi))
            self.poses = meeting_poses(
                self.rng, pair, distance, sim.arena, sim.robot, misalignment_deg, n_robots=sim.n, layout=sim.layouts[k]
            )
            if pair == self.previous:  # it must separate first: one step back to back
                names = [sim.agents[i] for i in pair]
                away = {a: (x, y, h + 180.0) for a, (x, y, h) in self.poses.items() if a in names}
                sim.teleport(k, {**self.poses, **away})
                self.phase = "separate"
                self.previous = pair
                return
            self.previous = pair
            self.phase = "poses"
        if self.phase == "poses":
            sim.teleport(k, self.poses)
            self.done, self.count, self.phase = len(diagnoser.meetings), 0, "meet"

    def after_step(self, diagnoser) -> bool:
        """After the step: whether the run has ended (its last meeting completed or given up)."""
        self.steps += 1
        if self.phase == "separate":
            self.phase = "poses"
            return False
        self.count += 1
        if len(diagnoser.meetings) > self.done or self.count >= self.n_readings + 3:
            self.next += 1
            self.phase = "pair"
            return self.next >= len(self.order)
        return False


def layer2_batch(config: dict, tasks: Sequence[Sequence], seed_mode: str = "exact") -> list[dict]:
    """The records of the layer-2 ``tasks`` of the kinematic plant (one sample count), as ``run_task``
    gives them: each run is a team of one batched env (layer 2 only), teleported into its meetings
    and stepped at rest as :func:`~coopfdi_env.runner.layer2.layer2_run` does, all runs in lockstep.
    A run that has ended is scored then; its team stands at rest until the slowest run ends.
    ``seed_mode="fast"``: records equal in distribution only (docs/batched.md compares the tables)."""
    from coopfdi_env.fdi.cooperative import CoopParams
    from coopfdi_env.wrappers.batched import team_info

    from .layer2 import DISTANCE_RANGE_M, MISALIGNMENT_DEG, PAIRS, _check_run, _draw_fault, _round_orders, _score

    variants = {t[2] for t in tasks}
    if len(variants) != 1 or not all(t[0] == "layer2" and t[1] == "kinematic" for t in tasks):
        raise ValueError(
            f"layer2_batch: expected layer-2 tasks of the kinematic plant, one sample count, got {tasks!r}"
        )
    sample_count = variants.pop()
    params = CoopParams(**{**config["layer2_params"], "sample_count": sample_count})
    params, robot = _check_run(None, config["layer2_rounds"], params, None, None)
    runs = []
    for task in tasks:
        mode, seed = draw_scenario(config, "layer2", task[3])
        rng = np.random.default_rng([seed, 2])  # as layer2_run draws
        faulty, magnitude, faults = _draw_fault(rng, mode, params, robot, None, tuple(f"robot_{i}" for i in range(3)))
        runs.append((task, mode, seed, rng, faulty, magnitude, faults))
    E = len(runs)
    env = batched_env(
        E, plant="kinematic", layers="cooperative", seed_mode=seed_mode, noise=config["layer2_noise"],
        coop_params=params, meeting=params.meeting, max_cycles=600, autoreset=False,
    )  # fmt: skip
    infos = env.reset(seed=[r[2] for r in runs], options=[{"faults": r[6]} for r in runs])[1]
    sim = env.sim
    diagnosers = [layer.diagnoser for layer in env.cooperative]
    n_readings = diagnosers[0].n_readings
    teams = [_Layer2Team(r[3], _round_orders(r[3], config["layer2_rounds"], PAIRS), n_readings) for r in runs]
    rest = np.zeros((E, sim.n, 2), np.float32)
    records: list[dict | None] = [None] * E
    live = list(range(E))
    while live:
        for k in live:
            teams[k].before_step(sim, k, diagnosers[k], *DISTANCE_RANGE_M, MISALIGNMENT_DEG)
        infos = env.step(rest)[4]
        ended = [k for k in live if teams[k].after_step(diagnosers[k])]
        for k in ended:  # (idle steps the batch has not handed to the diagnoser change no status or meeting)
            task, mode, seed, _, faulty, magnitude, _ = runs[k]
            info = team_info(infos, k, sim.agents)
            reports = tuple(info[a]["fdi"]["cooperative"] for a in sim.agents)
            rec = _score(seed, mode, faulty, magnitude, reports, diagnosers[k], teams[k].steps).as_dict()
            rec["reports"] = [dict(r) for r in rec["reports"]]
            records[k] = {"key": task_key(task), "campaign": "layer2", "plant": "kinematic", "variant": sample_count,
                          "index": task[3], **rec}  # fmt: skip
        live = [k for k in live if records[k] is None]
    return records
