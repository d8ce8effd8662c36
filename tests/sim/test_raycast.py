"""``raycast``, the compiled sonar and camera, against pymunk's, bit for bit.

The reference is :class:`~coopfdi_env.sim.world.Geometry`: chipmunk's ``cpSpaceSegmentQueryFirst``
in the space of ``build_space`` with one kinematic disc per robot, in pymunk group i + 1 so that
its own rays pass through it. Every reading must be identical, bit for bit (the same dtype, shape and
bytes), not close: on random scenes, and on the cases where a kernel could slip: robots at
the walls and in the corners facing them, a ray grazing a corner, robots touching pillars and each
other, a peer at the edge of the sonar cone or at the far end of a ray, a third robot or a pillar
on the line of sight, ray starts inside a shape or beyond a wall. The camera's cases keep the
robots' centres inside the arena (``raycast.camera`` has no walls: they cannot block a line of
sight between two of them).
"""

import math

import numpy as np
import pytest

from coopfdi_env.sim import raycast
from coopfdi_env.sim.config import ArenaParams, RobotParams
from coopfdi_env.sim.world import Geometry, Layout, make_layout, sample_poses

from helpers.geometry import chipmunk_geometry

ROBOT = RobotParams()
RAD = ROBOT.body_radius_m
HALF = math.radians(ROBOT.sonar_half_angle_deg)
RAY_OFFSETS = np.linspace(-HALF, HALF, Geometry.N_SONAR_RAYS).tolist()


