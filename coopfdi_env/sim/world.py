"""The arena: layout, the pymunk space with its walls and pillars, start and meeting poses, geometry queries.

Both plants share this: the pymunk plant steps the space's dynamic robot bodies; the kinematic
plant moves kinematic robot bodies to the poses it computes. Either way the sonar and the camera
are ray casts into the same space, so the two plants have the same sensors.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pymunk
from pymunk._chipmunk import ffi
from pymunk._chipmunk import lib as cp

from .config import ArenaParams, RobotParams

ROBOT_COLLISION_TYPE = 1
WALL_THICKNESS_M = 0.05
_CLEARANCE_M = 0.05  # free space kept around pillars and robots when placing things at random


@dataclass(frozen=True)
class Layout:
    """Where the pillars stand: ``((x_m, y_m, radius_m), ...)``."""

    obstacles: tuple[tuple[float, float, float], ...]


def make_layout(arena: ArenaParams, rng: np.random.Generator) -> Layout:
    """The arena's pillars: fixed by ``arena.obstacles``, else drawn (from ``layout_seed`` if set)."""
    if arena.obstacles is not None:
        return Layout(arena.obstacles)
    if arena.layout_seed is not None:
        rng = np.random.default_rng(arena.layout_seed)
    lo, hi = arena.obstacle_radius_range_m
    margin = 0.45  # keep a corridor along the walls so robots can get round
    placed: list[tuple[float, float, float]] = []
    for _ in range(arena.n_obstacles):
        for _attempt in range(200):
            r = float(rng.uniform(lo, hi))
            x = float(rng.uniform(margin + r, arena.width_m - margin - r))
            y = float(rng.uniform(margin + r, arena.height_m - margin - r))
            if all(math.hypot(x - ox, y - oy) > r + orad + 0.4 for ox, oy, orad in placed):
                placed.append((x, y, r))
                break
    return Layout(tuple(placed))


def pose_is_free(
    x: float,
    y: float,
    others: Sequence[tuple[float, float]],
    layout: Layout,
    arena: ArenaParams,
    robot: RobotParams,
    clearance: float = _CLEARANCE_M,
) -> bool:
    rad = robot.body_radius_m
    if not (rad + clearance <= x <= arena.width_m - rad - clearance):
        return False
    if not (rad + clearance <= y <= arena.height_m - rad - clearance):
        return False
    if any(math.hypot(x - ox, y - oy) < rad + orad + clearance for ox, oy, orad in layout.obstacles):
        return False
    return all(math.hypot(x - px, y - py) >= 2 * rad + clearance for px, py in others)


def sample_poses(
    rng: np.random.Generator, n: int, layout: Layout, arena: ArenaParams, robot: RobotParams
) -> np.ndarray:
    """n collision-free start poses (x_m, y_m, heading_rad), uniformly drawn."""
    poses: list[tuple[float, float, float]] = []
    for _ in range(n):
        for _attempt in range(1000):
            x = float(rng.uniform(0, arena.width_m))
            y = float(rng.uniform(0, arena.height_m))
            if pose_is_free(x, y, [p[:2] for p in poses], layout, arena, robot, clearance=0.15):
                poses.append((x, y, float(rng.uniform(-math.pi, math.pi))))
                break
        else:  # pragma: no cover - only with absurd configs
            raise ValueError("could not place the robots without overlap; make the arena larger or use fewer pillars")
    return np.array(poses, dtype=np.float64)


def parse_pose_entry(agent, pose, agents: Sequence[str], what: str) -> tuple[float, float, float]:
    """One ``agent: (x_m, y_m, heading_deg)`` entry, checked: the agent exists, three finite numbers."""
    if agent not in agents:
        raise ValueError(f"{what}: unknown agent {agent!r}; expected one of {', '.join(agents)}")
    try:
        x, y, heading_deg = (float(v) for v in pose)
    except (TypeError, ValueError):
        raise TypeError(f"{what}[{agent!r}]: expected (x_m, y_m, heading_deg), got {pose!r}") from None
    if not all(math.isfinite(v) for v in (x, y, heading_deg)):
        raise ValueError(f"{what}[{agent!r}]: expected finite numbers, got {pose!r}")
    return x, y, heading_deg


