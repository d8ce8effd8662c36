"""The layer-2 campaign: seeded sequences of meetings of three robots, as the paper's section 4.2 ran them.

The cooperative layer tests sensors only when two robots meet (paper section 4). The paper's
simulation campaign "assumed that the robots are close together whenever a sensor check is
made" (section 4.2); :func:`layer2_runs` does the same in the real env: within **one episode**
(so the diagnoser keeps its history), before each meeting the robots are moved into meeting
poses (:func:`coopfdi_env.sim.world.meeting_poses`) by ``BatchSim.teleport``, then the team is
stepped with the wheels at rest until its cooperative layer's diagnoser completes the meeting.
Nothing bypasses the diagnoser's message model: the robots' own sensors (with their noise and
faults) produce every reading, the layer feeds them to the diagnoser, and the meeting starts only
when the diagnoser's own handshake holds (each sees the other squarely, near enough). The runs of
a batch are the teams of one batched env; :func:`layer2_run` is the batch of one. The closed-loop
alternative (robots that drive to each other, :func:`layer2_closed_run`) runs
:class:`coopfdi_env.control.meeting.MeetingPolicy` on the CooperativeFDI wrapper.

A run is a pure function of its arguments.
"""

from __future__ import annotations

import dataclasses
import itertools
import numbers
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from coopfdi_env.control.meeting import APPROACH, HOLD, MeetingParams, MeetingPolicy
from coopfdi_env.fdi.cooperative import SENSORS, CooperativeDiagnoser, CoopParams
from coopfdi_env.sim.config import ArenaParams, NoiseParams, RobotParams
from coopfdi_env.sim.envs import CoopFDIParallelEnv
from coopfdi_env.sim.faults import SENSOR_FAULTS
from coopfdi_env.sim.world import meeting_poses
from coopfdi_env.wrappers.batched import batched_env, team_info
from coopfdi_env.wrappers.cooperative import CooperativeFDI, find_diagnoser

__all__ = ["PAIRS", "Layer2Record", "Layer2ClosedRecord", "layer2_runs", "layer2_run", "layer2_closed_run"]

PAIRS = ((0, 1), (1, 2), (0, 2))  # one round: every pair of the three robots meets once
DISTANCE_RANGE_M = (0.3, 1.2)  # the gaps of the open-loop meetings, drawn uniformly
MISALIGNMENT_DEG = 1.0  # the meeting poses' heading error


@dataclass(frozen=True)
class Layer2Record:
    """What one layer-2 run measured.

    ``reports[i]`` is robot i's final ``info[agent]["fdi"]["cooperative"]``. ``false_alarm``: a
    healthy robot's sensor ended ``suspect`` or ``faulty`` (in a healthy run: any status other
    than ``ok``). ``correct``: the faulty robot's sensor ended ``faulty`` with the right kind and
    no other sensor is ``faulty``; in a healthy run, every status is ``ok``.
    ``magnitude_error_percent``: ``100 |estimate - truth| / |truth|`` for an offset identified and
    sized on the right robot, else None (an offset of unknown size is right, but not sized).
    ``healthy_tests`` / ``healthy_test_failures``: pairwise tests (one per sensor per meeting)
    between two healthy sensors, and how many failed: false alarms at the level of single tests,
    before the coordination layer weighs them.
    """

    seed: int
    fault: str | None
    robot: int | None
    magnitude: float | None
    reports: tuple[dict, ...]
    false_alarm: bool
    correct: bool
    magnitude_error_percent: float | None
    meetings: int
    steps: int
    healthy_tests: int
    healthy_test_failures: int

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Layer2ClosedRecord(Layer2Record):
    """What one closed-loop layer-2 run measured: a :class:`Layer2Record`, and

    ``approach_to_test_s``: per completed meeting, the time from the start of the approach to the
    completed test, s; ``time_s``: the run's length; ``finished``: every pair met ``rounds``
    times before ``max_s``; ``healthy_sonar_tests`` / ``healthy_compass_tests``: the healthy pair
    tests per sensor (their sum is ``healthy_tests``); ``void_sonar_tests``: sonar tests made void
    because both sonars ranged something between the robots (not in the ledger, not counted above);
    ``faulty_tests`` / ``faulty_test_failures``: the tests of the faulty sensor (not void), and how
    many failed (its per-test detection).
    """

    approach_to_test_s: tuple[float, ...]
    time_s: float
    finished: bool
    healthy_sonar_tests: int
    healthy_compass_tests: int
    void_sonar_tests: int
    faulty_tests: int
    faulty_test_failures: int


