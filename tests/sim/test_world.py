"""The arena and its ray casts."""

import math

import numpy as np
import pymunk
import pytest

from coopfdi_env.sim.config import ArenaParams, RobotParams
from coopfdi_env.sim.plants import KinematicPlant, PymunkPlant
from coopfdi_env.sim.world import make_layout, sample_poses


@pytest.mark.parametrize("plant_cls", [PymunkPlant, KinematicPlant])
def test_fast_ray_casts_match_pymunk_queries(plant_cls):
    """Geometry calls pymunk's C query directly; it must agree with Space.segment_query_first."""
    robot, arena = RobotParams(), ArenaParams()
    rng = np.random.default_rng(0)
    layout = make_layout(arena, rng)
    args = (robot, arena, 0.1, 3) + ((4,) if plant_cls is PymunkPlant else ())
    plant = plant_cls(*args)
    plant.reset(layout, sample_poses(rng, 3, layout, arena, robot))
    geo = plant.geometry
    robot_shapes = {s: i for i, b in enumerate(plant.bodies) for s in b.shapes}
    for _ in range(500):
        i = int(rng.integers(3))
        start = tuple(plant.pose[i, :2])
        angle = rng.uniform(-math.pi, math.pi)
        end = (start[0] + 5 * math.cos(angle), start[1] + 5 * math.sin(angle))
        ptr, alpha = geo.cast(i, start, end)
        ref = plant.space.segment_query_first(start, end, 0.0, pymunk.ShapeFilter(group=i + 1))
        assert (ptr == pymunk._chipmunk.ffi.NULL) == (ref is None)
        if ref is not None:
            assert alpha == ref.alpha
            assert ptr == ref.shape._shape
            assert robot_shapes.get(ref.shape) != i  # never its own body


def test_layout_is_seeded_and_clear():
    arena = ArenaParams(n_obstacles=5)
    a = make_layout(arena, np.random.default_rng(1))
    b = make_layout(arena, np.random.default_rng(1))
    c = make_layout(arena, np.random.default_rng(2))
    assert a == b and a != c and len(a.obstacles) == 5
    for x, _y, r in a.obstacles:
        assert r + 0.45 <= x <= arena.width_m - r - 0.45
    fixed = ArenaParams(layout_seed=9)
    assert make_layout(fixed, np.random.default_rng(1)) == make_layout(fixed, np.random.default_rng(2))


def test_start_poses_do_not_overlap():
    robot, arena = RobotParams(), ArenaParams()
    for seed in range(30):
        rng = np.random.default_rng(seed)
        layout = make_layout(arena, rng)
        poses = sample_poses(rng, 3, layout, arena, robot)
        for i in range(3):
            for j in range(i + 1, 3):
                assert math.dist(poses[i, :2], poses[j, :2]) >= 2 * robot.body_radius_m
            for x, y, r in layout.obstacles:
                assert math.dist(poses[i, :2], (x, y)) >= robot.body_radius_m + r
