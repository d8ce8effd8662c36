"""The arena: layout, the pymunk space with its walls and pillars, start poses and geometry queries.

Both plants share this: the pymunk plant steps the space's dynamic robot bodies; the kinematic
plant moves kinematic robot bodies to the poses it computes. Either way the sonar and the camera
are ray casts into the same space, so the two plants have the same sensors.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pymunk
from pymunk._chipmunk import ffi, lib as cp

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


def pose_is_free(x: float, y: float, others: Sequence[tuple[float, float]], layout: Layout, arena: ArenaParams,
                 robot: RobotParams, clearance: float = _CLEARANCE_M) -> bool:
    rad = robot.body_radius_m
    if not (rad + clearance <= x <= arena.width_m - rad - clearance):
        return False
    if not (rad + clearance <= y <= arena.height_m - rad - clearance):
        return False
    if any(math.hypot(x - ox, y - oy) < rad + orad + clearance for ox, oy, orad in layout.obstacles):
        return False
    return all(math.hypot(x - px, y - py) >= 2 * rad + clearance for px, py in others)


def sample_poses(rng: np.random.Generator, n: int, layout: Layout, arena: ArenaParams,
                 robot: RobotParams) -> np.ndarray:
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


def parse_poses(value, agents: Sequence[str], layout: Layout, arena: ArenaParams, robot: RobotParams,
                rng: np.random.Generator) -> np.ndarray:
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
    ``Space.segment_query_first``, without its per-call allocations: 5x faster, and the sonar
    is the hottest loop of a step); ``tests/test_world.py`` pins the two against each other.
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
        for i, (x, y, phi) in enumerate(pose.tolist()):
            best = 1.0
            flt = self._filters[i]
            c, s = reach * math.cos(phi), reach * math.sin(phi)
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
        for i, j in self._pairs:
            xi, yi, pi_ = p[i]
            xj, yj, pj = p[j]
            dx, dy = xj - xi, yj - yi
            if dx * dx + dy * dy > reach * reach:
                continue
            direction = math.atan2(dy, dx)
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
