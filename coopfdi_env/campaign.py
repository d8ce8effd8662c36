"""Seeded single runs of the FDI campaigns, shared by the tests and the benchmark runner.

A run is a pure function of its arguments: the same arguments give the same record in any
process, so campaigns can be split over workers freely.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from agents.wander import WanderPolicy

from .envs import SingleRobotEnv
from .faults import ACTUATOR_FAULTS
from .fdi.models import BankParams
from .wrappers.continuous import ContinuousFDI


@dataclass(frozen=True)
class Layer1Record:
    """What one layer-1 run measured (times in seconds from the fault's onset)."""

    seed: int
    fault: str | None  # the true mode: None is M0
    onset_s: float | None
    isolated: str | None  # the final diagnosis
    false_alarm: bool  # detected before the onset (or at all, in a healthy run)
    detection_s: float | None
    isolation_s: float | None
    probe: str

    def as_dict(self) -> dict:
        return asdict(self)


def layer1_run(
    seed: int,
    fault: str | None,
    *,
    plant: str = "kinematic",
    noise: str = "paper_layer1",
    probe: str = "off",
    residual: str = "innovation",
    params: BankParams | None = None,
    onset_range_s: tuple[float, float] = (1.0, 6.0),
    after_onset_s: float = 6.0,
    healthy_s: float = 30.0,
) -> Layer1Record:
    """One robot wandering the arena with one fault (or none) at a random onset.

    The wander policy drives ahead with a varying bias between the wheels and spins away from
    what its sonar sees, so both wheels are excited. The run lasts ``after_onset_s`` after the
    onset, or ``healthy_s`` without a fault.
    """
    if fault is not None and fault not in ACTUATOR_FAULTS:
        raise ValueError(f"fault: expected None or one of {', '.join(ACTUATOR_FAULTS)}, got {fault!r}")
    rng = np.random.default_rng([seed, 1])
    env = ContinuousFDI(SingleRobotEnv(plant=plant, noise=noise), probe=probe, residual=residual, params=params)
    dt = env.unwrapped.sim.dt_s
    if fault is None:
        onset, faults, steps = None, [], int(round(healthy_s / dt))
    else:
        onset = float(np.round(rng.uniform(*onset_range_s), 1))
        faults = [{"agent": "robot_0", "fault": fault, "onset_s": onset}]
        steps = int(round((onset + after_onset_s) / dt))
    obs, _ = env.reset(seed=seed, options={"faults": faults})
    policy = WanderPolicy(n_agents=1, seed=seed)
    detected_at = isolated_at = None
    false_alarm = False
    report = None
    for k in range(1, steps + 1):
        action = policy.act(0, obs[:5])
        if probe == "policy":
            action = np.append(action, -1.0)
        obs, _, _, _, info = env.step(action)
        report = info["robot_0"]["fdi"]["continuous"]
        t = k * dt
        if report["detected"] and detected_at is None:
            detected_at = t
            if onset is None or t < onset:
                false_alarm = True
        if report["isolated"] is not None and isolated_at is None:
            isolated_at = t
    env.close()

    def since_onset(t):
        return None if t is None or onset is None or t < onset else round(t - onset, 6)

    return Layer1Record(seed, fault, onset, report["isolated"], false_alarm, since_onset(detected_at),
                        since_onset(isolated_at), report["probe"])


@dataclass(frozen=True)
class BumperRecord:
    """The first probe's outcome in a virtual-bumper scenario."""

    seed: int
    fault: str | None  # None: a collision scenario
    outcome: str  # "collision", "confirmed", or the probe state when no probe finished
    virtual_bumper: bool
    isolated: str | None
    steps: int

    def as_dict(self) -> dict:
        return asdict(self)


def bumper_run(seed: int, fault: str | None = None, *, max_steps: int = 80, params: BankParams | None = None,
               residual: str = "innovation") -> BumperRecord:
    """A virtual-bumper scenario of section 3.4 on the pymunk plant, ``probe="auto"``.

    Without ``fault``: the robot starts touching a wall, facing into it at up to 30 degrees, and
    drives an arc into it (one wheel at 0.6-0.9 of its limit, the other at 0.2-0.5). Pressed
    against the wall, friction holds back its turn: to layer 1 this looks like a slipping or
    stuck wheel on the fast side. Reversing that wheel frees the robot. With a slip or stuck
    ``fault`` (onset 0.5 s): the same commands in the open, where reversing changes nothing.
    The run ends when the first probe ends, or after ``max_steps``.
    """
    from .config import ArenaParams

    rng = np.random.default_rng([seed, 7])
    env = ContinuousFDI(SingleRobotEnv(plant="pymunk", arena=ArenaParams(n_obstacles=0)), probe="auto",
                        residual=residual, params=params)
    heading = rng.uniform(-30.0, 30.0)
    y = rng.uniform(1.0, 3.0)
    fast, slow = rng.uniform(0.6, 0.9), rng.uniform(0.2, 0.5)
    command = np.array([fast, slow] if rng.random() < 0.5 else [slow, fast], np.float32)
    faults = [] if fault is None else [{"agent": "robot_0", "fault": fault, "onset_s": 0.5}]
    x = 4.0 - env.unwrapped.sim.robot.body_radius_m - 0.01 if fault is None else 2.0
    env.reset(seed=seed, options={"faults": faults, "poses": {"robot_0": (x, y, heading)}})
    previous = "idle"
    for k in range(1, max_steps + 1):
        _, _, _, _, info = env.step(command)
        report = info["robot_0"]["fdi"]["continuous"]
        if previous == "running" and report["probe"] != "running":
            break
        previous = report["probe"]
    env.close()
    return BumperRecord(seed, fault, report["probe"], report["virtual_bumper"], report["isolated"], k)
