"""Seeded single runs of the FDI campaigns, shared by the tests and the benchmark runner.

A run is a pure function of its arguments: the same arguments give the same record in any
process, so campaigns can be split over workers freely.

* :func:`layer1_rollout`: one robot wandering with one layer-1 fault (or none); any number of
  detectors (:mod:`coopfdi_env.fdi.detectors`) watch the same measurements and commands, each
  scored on its own (:class:`DetectorOutcome`).
* :func:`layer1_run`: the same for one detector (default: the paper's bank), as a
  :class:`Layer1Record`.
* :func:`bumper_run`: a virtual-bumper scenario (section 3.4).

Envs are cached per process and reused across runs (``reset`` rebuilds the world from the seed,
so a reused env gives the same episode as a new one); :func:`clear_cache` drops them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from coopfdi_env.control.wander import WanderPolicy
from coopfdi_env.fdi.detectors import BankDetector, check_decision
from coopfdi_env.fdi.models import BankParams
from coopfdi_env.sim.config import NoiseParams, noise_preset
from coopfdi_env.sim.envs import SingleRobotEnv
from coopfdi_env.sim.faults import ACTUATOR_FAULTS
from coopfdi_env.wrappers.continuous import ContinuousFDI

__all__ = [
    "Layer1Record",
    "DetectorOutcome",
    "Layer1Rollout",
    "layer1_rollout",
    "layer1_run",
    "BumperRecord",
    "bumper_run",
    "layer1_env",
    "clear_cache",
]

_ENVS: dict[tuple, Any] = {}


def layer1_env(plant: str = "kinematic", noise: str | NoiseParams = "paper_layer1") -> SingleRobotEnv:
    """This process's ``SingleRobotEnv(plant=plant, noise=noise)``, built once and reused."""
    key = ("layer1", plant, noise)
    env = _ENVS.get(key)
    if env is None:
        env = _ENVS[key] = SingleRobotEnv(plant=plant, noise=noise)
    return env


def clear_cache() -> None:
    """Close and forget the cached envs."""
    for env in _ENVS.values():
        env.close()
    _ENVS.clear()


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


@dataclass(frozen=True)
class DetectorOutcome:
    """One detector's score in one layer-1 run.

    ``detection_s`` and ``isolation_s`` are measured from the onset (None when it never happened,
    or happened before the onset: a false alarm); ``first_detection_s`` is the absolute time of
    the first detection (None if never), so false alarms keep their time.
    """

    isolated: str | None
    false_alarm: bool
    detection_s: float | None
    isolation_s: float | None
    first_detection_s: float | None
    probe: str

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Layer1Rollout:
    """One layer-1 run: the scenario, how many steps were simulated, each detector's outcome."""

    seed: int
    fault: str | None
    onset_s: float | None
    steps: int  # steps simulated (fewer than planned when every detector had latched)
    planned_steps: int
    outcomes: dict[str, DetectorOutcome]


