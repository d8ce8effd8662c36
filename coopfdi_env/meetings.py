"""Layer-2 meetings in the simulator: meeting poses, moving robots between meetings, seeded runs.

The cooperative layer tests sensors only when two robots meet (paper section 4). The paper's
simulation campaign "assumed that the robots are close together whenever a sensor check is
made" (section 4.2); :func:`layer2_run` does the same in the real env: within **one episode**
(so the diagnoser keeps its history), before each meeting the robots are moved into meeting
poses by :func:`teleport`, then the env is stepped with the wheels at rest until the
CooperativeFDI wrapper's diagnoser completes the meeting. Nothing bypasses the diagnoser's
message model: the robots' own sensors (with their noise and faults) produce every reading, the
wrapper feeds them to the diagnoser, and the meeting starts only when the diagnoser's own
handshake holds (each sees the other squarely, near enough). The scripted, closed-loop
alternative (robots that drive to each other) is ``agents.meeting.MeetingPolicy``.

Geometry of a meeting (:func:`meeting_poses`)
=============================================
Robots i and j face each other with a **gap** of ``distance_m`` between their fronts, which is
what a healthy sonar reads (centre to centre: ``distance_m + 2 body_radius_m``). Each is
misaligned by a random angle in ``[-misalignment_deg, misalignment_deg]``: the bearing at which
it sees its peer. The default, 1 deg, is kept small on purpose: the sonar cone is sampled by 5
rays 3.75 deg apart, and a peer between two rays reads farther than the gap (by up to 1 cm at a
1.2 m gap for a 1.9 deg misalignment, a fifth of D_THs = 5 cm); within 1 deg the bias stays
under 3 mm. The compass test is corrected by the camera bearings, so it tolerates any
misalignment inside the 7.5 deg meeting tolerance. The other robots stand clear: inside the
arena, off the pillars, at least 0.5 m from the pair and more than 45 deg off both pair robots'
headings, so neither camera sees them and they neither block the line of sight nor meet anyone.
The pair robots keep 0.3 m between their bodies and the walls, and the line joining their
centres keeps a robot's radius plus 0.3 m from every pillar, so no sonar ray grazes something
nearer than the peer.

Caveats of teleporting: the env's pickling replays actions, so a teleported episode does not
survive a pickle; the rate channel (obs index 2) jumps at a teleport (layer 2 does not read it).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from .config import ArenaParams, NoiseParams, RobotParams
from .envs import CoopFDIParallelEnv
from .faults import SENSOR_FAULTS
from .fdi.cooperative import SENSORS, CooperativeDiagnoser, CoopParams
from .plants import KinematicPlant, PymunkPlant
from .world import Layout, make_layout, parse_pose_entry, pose_is_free
from .wrappers.base import find_layer
from .wrappers.cooperative import CooperativeFDI, CooperativeLayer

__all__ = [
    "PAIRS",
    "Layer2Record",
    "meeting_poses",
    "teleport",
    "find_diagnoser",
    "layer2_run",
]

PAIRS = ((0, 1), (1, 2), (0, 2))  # one round: every pair of the three robots meets once
_WALL_MARGIN_M = 0.3  # pair robots' centres from the walls, and their line from the pillars
_CLEAR_ANGLE_DEG = 45.0  # other robots lie this far off every pair robot's heading (camera: 30)
_CLEAR_DISTANCE_M = 0.5  # and at least this far from the pair robots' centres


# --------------------------------------------------------------------------------------------
# Meeting poses
# --------------------------------------------------------------------------------------------


def _layout_of(arena: ArenaParams, layout: Layout | None) -> Layout:
    if layout is not None:
        if not isinstance(layout, Layout):
            raise TypeError(f"layout: expected a Layout (env.unwrapped.sim.layout) or None, got {layout!r}")
        return layout
    if arena.obstacles is not None or arena.layout_seed is not None or arena.n_obstacles == 0:
        return make_layout(arena, np.random.default_rng(0))  # fixed pillars: the generator is not used
    raise ValueError(
        "meeting_poses: this arena draws its pillars from each episode's seed; pass layout= "
        "(env.unwrapped.sim.layout after reset), or an ArenaParams with n_obstacles=0, obstacles= or layout_seed="
    )


def _segment_distance(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    """Distance from point p to the segment a-b."""
    dx, dy = bx - ax, by - ay
    t = ((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy)
    t = min(1.0, max(0.0, t))
    return math.hypot(px - ax - t * dx, py - ay - t * dy)


def _off_heading_deg(viewer: tuple[float, float, float], x: float, y: float) -> float:
    """|bearing| of point (x, y) from a robot at (x, y, heading_rad), degrees."""
    vx, vy, phi = viewer
    b = math.atan2(y - vy, x - vx) - phi
    return abs(math.degrees((b + math.pi) % (2 * math.pi) - math.pi))


def meeting_poses(
    rng: np.random.Generator,
    pair: Sequence[int],
    distance_m: float,
    arena: ArenaParams | None = None,
    robot: RobotParams | None = None,
    misalignment_deg: float = 1.0,
    *,
    n_robots: int = 3,
    layout: Layout | None = None,
    max_attempts: int = 1000,
) -> dict[str, tuple[float, float, float]]:
    """Poses for a meeting of ``pair = (i, j)`` at a front-to-front gap of ``distance_m``.

    Returns ``{"robot_0": (x_m, y_m, heading_deg), ...}`` for all ``n_robots``, the format of the
    env's ``poses`` reset option and of :func:`teleport`. Geometry and clearances are in the
    module docstring. ``layout`` gives the pillars (``env.unwrapped.sim.layout``); without it
    the arena must fix them (``n_obstacles=0``, ``obstacles=`` or ``layout_seed=``). Draws from
    ``rng`` only. Raises ``ValueError`` when no placement is found in ``max_attempts`` tries.
    """
    arena = ArenaParams() if arena is None else arena
    robot = RobotParams() if robot is None else robot
    if not isinstance(arena, ArenaParams):
        raise TypeError(f"arena: expected an ArenaParams, got {type(arena).__name__}")
    if not isinstance(robot, RobotParams):
        raise TypeError(f"robot: expected a RobotParams, got {type(robot).__name__}")
    if isinstance(n_robots, bool) or not isinstance(n_robots, numbers.Integral) or n_robots < 2:
        raise ValueError(f"n_robots: expected an int >= 2, got {n_robots!r}")
    try:
        i, j = (int(k) for k in pair)
    except (TypeError, ValueError):
        raise TypeError(f"pair: expected two robot indices (i, j), got {pair!r}") from None
    if i == j or not (0 <= i < n_robots and 0 <= j < n_robots):
        raise ValueError(f"pair: expected two different robot indices in [0, {n_robots}), got {pair!r}")
    gap_limit = robot.sonar_range_m
    if isinstance(distance_m, bool) or not isinstance(distance_m, numbers.Real) or not 0.0 < distance_m < gap_limit:
        raise ValueError(f"distance_m: expected a gap in (0, {gap_limit}) m, got {distance_m!r}")
    if (
        isinstance(misalignment_deg, bool)
        or not isinstance(misalignment_deg, numbers.Real)
        or not 0.0 <= misalignment_deg < robot.sonar_half_angle_deg
    ):
        raise ValueError(
            f"misalignment_deg: expected a value in [0, {robot.sonar_half_angle_deg}) deg (inside the sonar cone), "
            f"got {misalignment_deg!r}"
        )
    layout = _layout_of(arena, layout)
    r = robot.body_radius_m
    centre_m = float(distance_m) + 2.0 * r
    lo_x, hi_x = r + _WALL_MARGIN_M, arena.width_m - r - _WALL_MARGIN_M
    lo_y, hi_y = r + _WALL_MARGIN_M, arena.height_m - r - _WALL_MARGIN_M
    others = [k for k in range(n_robots) if k not in (i, j)]
    half = math.radians(misalignment_deg)
    for _attempt in range(max_attempts):
        u = rng.random(5)
        direction = 2.0 * math.pi * float(u[0])  # world direction i -> j
        e_i, e_j = half * (2.0 * float(u[1]) - 1.0), half * (2.0 * float(u[2]) - 1.0)
        dx, dy = centre_m * math.cos(direction), centre_m * math.sin(direction)
        # i uniform over the places where both robots keep the wall margin
        x0, x1 = max(lo_x, lo_x - dx), min(hi_x, hi_x - dx)
        y0, y1 = max(lo_y, lo_y - dy), min(hi_y, hi_y - dy)
        if x0 > x1 or y0 > y1:
            continue
        xi, yi = x0 + (x1 - x0) * float(u[3]), y0 + (y1 - y0) * float(u[4])
        xj, yj = xi + dx, yi + dy
        # the line between them (and so both robots) clear of every pillar by the margin
        clear = r + _WALL_MARGIN_M
        if any(_segment_distance(ox, oy, xi, yi, xj, yj) < orad + clear for ox, oy, orad in layout.obstacles):
            continue
        # i sees j at bearing e_i; j sees i at bearing e_j
        poses = {i: (xi, yi, direction - e_i), j: (xj, yj, direction + math.pi - e_j)}
        if _place_others(rng, poses, others, layout, arena, robot, max_attempts):
            return {f"robot_{k}": (x, y, math.degrees(phi) % 360.0) for k, (x, y, phi) in sorted(poses.items())}
    raise ValueError(
        f"meeting_poses: found no placement for pair {tuple(pair)} at a {distance_m} m gap in "
        f"{max_attempts} attempts; the arena is {arena.width_m} x {arena.height_m} m, "
        f"pillars at {list(layout.obstacles)}"
    )


def _place_others(rng, poses: dict, others: list[int], layout: Layout, arena: ArenaParams, robot: RobotParams,
                  max_attempts: int) -> bool:
    """Add the robots not in the pair to ``poses``, out of the pair's view (see the module docstring)."""
    pair = list(poses.values())
    for k in others:
        for _attempt in range(max_attempts):
            u = rng.random(3)
            x, y = arena.width_m * float(u[0]), arena.height_m * float(u[1])
            phi = math.pi * (2.0 * float(u[2]) - 1.0)
            if not pose_is_free(x, y, [p[:2] for p in poses.values()], layout, arena, robot):
                continue
            if any(math.hypot(x - p[0], y - p[1]) < _CLEAR_DISTANCE_M or _off_heading_deg(p, x, y) <= _CLEAR_ANGLE_DEG
                   for p in pair):
                continue
            # with four robots or more, the bystanders must not meet each other either
            placed = [poses[m] for m in others if m in poses]
            if any(_off_heading_deg(p, x, y) <= _CLEAR_ANGLE_DEG or _off_heading_deg((x, y, phi), p[0], p[1])
                   <= _CLEAR_ANGLE_DEG for p in placed):
                continue
            poses[k] = (x, y, phi)
            break
        else:
            return False
    return True


