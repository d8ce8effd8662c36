"""The arena and its ray casts."""

import math

import numpy as np
import pymunk
import pytest

import coopfdi_env
from coopfdi_env.sim.config import ArenaParams, NoiseParams, RobotParams
from coopfdi_env.sim.plants import PymunkPlant
from coopfdi_env.sim.world import make_layout, sample_poses


def test_fast_ray_casts_match_pymunk_queries():
    """Geometry calls pymunk's C query directly; it must agree with Space.segment_query_first."""
    robot, arena = RobotParams(), ArenaParams()
    rng = np.random.default_rng(0)
    layout = make_layout(arena, rng)
    plant = PymunkPlant(robot, arena, 0.1, 3, 4)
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


# ---- the camera: field of view and line of sight ------------------------------------------
# Geometry.camera: robot i sees robot j when j is within camera_range_m (plus a body radius),
# within +-camera_half_fov_deg of i's heading, and the segment between their centres reaches
# j's body before anything else: "a pillar, a wall or the third robot" blocks it. Observation
# entries of robot i: 5 + 3k (peer k in view), 6 + 3k (its bearing, deg, counter-clockwise),
# 7 + 3k (the camera's range to its centre, m), peer k = robot (i + 1 + k) mod 3.

SILENT = NoiseParams(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # exact readings: bearings and ranges as the geometry gives them


def _view(obs, viewer: int, seen: int) -> tuple[float, float]:
    """(in view, bearing deg) of robot ``seen`` in robot ``viewer``'s observation; asserts its range."""
    k = (seen - viewer - 1) % 3
    o = obs[f"robot_{viewer}"]
    if o[5 + 3 * k] == 0.0:
        assert o[7 + 3 * k] == 0.0  # no range for a peer out of view
    return float(o[5 + 3 * k]), float(o[6 + 3 * k])


def _range_m(obs, viewer: int, seen: int) -> float:
    """The camera's range to robot ``seen`` in robot ``viewer``'s observation, m."""
    return float(obs[f"robot_{viewer}"][7 + 3 * ((seen - viewer - 1) % 3)])


def _bearing_deg(viewer: tuple[float, float, float], x: float, y: float) -> float:
    vx, vy, heading_deg = viewer
    b = math.degrees(math.atan2(y - vy, x - vx)) - heading_deg
    return (b + 180.0) % 360.0 - 180.0


def _camera(plant, pillars, poses):
    env = coopfdi_env.parallel_env(plant=plant, noise=SILENT, arena=ArenaParams(obstacles=pillars))
    obs, _ = env.reset(seed=0, options={"faults": [], "poses": poses})
    return obs


@pytest.mark.parametrize("plant", ["pymunk", "kinematic"])
def test_a_pillar_on_the_line_of_sight_hides_the_peer(plant):
    """Robots 0 and 1 face each other 2 m apart (well inside range and view); robot 2 is far off
    to the side, behind both. A pillar exactly between 0 and 1 hides each from the other (and
    is what their sonars read); moved 0.5 m off the line it hides nothing, and each sees the
    other at the bearing of the geometry."""
    r0, r1, r2 = (1.0, 2.0, 0.0), (3.0, 2.0, 170.0), (2.0, 3.7, 0.0)
    poses = {"robot_0": r0, "robot_1": r1, "robot_2": r2}
    obs = _camera(plant, ((2.0, 2.0, 0.2),), poses)
    assert _view(obs, 0, 1) == (0.0, 0.0) and _view(obs, 1, 0) == (0.0, 0.0)
    assert obs["robot_0"][4] == pytest.approx(2.0 - 0.2 - 1.0 - 0.1, abs=1e-4)  # sonar: the pillar's face
    obs = _camera(plant, ((2.0, 2.5, 0.2),), poses)  # the line y = 2 clears it by 0.3 m
    for viewer, seen, (x, y, _) in ((0, 1, r1), (1, 0, r0)):
        in_view, bearing = _view(obs, viewer, seen)
        expected = _bearing_deg(poses[f"robot_{viewer}"], x, y)
        assert in_view == 1.0 and bearing == pytest.approx(expected, abs=1e-4), (viewer, seen)
    assert _view(obs, 0, 1)[1] == pytest.approx(0.0, abs=1e-4)  # dead ahead of robot 0
    assert _range_m(obs, 0, 1) == pytest.approx(2.0, abs=1e-4) and _range_m(obs, 1, 0) == pytest.approx(2.0, abs=1e-4)
    assert _view(obs, 1, 0)[1] == pytest.approx(10.0, abs=1e-4)  # robot 1 heads 170: 0 is 10 deg to its left
    assert _view(obs, 0, 2) == (0.0, 0.0) and _view(obs, 1, 2) == (0.0, 0.0)  # 2 is out of both views


@pytest.mark.parametrize("plant", ["pymunk", "kinematic"])
def test_the_third_robot_on_the_line_of_sight_hides_the_peer(plant):
    """The camera model counts robots as occluders: robot 2 standing exactly between 0 and 1
    hides them from each other (and is seen itself, dead ahead of both); moved aside, it does not."""
    r0, r1 = (1.0, 2.0, 0.0), (3.0, 2.0, 180.0)
    obs = _camera(plant, (), {"robot_0": r0, "robot_1": r1, "robot_2": (2.0, 2.0, 90.0)})
    assert _view(obs, 0, 1) == (0.0, 0.0) and _view(obs, 1, 0) == (0.0, 0.0)
    assert _view(obs, 0, 2) == (1.0, pytest.approx(0.0, abs=1e-4))
    assert _view(obs, 1, 2) == (1.0, pytest.approx(0.0, abs=1e-4))
    obs = _camera(plant, (), {"robot_0": r0, "robot_1": r1, "robot_2": (2.0, 2.4, 90.0)})  # 0.4 m off the line
    assert _view(obs, 0, 1) == (1.0, pytest.approx(0.0, abs=1e-4))
    assert _view(obs, 1, 0) == (1.0, pytest.approx(0.0, abs=1e-4))
    expected = _bearing_deg(r0, 2.0, 2.4)  # robot 2, 0.4 m off the line at 1 m: 21.8 deg to 0's left
    assert _view(obs, 0, 2) == (1.0, pytest.approx(expected, abs=1e-4)) and expected == pytest.approx(21.8, abs=0.1)


def test_the_field_of_view_and_the_range_are_per_viewer():
    """A clear line of sight is not enough: the viewer must face the peer (+-30 deg) and be within range."""
    half_fov = RobotParams().camera_half_fov_deg
    far = (3.0, 3.0, 0.0)  # robot 2 out of the way
    for heading, seen in ((180.0 + half_fov - 1.0, True), (180.0 + half_fov + 1.0, False)):
        obs = _camera("kinematic", (), {"robot_0": (1.0, 1.0, 0.0), "robot_1": (2.0, 1.0, heading), "robot_2": far})
        assert _view(obs, 0, 1)[0] == 1.0  # robot 0 faces robot 1 whatever robot 1 does
        assert _view(obs, 1, 0)[0] == float(seen), heading
    reach = RobotParams().camera_range_m + RobotParams().body_radius_m  # centre to centre
    for gap, seen in ((reach - 0.01, True), (reach + 0.01, False)):
        obs = _camera("kinematic", (), {"robot_0": (0.3, 0.3, 0.0), "robot_1": (0.3 + gap, 0.3, 180.0), "robot_2": far})
        assert _view(obs, 0, 1)[0] == float(seen) and _view(obs, 1, 0)[0] == float(seen), gap


def test_the_camera_range_is_unbiased_with_the_modelled_spread():
    """Two robots facing each other, still, centres d apart: over 2,000 readings the camera's range
    has mean d and standard deviation k d^2 (``NoiseParams.camera_range_per_m``), each within a
    bound that a right model fails with probability below 1e-6 (a 5-sigma normal bound on the
    mean; the sample variance's chi-square spread, +-15 %, is over 6 of its sigmas)."""
    k = NoiseParams().camera_range_per_m
    for d in (0.5, 1.5):
        env = coopfdi_env.parallel_env(plant="kinematic", max_cycles=2000)
        poses = {"robot_0": (1.0, 2.0, 0.0), "robot_1": (1.0 + d, 2.0, 180.0), "robot_2": (3.5, 0.5, 0.0)}
        env.reset(seed=3, options={"faults": [], "poses": poses})
        ranges = []
        for _ in range(2000):
            obs, *_ = env.step({a: np.zeros(2, np.float32) for a in env.agents})
            ranges.append(_range_m(obs, 0, 1))
        sigma = k * d * d
        assert abs(np.mean(ranges) - d) <= 5 * sigma / math.sqrt(len(ranges)), (d, np.mean(ranges))
        assert np.std(ranges) == pytest.approx(sigma, rel=0.15), (d, np.std(ranges))