def _identical(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _reference(arena: ArenaParams, layout: Layout, poses: np.ndarray) -> Geometry:
    """Chipmunk's geometry of ``poses`` (``helpers.geometry``)."""
    return chipmunk_geometry(arena, layout, poses, ROBOT)


def _inside(arena: ArenaParams, poses: np.ndarray) -> bool:
    x, y = poses[:, 0], poses[:, 1]
    return bool(np.all((0 < x) & (x < arena.width_m) & (0 < y) & (y < arena.height_m)))


def _assert_matches(arena: ArenaParams, layout: Layout, poses: np.ndarray) -> None:
    """raycast with E = 1 is Geometry on these poses (the camera where the centres are inside the arena)."""
    geo = _reference(arena, layout, poses)
    pillars, mask = raycast.pillar_arrays([layout])
    sonar = raycast.sonar(poses[None], pillars, mask, arena, ROBOT)
    assert _identical(sonar[0], geo.sonar(poses)), (poses.tolist(), layout, arena, sonar[0] - geo.sonar(poses))
    if _inside(arena, poses):
        visible, bearing = raycast.camera(poses[None], pillars, mask, ROBOT)
        ref_visible, ref_bearing = geo.camera(poses)
        assert _identical(visible[0], ref_visible) and _identical(bearing[0], ref_bearing), (poses.tolist(), layout)


def _arena(rng: np.random.Generator) -> ArenaParams:
    w, h = rng.uniform(2.0, 6.0, 2)
    return ArenaParams(width_m=float(w), height_m=float(h), n_obstacles=int(rng.integers(0, 7)))


def _unit(angle: float) -> np.ndarray:
    return np.array([math.cos(angle), math.sin(angle)])


def test_random_scenes_match_pymunk():
    """Random arenas, drawn pillars, collision-free poses of 1 to 4 robots, random headings."""
    rng = np.random.default_rng(0)
    for k in range(400):
        arena = _arena(rng)
        layout = make_layout(arena, rng)
        _assert_matches(arena, layout, sample_poses(rng, (3, 3, 2, 4, 1)[k % 5], layout, arena, ROBOT))


def _hard_case(kind: str, rng: np.random.Generator) -> tuple[ArenaParams, Layout, np.ndarray]:
    """A random scene with one hard case built into it."""
    arena = _arena(rng)
    layout = make_layout(arena, rng)
    poses = sample_poses(rng, 3, layout, arena, ROBOT)
    w, h = arena.width_m, arena.height_m
    i, j, k = rng.permutation(3)
    tiny = [0.0, 1e-12, -1e-12, 1e-9, -1e-9, float(rng.uniform(-0.05, 0.05))]
    if kind == "wall":  # against a wall (touching it, or just off), facing it
        gap = float(rng.choice([0.0, 1e-12, rng.uniform(0, 0.05)]))
        side = rng.integers(4)
        axis, value = [(1, RAD + gap), (0, w - RAD - gap), (1, h - RAD - gap), (0, RAD + gap)][side]
        poses[i, axis] = value
        poses[i, 2] = (-math.pi / 2, 0.0, math.pi / 2, math.pi)[side] + rng.uniform(-0.3, 0.3)
    elif kind in ("corner", "corner behind"):  # in a corner, one of its rays at the corner point, or
        # its back to it (the rays' lines pass the corner behind the robot: the reduced wall query)
        cx, cy = [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)][rng.integers(4)]
        d1, d2 = rng.choice([RAD, RAD + 1e-12, rng.uniform(RAD, 1.0)], 2)
        poses[i, :2] = (d1 if cx == 0 else w - d1), (d2 if cy == 0 else h - d2)
        aim = math.atan2(cy - poses[i, 1], cx - poses[i, 0]) + (math.pi if kind == "corner behind" else 0.0)
        poses[i, 2] = aim - rng.choice(RAY_OFFSETS) + rng.choice(tiny)
    elif kind == "pillar" and layout.obstacles:  # touching a pillar (or just off it), facing it
        ox, oy, r = layout.obstacles[rng.integers(len(layout.obstacles))]
        angle = rng.uniform(-math.pi, math.pi)
        poses[i, :2] = np.array([ox, oy]) + (RAD + r + rng.choice([0.0, 1e-12, rng.uniform(0, 0.3)])) * _unit(angle)
        poses[i, 2] = angle + math.pi + rng.uniform(-0.5, 0.5)
    elif kind == "cone edge":  # a peer grazing the outermost ray, just in or just out
        distance = rng.uniform(2 * RAD + 0.01, 3.0)
        edge = rng.choice([-1, 1]) * (HALF + math.asin(RAD / distance)) + rng.choice(tiny)
        poses[j, :2] = poses[i, :2] + distance * _unit(poses[i, 2] + edge)
    elif kind == "range edge":  # a peer at the far end of a ray, just within reach or just beyond it
        reach = RAD + ROBOT.sonar_range_m
        distance = reach + RAD + rng.choice(tiny + [-RAD, float(rng.uniform(-0.05, 0.05))])
        poses[j, :2] = poses[i, :2] + distance * _unit(poses[i, 2] + rng.choice(RAY_OFFSETS) + rng.choice(tiny))
    elif kind == "third robot":  # robot k on or beside the line of sight from i to j
        direction = poses[j, :2] - poses[i, :2]
        length = rng.uniform(4 * RAD + 0.05, 3.3)
        poses[j, :2] = poses[i, :2] + direction / np.hypot(*direction) * length
        normal = np.array([-direction[1], direction[0]]) / np.hypot(*direction)
        off = rng.choice([0.0, RAD, -RAD, RAD * (1 + 1e-12), RAD * (1 - 1e-12), rng.uniform(-2 * RAD, 2 * RAD)])
        poses[k, :2] = poses[i, :2] + (poses[j, :2] - poses[i, :2]) * rng.uniform(0.3, 0.7) + normal * off
        heading = math.atan2(direction[1], direction[0])
        poses[i, 2], poses[j, 2] = heading + rng.uniform(-0.5, 0.5), heading + math.pi + rng.uniform(-0.5, 0.5)
    elif kind == "pillar on the line" and layout.obstacles:  # i and j on either side of a pillar
        ox, oy, r = layout.obstacles[rng.integers(len(layout.obstacles))]
        angle = rng.uniform(-math.pi, math.pi)
        off = rng.choice([0.0, r, -r, r * (1 + 1e-12), r * (1 - 1e-12), rng.uniform(-r, r)])
        centre = np.array([ox, oy]) - off * _unit(angle + math.pi / 2)
        poses[i, :2] = centre - rng.uniform(r + RAD, r + 1.5) * _unit(angle)
        poses[j, :2] = centre + rng.uniform(r + RAD, r + 1.5) * _unit(angle)
        poses[i, 2], poses[j, 2] = angle + rng.uniform(-0.5, 0.5), angle + math.pi + rng.uniform(-0.5, 0.5)
    elif kind == "touching robots":  # in contact, just apart, or overlapping as pymunk's contacts may
        angle = rng.uniform(-math.pi, math.pi)
        poses[j, :2] = poses[i, :2] + (2 * RAD + rng.choice([0.0, 1e-12, -1e-12, -0.02])) * _unit(angle)
        poses[i, 2] = angle + rng.uniform(-0.3, 0.3)
    elif kind == "anywhere":  # inside pillars, robots and walls, and beyond them (the sonar only)
        poses[:, 0], poses[:, 1] = rng.uniform(-0.3, w + 0.3, 3), rng.uniform(-0.3, h + 0.3, 3)
    return arena, layout, poses


KINDS = [
    "wall",
    "corner",
    "pillar",
    "cone edge",
    "third robot",
    "pillar on the line",
    "touching robots",
    "anywhere",
    "range edge",
    "corner behind",
]


@pytest.mark.parametrize("kind", KINDS)
def test_hard_cases_match_pymunk(kind):
    rng = np.random.default_rng(KINDS.index(kind))
    for _ in range(250):
        _assert_matches(*_hard_case(kind, rng))