# --------------------------------------------------------------------------------------------
# Moving robots between meetings
# --------------------------------------------------------------------------------------------


def teleport(env, poses: Mapping[str, Sequence[float]]) -> None:
    """Move robots to ``poses`` (``{agent: (x_m, y_m, heading_deg)}``) in the running episode, at rest.

    Works on either plant of ``env.unwrapped.sim`` (any coopfdi env, wrapped or not); robots not
    named stay where they are. The episode, its fault schedule, the sensors' noise streams and
    any FDI wrapper's state go on untouched; the new poses take effect at the next ``step``
    (its readings are the first from there). A pose that overlaps a wall, a pillar or another
    robot (moved or not) is a ``ValueError``, and nothing moves.
    """
    sim = getattr(getattr(env, "unwrapped", None), "sim", None)
    plant = getattr(sim, "plant", None)
    if sim is None or not isinstance(plant, (PymunkPlant, KinematicPlant)):
        raise TypeError(f"teleport: expected a coopfdi env, got {env!r}")
    if sim.layout is None:
        raise ValueError("teleport: call reset() first")
    if not isinstance(poses, Mapping):
        raise TypeError(f"poses: expected a dict {{agent: (x_m, y_m, heading_deg)}}, got {poses!r}")
    target = plant.pose.copy()
    for agent, pose in poses.items():
        x, y, heading_deg = parse_pose_entry(agent, pose, sim.agents, "poses")
        target[sim.agents.index(agent)] = (x, y, math.radians(heading_deg))
    for k, (x, y, _) in enumerate(target):
        others = [tuple(target[m, :2]) for m in range(sim.n) if m != k]
        if not pose_is_free(float(x), float(y), others, sim.layout, sim.arena, sim.robot, clearance=0.0):
            raise ValueError(
                f"teleport: {sim.agents[k]} at ({x:.3f}, {y:.3f}) would overlap a wall, a pillar or a robot"
            )
    moved = [k for k in range(sim.n) if not np.array_equal(target[k], plant.pose[k])]
    if isinstance(plant, PymunkPlant):
        _teleport_pymunk(plant, target, moved)
    else:
        for k in moved:
            body = plant.bodies[k]
            body.position, body.angle = (float(target[k, 0]), float(target[k, 1])), float(target[k, 2])
            plant.space.reindex_shapes_for_body(body)
    plant.pose = target
    for k in moved:
        plant.wheel_speed[k] = 0.0
        plant.in_collision[k] = False