_ENVS: dict[tuple, object] = {}  # one wrapped env per configuration and process, reused across runs


def _layer2_env(plant: str, noise, sample_count, params, arena, robot, physics_substeps: int, max_cycles: int = 600):
    key = (plant, noise, sample_count, params, arena, robot, physics_substeps, max_cycles)
    env = _ENVS.get(key)
    if env is None:
        base = CoopFDIParallelEnv(
            plant=plant, noise=noise, arena=arena, robot=robot, physics_substeps=physics_substeps, max_cycles=max_cycles
        )
        env = CooperativeFDI(base, sample_count=sample_count, params=params, meeting=params.meeting)
        if len(_ENVS) >= 16:
            _ENVS.clear()
        _ENVS[key] = env
    return env


def _names(sim, pair: Sequence[int]) -> tuple[str, ...]:
    return tuple(sim.agents[k] for k in pair)


OPEN_LOOP_OFFSETS = (2.0, 10.0)  # offsets, in thresholds, of the open-loop (paper) campaign
CLOSED_LOOP_OFFSETS = (2.0, 10.0)  # ... and of the closed-loop one: the same (see layer2_closed_run)


def _draw_magnitude(
    rng: np.random.Generator, fault: str, params: CoopParams, robot: RobotParams, offsets=OPEN_LOOP_OFFSETS
) -> float:
    """Offsets ``offsets`` thresholds with a random sign; stuck readings uniform over a useful range."""
    lo, hi = offsets
    if fault == "sonar_offset":
        return float(rng.uniform(lo, hi) * params.threshold_sonar_m * rng.choice([-1.0, 1.0]))
    if fault == "compass_offset":
        return float(rng.uniform(lo, hi) * params.threshold_compass_deg * rng.choice([-1.0, 1.0]))
    if fault == "sonar_stuck":
        return float(rng.uniform(0.2, robot.sonar_range_m))
    return float(rng.uniform(0.0, 360.0))


def _round_orders(rng: np.random.Generator, rounds: int, pairs: Sequence[tuple[int, int]]) -> list[tuple[int, int]]:
    """``rounds`` seeded permutations of ``pairs``, no pair twice in a row across a round's edge.

    A pair that has just met must separate before the diagnoser lets it meet again; with the
    robots moved instantly that would cost a step, so a round that would start with the pair
    that ended the last one is rotated by one instead.
    """
    order: list[tuple[int, int]] = []
    for _ in range(rounds):
        perm = [tuple(pairs[k]) for k in rng.permutation(len(pairs))]
        if order and len(perm) > 1 and perm[0] == order[-1]:
            perm = perm[1:] + perm[:1]
        order.extend(perm)
    return order


class _Schedule:
    """One open-loop run's meetings, step by step: before each meeting its robots are teleported into
    meeting poses (a pair meeting again first stands back to back for one step, so that the diagnoser
    sees it separate), then the team stands at rest until the meeting completes or is given up."""

    def __init__(self, rng, order: list, n_readings: int, distance_range_m, misalignment_deg: float):
        self.rng, self.order, self.n_readings = rng, order, n_readings
        self.distance_range_m, self.misalignment_deg = distance_range_m, misalignment_deg
        self.next, self.previous, self.phase, self.count, self.done, self.steps = 0, None, "pair", 0, 0, 0
        self.poses: dict | None = None

    def before_step(self, sim, k: int, diagnoser) -> None:
        """The draws and teleports of team k before the batch's step."""
        if self.phase == "pair":
            pair = self.order[self.next]
            distance = float(self.rng.uniform(*self.distance_range_m))
            self.poses = meeting_poses(
                self.rng, pair, distance, sim.arena, sim.robot, self.misalignment_deg, n_robots=sim.n,
                layout=sim.layouts[k],
            )  # fmt: skip
            if pair == self.previous:  # it must separate first: one step back to back
                names = _names(sim, pair)
                away = {a: (x, y, h + 180.0) for a, (x, y, h) in self.poses.items() if a in names}
                sim.teleport(k, {**self.poses, **away})
                self.phase = "separate"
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


