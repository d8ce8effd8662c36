"""``raycast``'s numba kernels: threads that query at once, inputs of any layout, the same bits without the JIT.

``tests/sim/test_raycast.py`` pins the readings to chipmunk's; here the kernels must keep no state
between calls (two threads querying at once read what they read in turn), take any array-like input
without compiling again, and run as plain Python under ``NUMBA_DISABLE_JIT=1`` with the same bytes.
"""

from __future__ import annotations

import math
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from coopfdi_env.sim import raycast
from coopfdi_env.sim.config import ArenaParams
from coopfdi_env.sim.world import Geometry, Layout

from helpers.geometry import chipmunk_geometry
from helpers.nojit import trace_without_jit

SCENES = r"""
import math

import numpy as np

from coopfdi_env.sim import raycast
from coopfdi_env.sim.config import ArenaParams, RobotParams
from coopfdi_env.sim.world import make_layout, sample_poses

ROBOT = RobotParams()


def scene(seed, n_env):
    # n_env teams of 3 in one random arena, each with its own pillars; some robots in a corner facing
    # it (the walls' end caps), against a wall, anywhere (inside pillars, peers and walls, beyond them)
    rng = np.random.default_rng(seed)
    w, h = (float(v) for v in rng.uniform(2.0, 6.0, 2))
    arena = ArenaParams(width_m=w, height_m=h, n_obstacles=int(rng.integers(0, 7)))
    layouts = [make_layout(arena, rng) for _ in range(n_env)]
    pose = np.stack([sample_poses(rng, 3, layout, arena, ROBOT) for layout in layouts])
    rad = ROBOT.body_radius_m
    for e in range(0, n_env, 3):  # robot 0 in a corner, facing it
        cx, cy = ((0.0, 0.0), (w, 0.0), (w, h), (0.0, h))[e % 4]
        x, y = (rad if cx == 0 else w - rad), (rad if cy == 0 else h - rad)
        pose[e, 0] = x, y, math.atan2(cy - y, cx - x)
    for e in range(1, n_env, 3):  # robot 1 at the right wall (touching it, or just off), facing it
        pose[e, 1] = w - rad - float(rng.choice([0.0, 1e-12, 0.01])), pose[e, 1, 1], rng.uniform(-0.3, 0.3)
    for e in range(2, n_env, 3):  # anywhere, robot 2 inside the left wall
        pose[e, :, 0], pose[e, :, 1] = rng.uniform(-0.3, w + 0.3, 3), rng.uniform(-0.3, h + 0.3, 3)
        pose[e, 2, 0] = -0.02
    pillars, mask = raycast.pillar_arrays(layouts, max_pillars=6)
    return pose, pillars, mask, arena


def read(pose, pillars, mask, arena):
    return (raycast.sonar(pose, pillars, mask, arena, ROBOT), *raycast.camera(pose, pillars, mask, ROBOT))


def trace():
    out = [type(raycast._sonar).__name__]
    for seed, n_env in enumerate((1, 2, 5, 12)):
        out.extend(read(*scene(seed, n_env)))
    return out
"""

_SPACE: dict = {}
exec(SCENES, _SPACE)
scene, read, ROBOT = _SPACE["scene"], _SPACE["read"], _SPACE["ROBOT"]


def _bytes(readings) -> list[tuple[str, tuple[int, ...], bytes]]:
    return [(a.dtype.str, a.shape, a.tobytes()) for a in readings]


def test_threads_querying_at_once_read_as_in_turn():
    """Four threads, 96 calls on 24 different batches of 1, 8 or 40 teams (batches of one shape at
    once), five rounds: each call reads what it reads alone, byte for byte (the kernels release the
    GIL, so the calls do overlap; a short switch interval makes Python code interleave too)."""
    batches = [scene(100 + k, (1, 8, 40)[k % 3]) for k in range(24)]
    alone = [_bytes(read(*b)) for b in batches]
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        with ThreadPoolExecutor(max_workers=4) as pool:
            for _ in range(5):
                together = list(pool.map(lambda b: _bytes(read(*b)), batches * 4))
                assert together == alone * 4
    finally:
        sys.setswitchinterval(interval)


def test_inputs_of_any_layout_read_the_same_and_compile_once():
    """Lists, float32, Fortran order, read-only and strided views all read as the C float64 arrays,
    with each kernel's one compiled signature."""
    pose, pillars, mask, arena = scene(7, 6)
    reference = _bytes(read(pose, pillars, mask, arena))
    frozen = [a.copy() for a in (pose, pillars, mask)]
    for a in frozen:
        a.flags.writeable = False
    wide = np.zeros((6, 3, 5))
    wide[..., :3] = pose
    variants = [
        (pose.tolist(), pillars.tolist(), mask.tolist()),
        (np.asfortranarray(pose), np.asfortranarray(pillars), np.asfortranarray(mask)),
        tuple(frozen),
        (wide[..., :3], pillars, mask.astype(np.int8)),
    ]
    for p, q, m in variants:
        assert _bytes(read(p, q, m, arena)) == reference
    read(pose.astype(np.float32), pillars, mask, arena)  # other numbers, the same kernels
    for kernel in (raycast._sonar, raycast._camera, raycast._offsets):
        assert len(getattr(kernel, "signatures", [None])) == 1