def _teleport_pymunk(plant: PymunkPlant, target: np.ndarray, moved: list[int]) -> None:
    space = plant.space
    casters = {c.b: c for c in space.constraints if c.a is space.static_body}
    b = plant.robot.half_axle_m
    for k in moved:
        body = plant.bodies[k]
        body.position, body.angle = (float(target[k, 0]), float(target[k, 1])), float(target[k, 2])
        body.velocity, body.angular_velocity = (0.0, 0.0), 0.0
        for side, control in zip((-b, b), plant.wheels[k]):  # right wheel at -b, left at +b
            control.position = body.local_to_world((0.0, side))
            control.velocity = (0.0, 0.0)
        caster = casters.get(body)
        if caster is not None:  # its static anchor is a world point: move it along
            caster.anchor_a = body.local_to_world(caster.anchor_b)
        space.reindex_shapes_for_body(body)


def find_diagnoser(env) -> CooperativeDiagnoser:
    """The ``CooperativeDiagnoser`` of the CooperativeFDI wrapper in ``env``'s wrapper stack."""
    layer = find_layer(env, CooperativeLayer)
    if layer is None:
        raise TypeError(f"expected an env wrapped in CooperativeFDI, got {env!r}")
    return layer.diagnoser


# --------------------------------------------------------------------------------------------
# A seeded layer-2 run
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Layer2Record:
    """What one layer-2 run measured.

    ``reports[i]`` is robot i's final ``info[agent]["fdi"]["cooperative"]``. ``false_alarm``: a
    healthy robot's sensor ended ``suspect`` or ``faulty`` (in a healthy run: any status other
    than ``ok``). ``correct``: the faulty robot's sensor ended ``faulty`` with the right kind and
    no other sensor is ``faulty``; in a healthy run, every status is ``ok``.
    ``magnitude_error_percent``: ``100 |estimate - truth| / |truth|`` for an offset identified as
    one on the right robot, else None. ``healthy_tests`` / ``healthy_test_failures``: pairwise
    tests (one per sensor per meeting) between two healthy sensors, and how many failed: false
    alarms at the level of single tests, before the coordination layer weighs them.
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


_ENVS: dict[tuple, object] = {}  # one wrapped env per configuration and process, reused across runs


def _layer2_env(plant: str, noise, sample_count, params, arena, robot, physics_substeps: int):
    key = (plant, noise, sample_count, params, arena, robot, physics_substeps)
    env = _ENVS.get(key)
    if env is None:
        base = CoopFDIParallelEnv(plant=plant, noise=noise, arena=arena, robot=robot,
                                  physics_substeps=physics_substeps)
        env = CooperativeFDI(base, sample_count=sample_count, params=params)
        if len(_ENVS) >= 16:
            _ENVS.clear()
        _ENVS[key] = env
    return env


def _names(sim, pair: Sequence[int]) -> tuple[str, ...]:
    return tuple(sim.agents[k] for k in pair)


def _draw_magnitude(rng: np.random.Generator, fault: str, params: CoopParams, robot: RobotParams) -> float:
    """Offsets 2-10 thresholds with a random sign; stuck readings uniform over a useful range."""
    if fault == "sonar_offset":
        return float(rng.uniform(2.0, 10.0) * params.threshold_sonar_m * rng.choice([-1.0, 1.0]))
    if fault == "compass_offset":
        return float(rng.uniform(2.0, 10.0) * params.threshold_compass_deg * rng.choice([-1.0, 1.0]))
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
    distance_range_m: tuple[float, float] = (0.3, 1.2),
    misalignment_deg: float = 1.0,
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
    meeting the robots are teleported into :func:`meeting_poses` (a new gap drawn uniformly from
    ``distance_range_m``, new headings) and the env is stepped, wheels at rest, until the
    diagnoser completes the meeting (``n_readings`` steps; at most 3 more before the meeting is
    given up, which shows as fewer ``meetings``). Everything goes through the real env and the
    CooperativeFDI wrapper, in one episode. ``pairs=((0, 1),)`` is the two-robots-only case
    (a pair meeting twice in a row is first turned back to back for one step, so that the
    diagnoser sees it separate). ``robot_index`` fixes the faulty robot instead of drawing it.

    ``sample_count`` overrides ``params.sample_count``, as in CooperativeFDI. ``arena=None``: the
    env's default arena (pillars from the seed, avoided). ``physics_substeps`` is passed to the
    env; the robots stand still while they measure, so it changes the cost, not the record. A run
    is a pure function of its arguments; the wrapped env is built once per configuration and
    process and reset for every run.
    """
    if fault is not None and fault not in SENSOR_FAULTS:
        raise ValueError(f"fault: expected None or one of {', '.join(SENSOR_FAULTS)}, got {fault!r}")
    if isinstance(rounds, bool) or not isinstance(rounds, numbers.Integral) or rounds < 1:
        raise ValueError(f"rounds: expected an int >= 1, got {rounds!r}")
    lo, hi = distance_range_m
    if not 0.0 < lo <= hi:
        raise ValueError(f"distance_range_m: expected 0 < low <= high, got {distance_range_m!r}")
    params = CoopParams() if params is None else params
    if not isinstance(params, CoopParams):
        raise TypeError(f"params: expected a CoopParams or None, got {type(params).__name__}")
    robot = RobotParams() if robot is None else robot
    if robot_index is not None and (
        isinstance(robot_index, bool) or not isinstance(robot_index, numbers.Integral) or not 0 <= robot_index < 3
    ):
        raise ValueError(f"robot_index: expected None or a robot index in [0, 3), got {robot_index!r}")
    env = _layer2_env(plant, noise, sample_count, params, arena, robot, physics_substeps)
    sim = env.unwrapped.sim
    diagnoser = find_diagnoser(env)
    rng = np.random.default_rng([seed, 2])
    if fault is None:
        faulty, magnitude, faults = None, None, []
    else:
        faulty = int(rng.integers(sim.n))  # drawn even when given, so the rest of the run is the same
        if robot_index is not None:
            faulty = robot_index
        magnitude = _draw_magnitude(rng, fault, params, robot)
        faults = [{"agent": sim.agents[faulty], "fault": fault, "onset_s": 0.0, "magnitude": magnitude}]
    env.reset(seed=seed, options={"faults": faults})
    rest = {a: np.zeros(2, np.float32) for a in sim.agents}
    steps, infos, previous = 0, None, None
    for pair in _round_orders(rng, rounds, pairs):
        distance = float(rng.uniform(lo, hi))
        poses = meeting_poses(rng, pair, distance, sim.arena, sim.robot, misalignment_deg, n_robots=sim.n,
                              layout=sim.layout)
        if pair == previous:  # the same pair again: it must separate first, so one step back to back
            away = {a: (x, y, h + 180.0) for a, (x, y, h) in poses.items() if a in _names(sim, pair)}
            teleport(env, {**poses, **away})
            _, _, _, _, infos = env.step(rest)
            steps += 1
        teleport(env, poses)
        previous = pair
        done = len(diagnoser.meetings)
        for _ in range(diagnoser.n_readings + 3):
            _, _, _, _, infos = env.step(rest)
            steps += 1
            if len(diagnoser.meetings) > done:
                break
    reports = tuple(infos[a]["fdi"]["cooperative"] for a in sim.agents)
    return _score(seed, fault, faulty, magnitude, reports, diagnoser, steps)