def layer2_runs(
    scenarios: Sequence[tuple[int, str | None]],
    *,
    plant: str = "pymunk",
    noise: str | NoiseParams = "paper_layer2",
    sample_count: str | int | None = "eq14",
    rounds: int = 3,
    params: CoopParams | None = None,
    pairs: Sequence[tuple[int, int]] = PAIRS,
    distance_range_m: tuple[float, float] = DISTANCE_RANGE_M,
    misalignment_deg: float = MISALIGNMENT_DEG,
    arena: ArenaParams | None = None,
    robot: RobotParams | None = None,
    physics_substeps: int = 4,
    robot_index: int | None = None,
    seed_mode: str = "exact",
) -> list[Layer2Record]:
    """Open-loop layer-2 runs, one per ``(seed, fault)`` scenario, as the teams of one batched env
    with layer 2 (``coopfdi_env.batched_env(layers="cooperative")``), in lockstep: the one loop of
    every open-loop run (:func:`layer2_run` is its batch of one). A run that has ended is scored then;
    its team stands at rest until the slowest run ends. In exact seed mode each run is its scalar
    env's episode, bit for bit. The arguments are :func:`layer2_run`'s."""
    lo, hi = distance_range_m
    if not 0.0 < lo <= hi:
        raise ValueError(f"distance_range_m: expected 0 < low <= high, got {distance_range_m!r}")
    if not scenarios:
        raise ValueError("scenarios: expected at least one (seed, fault)")
    for _, fault in scenarios[1:]:
        _check_run(fault, rounds, params, robot, robot_index)
    params, robot = _check_run(scenarios[0][1], rounds, params, robot, robot_index)
    if sample_count is not None:
        params = dataclasses.replace(params, sample_count=sample_count)  # validated there
    agents = tuple(f"robot_{i}" for i in range(3))
    runs = []
    for seed, fault in scenarios:
        rng = np.random.default_rng([seed, 2])
        faulty, magnitude, faults = _draw_fault(rng, fault, params, robot, robot_index, agents)
        runs.append((seed, fault, rng, faulty, magnitude, faults))
    E = len(runs)
    env = batched_env(
        E, plant=plant, layers="cooperative", seed_mode=seed_mode, noise=noise, coop_params=params,
        meeting=params.meeting, max_cycles=600, autoreset=False, arena=arena, robot=robot,
        physics_substeps=physics_substeps,
    )  # fmt: skip
    infos = env.reset(seed=[r[0] for r in runs], options=[{"faults": r[5]} for r in runs])[1]
    sim = env.sim
    diagnosers = [layer.diagnoser for layer in env.cooperative]
    n_readings = diagnosers[0].n_readings
    schedules = [
        _Schedule(r[2], _round_orders(r[2], rounds, pairs), n_readings, distance_range_m, misalignment_deg)
        for r in runs
    ]
    rest = np.zeros((E, sim.n, 2), np.float32)
    records: list[Layer2Record | None] = [None] * E
    live = list(range(E))
    while live:
        for k in live:
            schedules[k].before_step(sim, k, diagnosers[k])
        infos = env.step(rest)[4]
        ended = [k for k in live if schedules[k].after_step(diagnosers[k])]
        for k in ended:  # (idle steps the batch has not handed to the diagnoser change no status or meeting)
            seed, fault, _, faulty, magnitude, _ = runs[k]
            info = team_info(infos, k, sim.agents)
            reports = tuple(info[a]["fdi"]["cooperative"] for a in sim.agents)
            records[k] = _score(seed, fault, faulty, magnitude, reports, diagnosers[k], schedules[k].steps)
        live = [k for k in live if records[k] is None]
    return records