def parse_poses(
    value, agents: Sequence[str], layout: Layout, arena: ArenaParams, robot: RobotParams, rng: np.random.Generator
) -> np.ndarray:
    """Validate ``options["poses"]``: ``{agent: (x_m, y_m, heading_deg)}`` for some or all agents.

    Agents not given are placed at random, clear of the given ones.
    """
    if not isinstance(value, Mapping):
        raise TypeError(f"options['poses']: expected a dict {{agent: (x_m, y_m, heading_deg)}}, got {value!r}")
    given: dict[int, tuple[float, float, float]] = {}
    for agent, pose in value.items():
        x, y, heading_deg = parse_pose_entry(agent, pose, agents, "options['poses']")
        others = [p[:2] for p in given.values()]
        if not pose_is_free(x, y, others, layout, arena, robot, clearance=0.0):
            raise ValueError(
                f"options['poses'][{agent!r}]: ({x}, {y}) overlaps a wall, a pillar or another robot; "
                f"the arena is {arena.width_m} x {arena.height_m} m, pillars at {list(layout.obstacles)}"
            )
        given[list(agents).index(agent)] = (x, y, math.radians(heading_deg))
    poses = []
    for i in range(len(agents)):
        if i in given:
            poses.append(given[i])
            continue
        others = [p[:2] for p in given.values()] + [p[:2] for p in poses]
        for _attempt in range(1000):
            x, y = float(rng.uniform(0, arena.width_m)), float(rng.uniform(0, arena.height_m))
            if pose_is_free(x, y, others, layout, arena, robot, clearance=0.15):
                poses.append((x, y, float(rng.uniform(-math.pi, math.pi))))
                break
        else:
            raise ValueError("options['poses']: no free place left for the robots not given")
    return np.array(poses, dtype=np.float64)


def build_space(arena: ArenaParams, layout: Layout) -> pymunk.Space:
    """A fresh space with no gravity (top down), the four walls and the pillars."""
    space = pymunk.Space()
    space.gravity = (0.0, 0.0)
    space.iterations = 10
    static = space.static_body
    w, h, t = arena.width_m, arena.height_m, WALL_THICKNESS_M
    corners = [(0, 0), (w, 0), (w, h), (0, h)]
    shapes = []
    for (ax, ay), (bx, by) in zip(corners, corners[1:] + corners[:1]):
        # a segment of radius t/2 moved outwards by t/2, so its inner face is the arena's edge
        length = math.hypot(bx - ax, by - ay)
        nx, ny = (by - ay) / length * t / 2, -(bx - ax) / length * t / 2
        shapes.append(pymunk.Segment(static, (ax + nx, ay + ny), (bx + nx, by + ny), t / 2))
    for x, y, r in layout.obstacles:
        shapes.append(pymunk.Circle(static, r, (x, y)))
    for s in shapes:
        s.friction = arena.wall_friction_coeff
        s.elasticity = 0.0
    space.add(*shapes)
    return space