def test_bad_shapes_are_named():
    pose, pillars, mask, arena = scene(3, 2)
    for args in (
        (pose[0], pillars, mask),
        (pose[..., :2], pillars, mask),
        (pose, pillars[:1], mask),
        (pose, pillars, mask[:, :2]),
    ):
        with pytest.raises(ValueError, match="pose|pillars"):
            raycast.sonar(*args, arena, ROBOT)
        with pytest.raises(ValueError, match="pose|pillars"):
            raycast.camera(*args, ROBOT)


def test_the_same_bits_without_the_jit():
    """``NUMBA_DISABLE_JIT=1`` runs the kernels as Python: four batches of random and hard scenes
    (corners, walls, starts inside shapes and beyond the walls) read the same bytes."""
    got = trace_without_jit(SCENES)
    here = _SPACE["trace"]()
    assert got[0] == "function" and here[0] == "CPUDispatcher"  # Python there, compiled here
    assert _bytes(got[1:]) == _bytes(here[1:])


def _geometry(arena: ArenaParams, layout: Layout, poses: np.ndarray) -> Geometry:
    """Chipmunk's geometry of ``poses`` (``helpers.geometry``)."""
    return chipmunk_geometry(arena, layout, poses, ROBOT)


def test_two_robots_at_one_point_read_as_chipmunk():
    """A line of sight of length 0 divides by 0 in ``CircleSegmentQuery`` (NaN in C, so no hit): the
    kernels divide as C does (numba's NumPy error model), they do not raise."""
    arena, layout = ArenaParams(width_m=4.0, height_m=4.0, n_obstacles=1), Layout(((2.0, 2.6, 0.2),))
    poses = np.array([[1.0, 1.0, 0.3], [1.0, 1.0, 0.2], [2.0, 1.5, 0.0]])
    geo = _geometry(arena, layout, poses)
    pillars, mask = raycast.pillar_arrays([layout])
    got = read(poses[None], pillars, mask, arena)
    assert _bytes(r[0] for r in got) == _bytes([geo.sonar(poses), *geo.camera(poses)])
    assert got[1][0, 0, 1]  # robot 0 sees robot 1 (its start inside robot 1, alpha 0)


def test_a_ray_along_a_wall_matches_chipmunk():
    """The sonar casts no ray at a wall that every ray of the cone moves away from, when the start
    lies more than ``_MARGIN_M`` inside its face: robots whose outermost ray runs along a wall,
    turned towards it or away by 0 to 1e-3 rad, their centres from 0 to 3 mm off the face (or
    beyond it), read as chipmunk, byte for byte."""
    rng = np.random.default_rng(12)
    half = math.radians(ROBOT.sonar_half_angle_deg)
    turns = [0.0, 1e-12, 1e-9, 1e-7, 1e-6, 1e-5, 3e-5, 1e-4, 3e-4, 1e-3]
    gaps = [0.0, 1e-12, -1e-12, 1e-9, 1e-6, 0.99e-4, 1e-4, 1.01e-4, 2e-4, 5e-4, 1e-3, 3e-3]
    for k in range(800):
        pose, pillars, mask, arena = scene(200 + k, 1)
        w, h = arena.width_m, arena.height_m
        side, sign = k % 4, (1, -1)[(k // 4) % 2]  # the wall; which outermost ray runs along it
        along = (0.0, math.pi / 2, math.pi, -math.pi / 2)[side] + (0.0, math.pi)[(k // 8) % 2]
        gap = float(rng.choice(gaps)) if k % 5 else float(rng.uniform(0, 0.3))
        x, y = [
            (rng.uniform(0, w), gap),
            (w - gap, rng.uniform(0, h)),
            (rng.uniform(0, w), h - gap),
            (gap, rng.uniform(0, h)),
        ][side]
        pose[0, 0] = x, y, along + sign * half + float(rng.choice(turns)) * rng.choice([-1, 1])
        layout = Layout(tuple(map(tuple, pillars[0][mask[0]].tolist())))
        sonar = raycast.sonar(pose, pillars, mask, arena, ROBOT)
        reference = _geometry(arena, layout, pose[0]).sonar(pose[0])
        assert sonar[0].tobytes() == reference.tobytes(), (k, pose[0].tolist(), sonar[0] - reference)