def layer2_run(
    seed: int,
    fault: str | None,
    *,
    plant: str = "pymunk",
    noise: str | NoiseParams = "paper_layer2",
    sample_count: str | int = "eq14",
    rounds: int = 3,
    params: CoopParams | None = None,
    pairs: Sequence[tuple[int, int]] = PAIRS,
    distance_range_m: tuple[float, float] = DISTANCE_RANGE_M,
    misalignment_deg: float = MISALIGNMENT_DEG,
    arena: ArenaParams | None = None,
    robot: RobotParams | None = None,
    physics_substeps: int = 4,
    robot_index: int | None = None,
) -> Layer2Record:
    """A seeded sequence of meetings of three robots, one sensor fault (or none) from the start.

    The fault (``"sonar_offset"``, ``"sonar_stuck"``, ``"compass_offset"``, ``"compass_stuck"``
    or None) is on a random robot from onset 0, its magnitude drawn: offsets 2x-10x the test's
    threshold (``params``) with a random sign, stuck readings uniform in [0.2, sonar range] m or
    [0, 360) deg. Then ``rounds`` rounds, each the ``pairs`` in a seeded random order; for each
    meeting the robots are teleported into :func:`~coopfdi_env.sim.world.meeting_poses` (a new
    gap drawn uniformly from ``distance_range_m``, new headings) and the env is stepped, wheels at rest, until the
    diagnoser completes the meeting (``n_readings`` steps; at most 3 more before the meeting is
    given up, which shows as fewer ``meetings``). Everything goes through the real env and the
    cooperative layer, in one episode. ``pairs=((0, 1),)`` is the two-robots-only case
    (a pair meeting twice in a row is first turned back to back for one step, so that the
    diagnoser sees it separate). ``robot_index`` fixes the faulty robot instead of drawing it.

    ``sample_count`` overrides ``params.sample_count``, as in CooperativeFDI. ``arena=None``: the
    env's default arena (pillars from the seed, avoided). ``physics_substeps`` is passed to the
    env; the robots stand still while they measure, so it changes the cost, not the record. A run
    is a pure function of its arguments: :func:`layer2_runs` with one run.
    """
    return layer2_runs(
        [(seed, fault)], plant=plant, noise=noise, sample_count=sample_count, rounds=rounds, params=params,
        pairs=pairs, distance_range_m=distance_range_m, misalignment_deg=misalignment_deg, arena=arena,
        robot=robot, physics_substeps=physics_substeps, robot_index=robot_index,
    )[0]  # fmt: skip