class Geometry:
    """Sonar and camera ray casts into a space that holds the robots' shapes.

    ``robot_shapes[i]`` is robot i's body circle; each robot's shapes are in pymunk group
    ``i + 1`` so that its own ray casts pass through itself. The casts call pymunk's
    ``cpSpaceSegmentQueryFirst`` directly with a reused result struct (the same C function as
    ``Space.segment_query_first``, without its per-call allocations, which the sonar, the hottest
    loop of a step, cannot afford: docs/batched.md); ``tests/sim/test_world.py`` pins the two
    against each other.
    """

    N_SONAR_RAYS = 5

    def __init__(self, space: pymunk.Space, robot_shapes: Sequence[pymunk.Shape], robot: RobotParams):
        self.space = space
        self.robot = robot
        self.n = len(robot_shapes)
        self._space_ptr = space._space
        self._info = ffi.new("cpSegmentQueryInfo *")
        self._filters = [ffi.new("cpShapeFilter *", (i + 1, 0xFFFFFFFF, 0xFFFFFFFF))[0] for i in range(self.n)]
        self._robot_ptrs = [s._shape for s in robot_shapes]
        half = math.radians(robot.sonar_half_angle_deg)
        self._rays = [(math.cos(a), math.sin(a)) for a in np.linspace(-half, half, self.N_SONAR_RAYS).tolist()]
        self._pairs = [(i, j) for i in range(self.n) for j in range(i + 1, self.n)]
        self._half_fov = math.radians(robot.camera_half_fov_deg)

    def cast(self, i: int, start: tuple[float, float], end: tuple[float, float]):
        """First shape hit from start to end, robot i's own shapes ignored: (shape pointer, alpha)."""
        ptr = cp.cpSpaceSegmentQueryFirst(self._space_ptr, start, end, 0.0, self._filters[i], self._info)
        return ptr, self._info.alpha

    def sonar(self, pose: np.ndarray) -> np.ndarray:
        """True distance from each robot's front to the nearest thing in its sonar cone, m.

        The cone is sampled by ``N_SONAR_RAYS`` rays from the centre; nothing within range reads
        as ``sonar_range_m`` (the sensor's maximum).
        """
        rad = self.robot.body_radius_m
        reach = rad + self.robot.sonar_range_m
        out = [0.0] * self.n
        query, space, info, null = cp.cpSpaceSegmentQueryFirst, self._space_ptr, self._info, ffi.NULL
        rays = self._rays
        heading = pose[:, 2]  # NumPy's cos and sin; raycast.sonar's kernel takes the C library's (raycast's docstring)
        for i, ((x, y, _), cos, sin) in enumerate(
            zip(pose.tolist(), np.cos(heading).tolist(), np.sin(heading).tolist())
        ):
            best = 1.0
            flt = self._filters[i]
            c, s = reach * cos, reach * sin
            for ca, sa in rays:  # the ray at phi + a, by the angle-sum rule
                if query(space, (x, y), (x + c * ca - s * sa, y + s * ca + c * sa), 0.0, flt, info) != null:
                    if info.alpha < best:
                        best = info.alpha
            out[i] = max(best * reach - rad, 0.0)
        return np.array(out)

    def camera(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Which peers each robot sees (red ball in its field of view, line of sight) and their bearings.

        Returns ``visible`` (n, n) bool and ``bearing`` (n, n) rad, counter-clockwise from the
        viewer's heading, 0 where not visible.
        """
        n = self.n
        visible = np.zeros((n, n), dtype=bool)
        bearing = np.zeros((n, n))
        p = pose.tolist()
        two_pi, half_fov, reach = 2 * math.pi, self._half_fov, self.robot.camera_range_m + self.robot.body_radius_m
        near = []  # the pairs within range, with their offsets
        for i, j in self._pairs:
            dx, dy = p[j][0] - p[i][0], p[j][1] - p[i][1]
            if dx * dx + dy * dy <= reach * reach:
                near.append((i, j, dx, dy))
        if not near:
            return visible, bearing
        # NumPy's arc tangents, in one call, as raycast.camera takes them
        directions = np.arctan2([d[3] for d in near], [d[2] for d in near]).tolist()
        for (i, j, _, _), direction in zip(near, directions):
            xi, yi, pi_ = p[i]
            xj, yj, pj = p[j]
            b_ij = (direction - pi_ + math.pi) % two_pi - math.pi
            b_ji = (direction - pj) % two_pi - math.pi
            sees_ij, sees_ji = abs(b_ij) <= half_fov, abs(b_ji) <= half_fov
            if not (sees_ij or sees_ji):
                continue
            ptr, _ = self.cast(i, (xi, yi), (xj, yj))
            if ptr != self._robot_ptrs[j]:
                continue  # a pillar, a wall or the third robot is in the way
            if sees_ij:
                visible[i, j], bearing[i, j] = True, b_ij
            if sees_ji:
                visible[j, i], bearing[j, i] = True, b_ji
        return visible, bearing


# --------------------------------------------------------------------------------------------
# Meeting poses: two robots face to face, the others out of their view
# --------------------------------------------------------------------------------------------
# Geometry of a meeting (meeting_poses). Robots i and j face each other with a gap of
# distance_m between their fronts, which is what a healthy sonar reads (centre to centre:
# distance_m + 2 body_radius_m). Each is misaligned by a random angle in
# [-misalignment_deg, misalignment_deg]: the bearing at which it sees its peer. The default,
# 1 deg, is kept small on purpose: the sonar cone is sampled by 5 rays 3.75 deg apart, and a peer
# between two rays reads farther than the gap (by up to 1 cm at a 1.2 m gap for a 1.9 deg
# misalignment, a fifth of D_THs = 5 cm); within 1 deg the bias stays under 3 mm. The compass
# test is corrected by the camera bearings, so it tolerates any misalignment inside the 7.5 deg
# meeting tolerance. The other robots stand clear: inside the arena, off the pillars, at least
# 0.5 m from the pair and more than 45 deg off both pair robots' headings, so neither camera sees
# them and they neither block the line of sight nor meet anyone. The pair robots keep 0.3 m
# between their bodies and the walls, and the line joining their centres keeps a robot's radius
# plus 0.3 m from every pillar, so no sonar ray grazes something nearer than the peer.

_WALL_MARGIN_M = 0.3  # pair robots' centres from the walls, and their line from the pillars
_CLEAR_ANGLE_DEG = 45.0  # other robots lie this far off every pair robot's heading (camera: 30)
_CLEAR_DISTANCE_M = 0.5  # and at least this far from the pair robots' centres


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
    env's ``poses`` reset option and of :meth:`~coopfdi_env.sim.core.TeamSim.teleport`. Geometry
    and clearances are in the comment above. ``layout`` gives the pillars (``env.unwrapped.sim.layout``); without it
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


def _place_others(
    rng, poses: dict, others: list[int], layout: Layout, arena: ArenaParams, robot: RobotParams, max_attempts: int
) -> bool:
    """Add the robots not in the pair to ``poses``, out of the pair's view (see the module docstring)."""
    pair = list(poses.values())
    for k in others:
        for _attempt in range(max_attempts):
            u = rng.random(3)
            x, y = arena.width_m * float(u[0]), arena.height_m * float(u[1])
            phi = math.pi * (2.0 * float(u[2]) - 1.0)
            if not pose_is_free(x, y, [p[:2] for p in poses.values()], layout, arena, robot):
                continue
            if any(
                math.hypot(x - p[0], y - p[1]) < _CLEAR_DISTANCE_M or _off_heading_deg(p, x, y) <= _CLEAR_ANGLE_DEG
                for p in pair
            ):
                continue
            # with four robots or more, the bystanders must not meet each other either
            placed = [poses[m] for m in others if m in poses]
            if any(
                _off_heading_deg(p, x, y) <= _CLEAR_ANGLE_DEG
                or _off_heading_deg((x, y, phi), p[0], p[1]) <= _CLEAR_ANGLE_DEG
                for p in placed
            ):
                continue
            poses[k] = (x, y, phi)
            break
        else:
            return False
    return True