def test_a_ray_grazing_the_far_corner_matches_pymunk():
    """A robot along a wall about 3.08 m from the side wall, its outermost ray within 20 ulps of the
    far corner: that ray is the cone's nearest (its neighbour, 3.75 deg off, meets the side wall
    further out). So near the corner chipmunk's test of the ray's line against the face's ends can
    fail in rounding, and the wall's end cap (outside the arena, met almost tangentially) answers
    instead of the face: with the face alone, 22 % of these readings differ, by up to 1.5e-12 m."""
    rng = np.random.default_rng(5)
    for k in range(16):
        w, h = rng.uniform(3.3, 6.0, 2)
        arena = ArenaParams(width_m=float(w), height_m=float(h), n_obstacles=0)
        x, y = rng.uniform(3.06, 3.095), RAD + float(rng.choice([0.0, rng.uniform(0, 5e-4)]))
        corner, ray = (0.0, 0.0), -1  # the bottom-left corner; mirrored to the other three
        if k % 4 in (1, 2):
            x, corner, ray = w - x, (w, corner[1]), 0
        if k % 4 in (2, 3):
            y, corner, ray = h - y, (corner[0], h), -1 - ray
        aim = math.atan2(corner[1] - y, corner[0] - x) - RAY_OFFSETS[ray]
        poses = np.array(
            [[[x, y, aim + m * math.ulp(aim)], [w / 2, h / 2, 0.0], [w / 2 + 0.5, h / 2, 0.0]] for m in range(-20, 21)]
        )
        pillars, mask = raycast.pillar_arrays([Layout(())] * len(poses))
        sonar = raycast.sonar(poses, pillars, mask, arena, ROBOT)
        reference = np.array([_reference(arena, Layout(()), p).sonar(p) for p in poses])
        assert _identical(sonar, reference), (k, np.flatnonzero(sonar != reference))
        assert np.allclose(sonar[:, 0], math.hypot(corner[0] - x, corner[1] - y) - RAD, atol=1e-9)  # the corner ray


def _batch(rng: np.random.Generator, n_env: int) -> tuple[ArenaParams, list[Layout], np.ndarray]:
    """One arena, E layouts with 0 to 6 pillars, E scenes (some hard) of 3 robots."""
    arena = ArenaParams(width_m=4.5, height_m=3.5, n_obstacles=6)
    layouts = [Layout(make_layout(arena, rng).obstacles[: rng.integers(7)]) for _ in range(n_env)]
    poses = np.stack([sample_poses(rng, 3, layout, arena, ROBOT) for layout in layouts])
    poses[0, 0] = (RAD, RAD, -3 * math.pi / 4)  # in the corner, facing it
    poses[1, 1, :2] = (-0.05, 1.0)  # beyond the wall: the full wall query for that env's robot
    poses[2, 2, :2] = poses[2, 0, :2] + (2 * RAD, 0.0)  # touching robot 0
    return arena, layouts, poses


def test_a_batch_is_each_env_alone():
    """E envs stacked (different pillar counts, padding masked) give each env's E = 1 results, bit for bit."""
    rng = np.random.default_rng(7)
    arena, layouts, poses = _batch(rng, 24)
    pillars, mask = raycast.pillar_arrays(layouts, max_pillars=8)
    pillars[~mask] = rng.uniform(0.0, 4.0, (int((~mask).sum()), 3))  # the padding is never read
    sonar = raycast.sonar(poses, pillars, mask, arena, ROBOT)
    visible, bearing = raycast.camera(poses, pillars, mask, ROBOT)
    assert sonar.shape == (24, 3) and visible.shape == bearing.shape == (24, 3, 3)
    for e, layout in enumerate(layouts):
        alone, alone_mask = raycast.pillar_arrays([layout])
        assert _identical(sonar[e], raycast.sonar(poses[e : e + 1], alone, alone_mask, arena, ROBOT)[0])
        alone_visible, alone_bearing = raycast.camera(poses[e : e + 1], alone, alone_mask, ROBOT)
        assert _identical(visible[e], alone_visible[0]) and _identical(bearing[e], alone_bearing[0])
        geo = _reference(arena, layout, poses[e])
        assert _identical(sonar[e], geo.sonar(poses[e]))
        if _inside(arena, poses[e]):
            ref_visible, ref_bearing = geo.camera(poses[e])
            assert _identical(visible[e], ref_visible) and _identical(bearing[e], ref_bearing)


def test_pillar_arrays_pad_and_mask():
    layouts = [Layout(((1.0, 2.0, 0.2),)), Layout(()), Layout(((1.0, 1.0, 0.1), (2.0, 2.0, 0.3)))]
    pillars, mask = raycast.pillar_arrays(layouts)
    assert pillars.shape == (3, 2, 3) and mask.tolist() == [[True, False], [False, False], [True, True]]
    assert pillars[2].tolist() == [[1.0, 1.0, 0.1], [2.0, 2.0, 0.3]] and pillars[0, 0].tolist() == [1.0, 2.0, 0.2]
    assert raycast.pillar_arrays(layouts, max_pillars=4)[0].shape == (3, 4, 3)
    assert raycast.pillar_arrays([])[0].shape == (0, 0, 3)
    with pytest.raises(ValueError, match="max_pillars"):
        raycast.pillar_arrays(layouts, max_pillars=1)