def layer2_closed_run(
    seed: int,
    fault: str | None,
    *,
    plant: str = "pymunk",
    noise: str | NoiseParams = "paper_layer2",
    sample_count: str | int = "eq14",
    rounds: int = 2,
    max_s: float = 90.0,
    params: CoopParams | None = None,
    behaviour: MeetingParams | None = None,
    arena: ArenaParams | None = None,
    robot: RobotParams | None = None,
    physics_substeps: int = 4,
    robot_index: int | None = None,
    magnitude: float | None = None,
) -> Layer2ClosedRecord:
    """Layer 2 in closed loop: three robots drive to meet among the pillars, no teleporting.

    The fault is drawn as in :func:`layer2_run` (none or one sensor fault, from onset 0, on a
    random robot), offsets 2-10 thresholds (``CLOSED_LOOP_OFFSETS``: sonar offsets of 0.1-0.5 m
    either way). The robots meet 0.15-0.25 m apart, where a sonar offset more negative than the
    gap reads 0 m; that test isolates the sonar but cannot size it, and the pair then meets again
    in the paper's geometry, 0.6-1.5 m apart, where it can (``CooperativeDiagnoser.needs_sizing``).
    The robots run :class:`~coopfdi_env.control.meeting.MeetingPolicy` (settings
    ``behaviour``), told by the diagnoser when their meeting has completed, in the env's default
    arena (pillars drawn from the seed; ``arena`` to change it), until every pair has completed
    ``rounds`` meetings and no sonar needs sizing, or ``max_s`` has passed. ``params.meeting`` chooses the handshake:
    ``CoopParams(meeting="close")`` by default here (``params=None``), ``"paper"`` for the paper's.
    Besides the :class:`Layer2Record` figures, the record gives per completed meeting the time from
    the start of the approach (the first step at which either robot of the pair targeted the
    other, since their last meeting) to the completed test. ``robot_index`` and ``magnitude`` fix
    the faulty robot and the fault's magnitude instead of drawing them.
    """
    max_cycles = int(round(float(max_s) / 0.1)) if max_s > 0 else 0
    if max_cycles < 1:
        raise ValueError(f"max_s: expected a duration >= 0.1 s, got {max_s!r}")
    params = CoopParams(meeting="close") if params is None else params
    params, robot = _check_run(fault, rounds, params, robot, robot_index)
    behaviour = MeetingParams(body_radius_m=robot.body_radius_m) if behaviour is None else behaviour
    env = _layer2_env(plant, noise, sample_count, params, arena, robot, physics_substeps, max_cycles)
    sim = env.unwrapped.sim
    diagnoser = find_diagnoser(env)
    rng = np.random.default_rng([seed, 3])
    given = magnitude
    faulty, magnitude, faults = _draw_fault(rng, fault, params, robot, robot_index, sim.agents, CLOSED_LOOP_OFFSETS)
    if given is not None and faults:  # the magnitude given instead of the one drawn (the draws stay the same)
        magnitude = faults[0]["magnitude"] = float(given)
    obs, infos = env.reset(seed=seed, options={"faults": faults})
    policy = MeetingPolicy(
        sim.n,
        params=behaviour,
        seed=seed,
        done=lambda i, j: any(set(m.robots) == {i, j} for m in diagnoser.last_meetings),
    )
    met = dict.fromkeys(itertools.combinations(range(sim.n), 2), 0)
    since: dict[tuple[int, int], int] = {}  # (i, j): the step robot i started targeting j
    durations: list[float] = []
    sizing = diagnoser.needs_sizing
    while env.agents and (min(met.values()) < rounds or any(sizing(i) for i in range(sim.n))):
        obs, _, _, _, infos = env.step(policy(obs))
        step = sim.step_count
        for i in range(sim.n):
            j = policy.target[i] if policy.mode[i] in (APPROACH, HOLD) else None
            for k in range(sim.n):
                if k != j:
                    since.pop((i, k), None)
            if j is not None:
                since.setdefault((i, j), step)
        for m in diagnoser.last_meetings:
            i, j = m.robots
            met[(i, j)] += 1
            starts = [since[key] for key in ((i, j), (j, i)) if key in since]
            if starts:
                durations.append(round((step - min(starts) + 1) * sim.dt_s, 6))
    reports = tuple(infos[a]["fdi"]["cooperative"] for a in sim.agents)
    base = _score(seed, fault, faulty, magnitude, reports, diagnoser, sim.step_count, unknown_is_alarm=False)
    tally = _tally(diagnoser, fault, faulty)
    return Layer2ClosedRecord(
        **asdict(base),
        approach_to_test_s=tuple(durations),
        time_s=round(sim.time_s, 6),
        finished=min(met.values()) >= rounds and not any(sizing(i) for i in range(sim.n)),
        healthy_sonar_tests=tally.healthy["sonar"],
        healthy_compass_tests=tally.healthy["compass"],
        void_sonar_tests=tally.void,
        faulty_tests=tally.faulty,
        faulty_test_failures=tally.faulty_failures,
    )


