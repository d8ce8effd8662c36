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
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from coopfdi_env.control.wander import WanderPolicy
from coopfdi_env.fdi.detectors import BankDetector, check_decision
from coopfdi_env.fdi.models import BankParams
from coopfdi_env.sim.config import NoiseParams, noise_preset
from coopfdi_env.sim.envs import SingleRobotEnv
from coopfdi_env.sim.faults import ACTUATOR_FAULTS, MAX_FAULTS_PER_ROBOT, FaultSpec
from coopfdi_env.wrappers.batched import batched_env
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
    fault: str | None | tuple[FaultSpec, ...]  # the scenario's (layer1_scenario)
    onset_s: float | None  # the earliest onset
    steps: int  # steps simulated (fewer than planned when every detector had latched)
    planned_steps: int
    outcomes: dict[str, DetectorOutcome]


def layer1_scenario(
    seed: int,
    fault: str | None | tuple[FaultSpec, ...],
    onset_range_s,
    after_onset_s: float,
    healthy_s: float,
    dt_s: float,
):
    """A layer-1 run's scenario from its seed: (onset_s, reset ``faults`` option, planned steps).

    ``fault`` None or an actuator fault (the campaign's): the onset is drawn uniformly in
    ``onset_range_s`` from ``default_rng([seed, 1])``, rounded to 0.1 s; the run lasts ``after_onset_s``
    after it, or ``healthy_s`` without a fault.

    ``fault`` a tuple of :class:`~coopfdi_env.sim.faults.FaultSpec` (beyond the paper: profiles, two
    faults on different components; robot 0's actuator faults, at most two): nothing is drawn, the
    option is the specs' (:meth:`FaultSpec.option`, in slot order), ``onset_s`` the earliest of their
    onsets, and the run lasts ``after_onset_s`` after the last fault reaches its full level (its onset,
    plus ``ramp_s`` for an incipient one); an empty tuple is a healthy run of ``healthy_s``. For one
    abrupt fault this is the campaign's rule."""
    if isinstance(fault, tuple):
        specs = fault
        bad = [s for s in specs if not isinstance(s, FaultSpec) or s.robot != 0 or s.fault not in ACTUATOR_FAULTS]
        if bad or len(specs) > MAX_FAULTS_PER_ROBOT:
            raise ValueError(
                f"fault: expected None, one of {', '.join(ACTUATOR_FAULTS)}, or a tuple of at most "
                f"{MAX_FAULTS_PER_ROBOT} FaultSpec of robot 0's actuator faults; got {fault!r}"
            )
        if not specs:
            return None, [], int(round(healthy_s / dt_s))
        option = [spec.option(("robot_0",)) for spec in specs]
        onset = min(float(spec.onset_s) for spec in specs)
        full = max(float(spec.onset_s) + (spec.ramp_s or 0.0) for spec in specs)
        return onset, option, int(round((full + after_onset_s) / dt_s))
    if fault is not None and fault not in ACTUATOR_FAULTS:
        raise ValueError(f"fault: expected None or one of {', '.join(ACTUATOR_FAULTS)}, got {fault!r}")
    if fault is None:
        return None, [], int(round(healthy_s / dt_s))
    onset = float(np.round(np.random.default_rng([seed, 1]).uniform(*onset_range_s), 1))
    return onset, [{"agent": "robot_0", "fault": fault, "onset_s": onset}], int(round((onset + after_onset_s) / dt_s))