def layer1_rollout(
    seed: int,
    fault: str | None,
    detectors: Mapping[str, Any],
    *,
    plant: str = "kinematic",
    noise: str | NoiseParams = "paper_layer1",
    onset_range_s: tuple[float, float] = (1.0, 6.0),
    after_onset_s: float = 6.0,
    healthy_s: float = 30.0,
    stop_early: bool = True,
    trace: list | None = None,
) -> Layer1Rollout:
    """One robot wandering the arena with one fault (or none) at a random onset, watched by ``detectors``.

    The wander policy drives ahead with a varying bias between the wheels and spins away from
    what its sonar sees, so both wheels are excited. The run lasts ``after_onset_s`` after the
    onset, or ``healthy_s`` without a fault. ``detectors`` maps names to detector instances
    built for this env's robot, dt and noise (:func:`coopfdi_env.fdi.detectors.make_detector`); each
    is reset here and fed every step's ``y`` (1, 3) = [phi_dot, w_right, w_left] and ``u`` (1, 2)
    = the commanded wheel speeds (rad/s). A detector run alone may override the commands
    (``command_override``, the probe); one whose ``probes`` is True cannot share a rollout.

    With ``stop_early`` the run ends as soon as every detector latches (``latches`` True) and
    has detected and isolated: nothing it reports can change after that, so the outcomes are
    those of the full run. With ``trace`` (a list) the run goes to its end and appends, per
    step, ``(t_s, {name: Decision})``.
    """
    if fault is not None and fault not in ACTUATOR_FAULTS:
        raise ValueError(f"fault: expected None or one of {', '.join(ACTUATOR_FAULTS)}, got {fault!r}")
    if not detectors:
        raise ValueError("detectors: expected at least one detector")
    probing = [name for name, d in detectors.items() if getattr(d, "probes", False)]
    if probing and len(detectors) > 1:
        raise ValueError(
            f"detectors: {', '.join(probing)} override the commands (a probe) and must run alone, "
            f"got {len(detectors)} detectors"
        )
    (only,) = detectors.values() if len(detectors) == 1 else (None,)
    override = getattr(only, "command_override", None) if only is not None else None
    rng = np.random.default_rng([seed, 1])
    env = layer1_env(plant, noise)
    sim = env.sim
    dt = sim.dt_s
    if fault is None:
        onset, faults, steps = None, [], int(round(healthy_s / dt))
    else:
        onset = float(np.round(rng.uniform(*onset_range_s), 1))
        faults = [{"agent": "robot_0", "fault": fault, "onset_s": onset}]
        steps = int(round((onset + after_onset_s) / dt))
    items = list(detectors.items())
    for _, det in items:
        det.reset()
    obs, _ = env.reset(seed=seed, options={"faults": faults})
    latching = all(getattr(det, "latches", False) is True for _, det in items) and stop_early and trace is None
    policy = WanderPolicy(n_agents=1, seed=seed)
    n_det = len(items)
    detected_at: list[float | None] = [None] * n_det
    isolated_at: list[float | None] = [None] * n_det
    last: list[Any] = [None] * n_det
    y = np.empty((1, 3))
    k = 0
    for k in range(1, steps + 1):
        action = policy.act(0, obs[:5])  # the env validates and clips it, as the wrapper's adapter does
        if override is not None:
            action = override(np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0).reshape(1, 2)).reshape(-1)
        obs, *_ = env.step(action)
        m = sim.last
        y[0, 0] = m.rate_rad_s[0]
        y[0, 1:] = m.encoders_rad_s[0]
        u = sim.commands_rad_s
        t = k * dt
        done = latching
        decisions = {} if trace is not None else None
        for d, (name, det) in enumerate(items):
            dec = check_decision(det.update(y.copy(), u.copy()), 1, name)
            last[d] = dec
            if detected_at[d] is None and dec.detected[0]:
                detected_at[d] = t
            if isolated_at[d] is None and dec.isolated[0] is not None:
                isolated_at[d] = t
            if done and (detected_at[d] is None or dec.isolated[0] is None):
                done = False
            if decisions is not None:
                decisions[name] = dec
        if trace is not None:
            trace.append((round(t, 6), decisions))
        if done:
            break

    def since_onset(t):
        return None if t is None or onset is None or t < onset else round(t - onset, 6)

    outcomes = {}
    for d, (name, _) in enumerate(items):
        dec = last[d]
        first = detected_at[d]
        outcomes[name] = DetectorOutcome(
            isolated=None if dec is None else dec.isolated[0],
            false_alarm=first is not None and (onset is None or first < onset),
            detection_s=since_onset(first),
            isolation_s=since_onset(isolated_at[d]),
            first_detection_s=None if first is None else round(first, 6),
            probe="idle" if dec is None or dec.probe is None else str(dec.probe[0]),
        )
    return Layer1Rollout(seed, fault, onset, k, steps, outcomes)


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
    detector: Any = None,
) -> Layer1Record:
    """One robot wandering the arena with one fault (or none) at a random onset.

    The wander policy drives ahead with a varying bias between the wheels and spins away from
    what its sonar sees, so both wheels are excited. The run lasts ``after_onset_s`` after the
    onset, or ``healthy_s`` without a fault (or less: see :func:`layer1_rollout`; the record is
    the same). ``detector``: a detector instance (:mod:`coopfdi_env.fdi.detectors`) for this plant's
    robot; by default the paper's bank (:class:`~coopfdi_env.fdi.detectors.BankDetector`) with
    ``probe``, ``residual`` and ``params``, exactly as :class:`~coopfdi_env.wrappers.ContinuousFDI`
    runs it.
    """
    if fault is not None and fault not in ACTUATOR_FAULTS:
        raise ValueError(f"fault: expected None or one of {', '.join(ACTUATOR_FAULTS)}, got {fault!r}")
    if detector is None:
        if params is None:
            params = BankParams()
        if not isinstance(params, BankParams):
            raise TypeError(f"params: expected a BankParams, got {type(params).__name__}")
        params = dataclasses.replace(params, residual=residual)
        sim = layer1_env(plant, noise).sim
        detector = BankDetector(robot=sim.robot, dt_s=sim.dt_s, noise=sim.noise, n_robots=1, params=params, probe=probe)
    name = getattr(detector, "name", "detector")
    run = layer1_rollout(
        seed,
        fault,
        {name: detector},
        plant=plant,
        noise=noise,
        onset_range_s=onset_range_s,
        after_onset_s=after_onset_s,
        healthy_s=healthy_s,
    )
    o = run.outcomes[name]
    return Layer1Record(seed, fault, run.onset_s, o.isolated, o.false_alarm, o.detection_s, o.isolation_s, o.probe)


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