def _check_run(fault, rounds, params, robot, robot_index) -> tuple[CoopParams, RobotParams]:
    if fault is not None and fault not in SENSOR_FAULTS:
        raise ValueError(f"fault: expected None or one of {', '.join(SENSOR_FAULTS)}, got {fault!r}")
    if isinstance(rounds, bool) or not isinstance(rounds, numbers.Integral) or rounds < 1:
        raise ValueError(f"rounds: expected an int >= 1, got {rounds!r}")
    params = CoopParams() if params is None else params
    if not isinstance(params, CoopParams):
        raise TypeError(f"params: expected a CoopParams or None, got {type(params).__name__}")
    robot = RobotParams() if robot is None else robot
    if robot_index is not None and (
        isinstance(robot_index, bool) or not isinstance(robot_index, numbers.Integral) or not 0 <= robot_index < 3
    ):
        raise ValueError(f"robot_index: expected None or a robot index in [0, 3), got {robot_index!r}")
    return params, robot


def _draw_fault(
    rng, fault, params, robot, robot_index, agents, offsets=OPEN_LOOP_OFFSETS
) -> tuple[int | None, float | None, list]:
    """The faulty robot and the fault's magnitude, drawn from ``rng``; the reset option."""
    if fault is None:
        return None, None, []
    faulty = int(rng.integers(len(agents)))  # drawn even when given, so the rest of the run is the same
    if robot_index is not None:
        faulty = robot_index
    magnitude = _draw_magnitude(rng, fault, params, robot, offsets)
    return faulty, magnitude, [{"agent": agents[faulty], "fault": fault, "onset_s": 0.0, "magnitude": magnitude}]


def _score(
    seed, fault, faulty, magnitude, reports, diagnoser: CooperativeDiagnoser, steps: int, unknown_is_alarm: bool = True
) -> Layer2Record:
    sensor = None if fault is None else fault.split("_")[0]
    kind = None if fault is None else fault.split("_")[1]

    def is_faulty_sensor(r: int, s: str) -> bool:
        return r == faulty and s == sensor

    others = [reports[r][s]["status"] for r in range(len(reports)) for s in SENSORS if not is_faulty_sensor(r, s)]
    if fault is None:  # an untested sensor ("unknown") is no alarm, but it is no right diagnosis either
        false_alarm = any((st != "ok") if unknown_is_alarm else (st in ("suspect", "faulty")) for st in others)
        correct = all(st == "ok" for st in others)
        error = None
    else:
        false_alarm = any(st in ("suspect", "faulty") for st in others)
        rep = reports[faulty][sensor]
        correct = rep["status"] == "faulty" and rep["kind"] == kind and "faulty" not in others
        error = None
        if kind == "offset" and rep["status"] == "faulty" and rep["kind"] == "offset" and rep["magnitude"] is not None:
            error = 100.0 * abs(rep["magnitude"] - magnitude) / abs(magnitude)
    tally = _tally(diagnoser, fault, faulty)
    return Layer2Record(
        seed,
        fault,
        faulty,
        magnitude,
        reports,
        false_alarm,
        correct,
        error,
        len(diagnoser.meetings),
        steps,
        sum(tally.healthy.values()),
        tally.healthy_failures,
    )


@dataclass
class _Tally:
    healthy: dict  # per sensor: the pair tests between healthy sensors
    healthy_failures: int = 0
    void: int = 0  # sonar tests made void (meeting="close"): not tests, here as in the ledger
    faulty: int = 0  # the tests of the faulty sensor
    faulty_failures: int = 0


def _tally(diagnoser: CooperativeDiagnoser, fault: str | None, faulty: int | None) -> _Tally:
    """The run's pair tests, one per meeting and sensor (the first robot's reports), by kind."""
    sensor = None if fault is None else fault.split("_")[0]
    tally = _Tally(dict.fromkeys(SENSORS, 0))
    for meeting in diagnoser.meetings:
        for test in meeting.reports[:2]:
            if test.void:
                tally.void += 1
            elif test.sensor == sensor and faulty in meeting.robots:
                tally.faulty += 1
                tally.faulty_failures += not test.passed
            else:
                tally.healthy[test.sensor] += 1
                tally.healthy_failures += not test.passed
    return tally