def layer1_rollouts(
    scenarios: list[tuple[int, str | None | tuple[FaultSpec, ...]]],
    detectors: list[tuple[str, Any, bool]],
    *,
    plant: str = "kinematic",
    noise: str | NoiseParams = "paper_layer1",
    onset_range_s: tuple[float, float] = (1.0, 6.0),
    after_onset_s: float = 6.0,
    healthy_s: float = 30.0,
    stop_early: bool = True,
    trace: list | None = None,
    seed_mode: str = "exact",
    step_hook: Callable[[int, np.ndarray, Any, list], None] | None = None,
    steps: int | None = None,
    poses: Mapping | None = None,
) -> list[Layer1Rollout]:
    """Runs of one robot wandering the arena, one per ``(seed, fault)`` scenario, as the teams of one
    batched env (``coopfdi_env.batched_env``, no FDI layers): the one loop of every layer-1 run.
    ``fault``: None, an actuator fault at an onset drawn from the seed (the campaign), or a tuple of
    robot 0's fault specs, given as they are (:func:`layer1_scenario`); the rollout's ``fault`` is the
    scenario's, its ``onset_s`` the earliest onset, from which every outcome's times count.

    ``detectors``: ``(name, detector, batched)`` each; ``batched`` True: one detector whose robots are
    the runs (its rows must not depend on each other, as the Kalman bank's), else a list of one
    instance per run. Each is reset here and fed every step's ``y`` = [phi_dot, w_right, w_left] and
    ``u`` = the commanded wheel speeds (rad/s), (runs, 3) and (runs, 2) or (1, .) per instance. A lone
    run's lone detector may override the commands (``command_override``, the probe). In exact seed mode
    each run is the scalar ``SingleRobotEnv`` reset with its seed, bit for bit. With ``stop_early`` a
    run ends as soon as every detector latches (``latches`` True) and has detected and isolated:
    nothing it reports can change after that. With ``trace`` (a list; one run only) the run goes to
    its end and appends, per step, ``(t_s, {name: Decision})``.

    ``step_hook`` (None: none) is called after every step, once the detectors have updated, as
    ``step_hook(k, live, env, decisions)``: ``k`` the step (1, 2, ...; the time is ``k`` dt),
    ``live`` the (runs,) bool mask of the runs this step belongs to (a run that has ended still
    steps with the batch, its rows to be ignored), ``env`` the batched env (``env.sim.last`` the
    readings, ``env.sim.commands_rad_s`` the commands, ``env.sim.faults`` and
    ``env.sim.in_collision`` the truth), ``decisions`` per detector in order the step's Decision:
    one over the runs for a batched detector, else a list of one per run (None where not live).
    It must not change what it is given.

    ``steps`` (None: each run's planned length, :func:`layer1_scenario`) makes every run last that many
    steps instead (a scenario file's ``duration_s``, ``coopfdi dataset --scenario``); ``poses`` (None:
    none) is the reset option ``poses`` of every run (``{"robot_0": (x_m, y_m, heading_deg)}``).
    """
    if not detectors:
        raise ValueError("detectors: expected at least one detector")
    E = len(scenarios)
    if trace is not None and E != 1:
        raise ValueError(f"trace: expected one run, got {E}")
    overrides = [getattr(d if b else d[0], "command_override", None) for _, d, b in detectors]
    probing = [name for (name, d, b) in detectors if getattr(d if b else d[0], "probes", False)]
    if probing and (len(detectors) > 1 or E > 1):
        raise ValueError(
            f"detectors: {', '.join(probing)} override the commands (a probe) and must run alone, "
            f"got {len(detectors)} detectors over {E} runs"
        )
    override = overrides[0] if len(detectors) == 1 and E == 1 else None
    dt = _DT_S
    runs = [
        (seed, fault, *layer1_scenario(seed, fault, onset_range_s, after_onset_s, healthy_s, dt))
        for seed, fault in scenarios
    ]
    if steps is not None:
        runs = [(*r[:4], int(steps)) for r in runs]
    planned = np.array([r[4] for r in runs])
    env = batched_env(
        E, plant=plant, layers="none", seed_mode=seed_mode, n_robots=1, noise=noise, max_cycles=int(planned.max()) + 1
    )
    for _, det, batched in detectors:
        for d in [det] if batched else det:
            d.reset()
    obs, _ = env.reset(
        seed=[r[0] for r in runs], options=[{"faults": r[3], **({"poses": dict(poses)} if poses else {})} for r in runs]
    )
    policies = [WanderPolicy(n_agents=1, seed=r[0]) for r in runs]
    n_det = len(detectors)
    detected_at = np.full((n_det, E), np.nan)
    isolated_at = np.full((n_det, E), np.nan)
    last: list[list[Any]] = [[None] * E for _ in range(n_det)]  # each run's last Decision, per detector
    stopped = np.zeros(E, dtype=np.int64)  # the step each run ended at (0: running)
    action = np.zeros((E, 1, 2), np.float32)
    latching = (
        stop_early
        and trace is None
        and all(getattr(d if b else d[0], "latches", False) is True for _, d, b in detectors)
    )
    for k in range(1, int(planned.max()) + 1):
        live = stopped == 0
        if not live.any():
            break
        for e in np.flatnonzero(live).tolist():
            action[e, 0] = policies[e].act(0, obs[e, 0, :5])
        if override is not None:
            clipped = np.clip(np.asarray(action[0], dtype=np.float64), -1.0, 1.0)
            action[0] = override(clipped.reshape(1, 2)).reshape(1, 2)
        obs, *_ = env.step(action)
        m = env.sim.last
        y = np.column_stack([m.rate_rad_s[:, 0], m.encoders_rad_s[:, 0]])
        u = env.sim.commands_rad_s[:, 0]
        t = k * dt
        done = live & latching
        decisions = {} if trace is not None else None
        step_decisions: list = []
        for d, (name, det, batched) in enumerate(detectors):
            if batched:
                dec = check_decision(det.update(y.copy(), u.copy()), E, name)
                per_run = [_Row(dec, e) for e in range(E)]
                step_decisions.append(dec)
            else:
                per_run = [None] * E
                raw: list = [None] * E
                for e in np.flatnonzero(live).tolist():
                    one = check_decision(det[e].update(y[e : e + 1].copy(), u[e : e + 1].copy()), 1, name)
                    per_run[e] = _Row(one, 0)
                    raw[e] = one
                    if decisions is not None:
                        decisions[name] = one
            if not batched:
                step_decisions.append(raw)
            if batched and decisions is not None:
                decisions[name] = dec
            for e in np.flatnonzero(live).tolist():
                row = per_run[e]
                last[d][e] = row
                if np.isnan(detected_at[d, e]) and row.detected:
                    detected_at[d, e] = t
                if np.isnan(isolated_at[d, e]) and row.isolated is not None:
                    isolated_at[d, e] = t
                if done[e] and (np.isnan(detected_at[d, e]) or row.isolated is None):
                    done[e] = False
        if trace is not None:
            trace.append((round(t, 6), decisions))
        if step_hook is not None:
            step_hook(k, live, env, step_decisions)
        stopped[done | (live & (k >= planned))] = k
    out = []
    for e, (seed, fault, onset, _, steps) in enumerate(runs):
        outcomes = {}
        for d, (name, _, _) in enumerate(detectors):
            first = None if np.isnan(detected_at[d, e]) else float(detected_at[d, e])
            iso = None if np.isnan(isolated_at[d, e]) else float(isolated_at[d, e])
            row = last[d][e]
            outcomes[name] = DetectorOutcome(
                isolated=None if row is None else row.isolated,
                false_alarm=first is not None and (onset is None or first < onset),
                detection_s=_since(first, onset),
                isolation_s=_since(iso, onset),
                first_detection_s=None if first is None else round(first, 6),
                probe="idle" if row is None or row.probe is None else str(row.probe),
            )
        out.append(Layer1Rollout(seed, fault, onset, int(stopped[e]), steps, outcomes))
    return out