def _score(seed, fault, faulty, magnitude, reports, diagnoser: CooperativeDiagnoser, steps: int) -> Layer2Record:
    sensor = None if fault is None else fault.split("_")[0]
    kind = None if fault is None else fault.split("_")[1]

    def is_faulty_sensor(r: int, s: str) -> bool:
        return r == faulty and s == sensor

    others = [reports[r][s]["status"] for r in range(len(reports)) for s in SENSORS if not is_faulty_sensor(r, s)]
    if fault is None:
        false_alarm = any(st != "ok" for st in others)
        correct = not false_alarm
        error = None
    else:
        false_alarm = any(st in ("suspect", "faulty") for st in others)
        rep = reports[faulty][sensor]
        correct = rep["status"] == "faulty" and rep["kind"] == kind and "faulty" not in others
        error = None
        if kind == "offset" and rep["status"] == "faulty" and rep["kind"] == "offset":
            error = 100.0 * abs(rep["magnitude"] - magnitude) / abs(magnitude)
    healthy = failures = 0
    for meeting in diagnoser.meetings:
        i, j = meeting.robots
        for test in meeting.reports[:2]:  # the first robot's sonar and compass reports
            if not (is_faulty_sensor(i, test.sensor) or is_faulty_sensor(j, test.sensor)):
                healthy += 1
                failures += not test.passed
    return Layer2Record(seed, fault, faulty, magnitude, reports, false_alarm, correct, error,
                        len(diagnoser.meetings), steps, healthy, failures)
