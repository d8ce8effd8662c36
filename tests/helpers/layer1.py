"""A layer-1 run as it was written on the ContinuousFDI wrapper (before the plugin interface), with the truth.

``coopfdi_env.runner.layer1.layer1_run`` drives the env and the bank directly and stops once the
diagnosis latched; this runs the same scenario (same seed, onset, policy, length) through the
``ContinuousFDI`` wrapper to the end and keeps what the wrapper's infos say, ground truth included.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopfdi_env.control.wander import WanderPolicy
from coopfdi_env.sim.envs import SingleRobotEnv
from coopfdi_env.wrappers import ContinuousFDI


@dataclass(frozen=True)
class WrapperRun:
    isolated: str | None  # the final diagnosis
    detected_s: float | None  # first detection, absolute time
    isolated_s: float | None  # first isolation, absolute time
    collision_s: tuple[float, ...]  # the times the robot was in collision (truth)


def wrapper_run(seed: int, fault: str | None, plant: str, probe: str = "off") -> WrapperRun:
    rng = np.random.default_rng([seed, 1])
    env = ContinuousFDI(SingleRobotEnv(plant=plant, noise="paper_layer1"), probe=probe)
    onset = None if fault is None else float(np.round(rng.uniform(1.0, 6.0), 1))
    faults = [] if fault is None else [{"agent": "robot_0", "fault": fault, "onset_s": onset}]
    steps = 300 if fault is None else int(round((onset + 6.0) / 0.1))
    obs, _ = env.reset(seed=seed, options={"faults": faults})
    policy = WanderPolicy(n_agents=1, seed=seed)
    detected_at = isolated_at = None
    collisions = []
    for k in range(1, steps + 1):
        obs, _, _, _, info = env.step(policy.act(0, obs[:5]))
        rep, t = info["robot_0"]["fdi"]["continuous"], round(k * 0.1, 6)
        if rep["detected"] and detected_at is None:
            detected_at = t
        if rep["isolated"] is not None and isolated_at is None:
            isolated_at = t
        if info["robot_0"]["truth"]["in_collision"]:
            collisions.append(t)
    return WrapperRun(rep["isolated"], detected_at, isolated_at, tuple(collisions))