def bumper_run(
    seed: int,
    fault: str | None = None,
    *,
    max_steps: int = 80,
    params: BankParams | None = None,
    residual: str = "innovation",
    trace: list | None = None,
) -> BumperRecord:
    """A virtual-bumper scenario of section 3.4 on the pymunk plant, ``probe="auto"``.

    Without ``fault``: the robot starts touching a wall, facing into it at up to 30 degrees, and
    drives an arc into it (one wheel at 0.6-0.9 of its limit, the other at 0.2-0.5). Pressed
    against the wall, friction holds back its turn: to layer 1 this looks like a slipping or
    stuck wheel on the fast side. Reversing that wheel frees the robot. With a slip or stuck
    ``fault`` (onset 0.5 s): the same commands in the open, where reversing changes nothing.
    The run ends when the first probe ends, or after ``max_steps``. With ``trace`` (a list), the
    layer-1 report of every step is appended as ``(t_s, report)``.
    """
    from coopfdi_env.sim.config import ArenaParams

    rng = np.random.default_rng([seed, 7])
    key = ("bumper", residual, params)
    env = _ENVS.get(key)
    if env is None:  # built once per process and reused: reset rebuilds the world and clears the layer
        env = _ENVS[key] = ContinuousFDI(
            SingleRobotEnv(plant="pymunk", arena=ArenaParams(n_obstacles=0)),
            probe="auto",
            residual=residual,
            params=params,
        )
    heading = rng.uniform(-30.0, 30.0)
    y = rng.uniform(1.0, 3.0)
    fast, slow = rng.uniform(0.6, 0.9), rng.uniform(0.2, 0.5)
    command = np.array([fast, slow] if rng.random() < 0.5 else [slow, fast], np.float32)
    faults = [] if fault is None else [{"agent": "robot_0", "fault": fault, "onset_s": 0.5}]
    x = 4.0 - env.unwrapped.sim.robot.body_radius_m - 0.01 if fault is None else 2.0
    env.reset(seed=seed, options={"faults": faults, "poses": {"robot_0": (x, y, heading)}})
    dt = env.unwrapped.sim.dt_s
    previous = "idle"
    for k in range(1, max_steps + 1):
        _, _, _, _, info = env.step(command)
        report = info["robot_0"]["fdi"]["continuous"]
        if trace is not None:
            trace.append((round(k * dt, 6), report))
        if previous == "running" and report["probe"] != "running":
            break
        previous = report["probe"]
    return BumperRecord(seed, fault, report["probe"], report["virtual_bumper"], report["isolated"], k)