_DT_S = 0.1  # the layer-1 env's control interval (the envs' default)


@dataclass(frozen=True)
class _Row:
    """Run e's entries of a Decision."""

    detected: bool
    isolated: str | None
    probe: Any

    def __init__(self, dec, e: int):
        object.__setattr__(self, "detected", bool(dec.detected[e]))
        object.__setattr__(self, "isolated", dec.isolated[e])
        object.__setattr__(self, "probe", None if dec.probe is None else dec.probe[e])


def _since(time: float | None, onset: float | None) -> float | None:
    """A time from the onset (None before the onset or without one)."""
    return None if time is None or onset is None or time < onset else round(time - onset, 6)


def layer1_rollout(
    seed: int,
    fault: str | None | tuple[FaultSpec, ...],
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
    """One robot wandering the arena with one fault (or none) at a random onset, watched by ``detectors``:
    :func:`layer1_rollouts` with one run.

    The wander policy drives ahead with a varying bias between the wheels and spins away from
    what its sonar sees, so both wheels are excited. The run lasts ``after_onset_s`` after the
    onset, or ``healthy_s`` without a fault. ``detectors`` maps names to detector instances
    built for this env's robot, dt and noise (:func:`coopfdi_env.fdi.detectors.make_detector`); each
    is reset here and fed every step's ``y`` (1, 3) = [phi_dot, w_right, w_left] and ``u`` (1, 2)
    = the commanded wheel speeds (rad/s). A detector run alone may override the commands
    (``command_override``, the probe); one whose ``probes`` is True cannot share a rollout.
    ``stop_early`` and ``trace`` as :func:`layer1_rollouts` has them; ``fault`` may also be a tuple of
    robot 0's fault specs, as there.
    """
    if not detectors:
        raise ValueError("detectors: expected at least one detector")
    return layer1_rollouts(
        [(seed, fault)],
        [(name, [det], False) for name, det in detectors.items()],
        plant=plant, noise=noise, onset_range_s=onset_range_s, after_onset_s=after_onset_s,
        healthy_s=healthy_s, stop_early=stop_early, trace=trace,
    )[0]  # fmt: skip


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