# --------------------------------------------------------------------------------------------
# coopfdi sweep: one rollout, its decisions replayed at every (P_DT, P_IS)
# --------------------------------------------------------------------------------------------


def point_key(p_detect: float, p_isolate: float) -> str:
    return f"{p_detect:g}|{p_isolate:g}"


def replay_decisions(
    p: np.ndarray, p_detect: float, p_isolate: float, detect_steps: int
) -> tuple[int | None, int | None, int | None]:
    """ContinuousDetector's probe-off rule on a probability trajectory ``p`` (T, 8).

    Detected at the first step k (0-based) where P(H0) < P_DT for ``detect_steps`` consecutive
    steps; isolated at the first step from there on where the largest P(H1..H7) exceeds P_IS,
    as that hypothesis (the first of equals). Returns (detection step, isolation step, isolated
    hypothesis index 1..7), None where it did not happen.
    """
    low = p[:, 0] < p_detect
    run = 0
    detect = None
    for k, is_low in enumerate(low.tolist()):
        run = run + 1 if is_low else 0
        if run >= detect_steps:
            detect = k
            break
    if detect is None:
        return None, None, None
    faults = p[detect:, 1:]
    above = np.flatnonzero(faults.max(axis=1) > p_isolate)
    if above.size == 0:
        return detect, None, None
    k = int(above[0])
    return detect, detect + k, 1 + int(np.argmax(faults[k]))


def _noise(scale: float):
    base = noise_preset("paper_layer1")
    return dataclasses.replace(base, encoder_rad_s=base.encoder_rad_s * scale, rate_rad_s=base.rate_rad_s * scale)


_BANKS: dict = {}


def sweep_record(config: dict, plant: str, scale: float, mode: str | None, seed: int) -> dict:
    """One rollout at noise ``scale`` (``coopfdi sweep``), scored at every (P_DT, P_IS) point of ``config``.

    ``mode`` (None or a layer-1 fault) and ``seed`` are the run's scenario (drawn by
    :mod:`coopfdi_env.runner.tasks`); the bank's probabilities are recorded at every step and
    the paper's decision rule replayed on them (:func:`replay_decisions`).
    """
    noise = _noise(scale)
    env = layer1_env(plant, noise)
    key = (plant, noise)
    det = _BANKS.get(key)
    if det is None:
        sim = env.sim
        det = _BANKS[key] = BankDetector(robot=sim.robot, dt_s=sim.dt_s, noise=sim.noise)
    trace: list = []
    run = layer1_rollout(
        seed,
        mode,
        {"bank": det},
        plant=plant,
        noise=noise,
        onset_range_s=tuple(config["onset_range_s"]),
        after_onset_s=config["after_onset_s"],
        healthy_s=config["healthy_s"],
        trace=trace,
    )
    p = np.array([d["bank"].probabilities[0] for _, d in trace])
    dt = env.sim.dt_s
    onset = run.onset_s
    points = {}
    for pd in config["p_detect"]:
        for pi in config["p_isolate"]:
            kd, ki, j = replay_decisions(p, pd, pi, config["detect_steps"])
            td = None if kd is None else round((kd + 1) * dt, 6)
            ti = None if ki is None else round((ki + 1) * dt, 6)
            fa = td is not None and (onset is None or td < onset)
            points[point_key(pd, pi)] = {
                "false_alarm": fa,
                "detection_s": None if td is None or onset is None or td < onset else round(td - onset, 6),
                "isolation_s": None if ti is None or onset is None or ti < onset else round(ti - onset, 6),
                "isolated": None if j is None else ACTUATOR_FAULTS[j - 1],
            }
    return {"seed": seed, "fault": mode, "onset_s": onset, "points": points}
