"""The sonar and the camera as compiled loops over a batch of envs, chipmunk's queries bit for bit.

:class:`~coopfdi_env.sim.world.Geometry` casts each ray with chipmunk's
``cpSpaceSegmentQueryFirst``, one C call per ray and one env at a time. Here the same queries are
numba kernels over a leading env axis E: poses ``(E, R, 3)`` (x_m, y_m, heading_rad), pillars
``(E, P, 3)`` (x_m, y_m, radius_m) padded to a common P with a mask ``(E, P)``
(:func:`pillar_arrays`). Each kernel loops over the envs, robots, rays and shapes and runs
chipmunk's full query for every ray and every shape: the four walls as segments of radius t/2,
every unmasked pillar and every other robot as a circle.

The results are bit-identical to ``Geometry``'s (``tests/sim/test_raycast.py`` pins them), so a
team of a batch (``coopfdi_env.sim.batched``) reads what the scalar env's team reads: each query
repeats chipmunk's floating-point formulas operation by operation, in doubles (pymunk's
``cpFloat``), in chipmunk's order. The kernels are compiled without fastmath, so LLVM neither
reorders nor fuses (FMA) their operations; ``NUMBA_DISABLE_JIT=1`` runs the same code as Python,
with the same numbers (pinned too). ``cpShapeSegmentQuery`` with radius 0 first asks whether the
ray starts inside the shape (its point query: the distance from the start to the shape, minus its
radius, is <= 0), and then hits it at alpha 0; otherwise it hits

* a circle (a pillar, a robot) at the smaller root of the ray's quadratic, when that lies in
  [0, 1] (``CircleSegmentQuery``);
* a wall, a segment of radius t/2 whose inner face is the arena's edge (``build_space``; its
  normal ``cpvrperp(cpvnormalize(b - a))``, with cpvnormalize's CPFLOAT_MIN added to the length),
  where the ray crosses the face's plane, when the ray's line passes between the face's ends; else
  at the first of its two rounded end caps, as circles (``cpSegmentShapeSegmentQuery``). The caps
  lie outside the arena, so a ray from inside meets one only where its line passes within a
  rounding error of a corner: there the test against the face's ends can fail in rounding, and a
  cap, met almost tangentially, answers instead of the face, up to ~1e-12 m further. Such a ray
  can make the reading: a robot along a wall whose outermost ray grazes the far corner has that
  ray as its nearest.

The point queries do not depend on the ray, so the sonar asks them once per robot: a start inside
any shape reads 0, as each of its rays would hit that shape at alpha 0.

``cpSpaceSegmentQueryFirst`` keeps the smallest alpha below 1. Its bounding-box tree could only
change that where two shapes are hit at the same alpha to within a rounding error; for such ties
the camera keeps chipmunk's order (the pillars, static, before the robots) and counts a tie
between two robots as hidden. The camera needs no walls: a line of sight between two centres
inside the arena cannot meet them.

The trigonometry. The kernels take the headings' sines and cosines from ``math.sin`` and
``math.cos``: the C library's (compiled, numba calls the process's libm, as Python's ``math``
does). ``Geometry`` takes NumPy's (``np.sin``, ``np.cos``). On this CPU the two are equal (2
million random headings through a numba loop against NumPy, a scratch check), and the readings
are bit-identical only because of that: on a CPU whose NumPy SIMD kernels for float64 sin or cos
differ from the C library's in the last bit, a ray's end would differ from ``Geometry``'s by an
ulp, a reading could differ in its last bits, and ``tests/sim/test_raycast.py`` would fail there
(the cure then: NumPy's sines and cosines in the Python wrapper, passed to the kernel, as the arc
tangents are). The camera's arc tangents are NumPy's on both sides, for that reason: on this CPU
NumPy's float64 arctan2 (an AVX-512 kernel) differs from the C library's ``atan2`` in the last
bit for about 7 % of arguments (the same scratch check; with ``math.atan2`` in the kernel, 20 of
the 400 random scenes of the tests read other bearings than ``Geometry``), so :func:`camera`
computes the directions with ``np.arctan2`` between two kernels. That relies on NumPy's result
for an element not depending on its place in the array (which the kinematic plant's
``integrate_pose`` assumes as well); on this CPU an element alone, in a long array at any offset
and in a strided view gives the same bits.

The kernels divide as C does (numba's NumPy error model): a division by zero gives an infinity or
NaN, as in chipmunk, not an exception (a line of sight of length 0, between two robots at one
point, hits no pillar). They keep no state between calls: the module holds only read-only tables
computed once (the walls of an arena, the sonar's ray angles), so threads may query at once, and
the kernels release the GIL while they run. They compile at their first call, into numba's cache
(``cache=True``), so a process that reads no batch (the scalar env asks chipmunk) compiles nothing;
the Python wrappers pass them C-contiguous, writeable float64 and bool arrays and Python floats
whatever they are given, so that each compiles once.
"""

import functools
import math

import numpy as np
from numba import njit

from .config import ArenaParams, RobotParams
from .world import WALL_THICKNESS_M, Geometry, Layout

_DBL_MIN = 2.2250738585072014e-308  # chipmunk's CPFLOAT_MIN, added to the length in cpvnormalize
_WALL_R = WALL_THICKNESS_M / 2  # the walls' radius, as build_space gives it to pymunk.Segment


@functools.lru_cache(maxsize=64)
def _walls(width: float, height: float) -> np.ndarray:
    """The four walls of a ``width x height`` arena as ``build_space`` makes them and chipmunk
    caches them: (4, 6) rows a_x, a_y, b_x, b_y, n_x, n_y, read-only. a and b are the segments' ends
    (their static body's transform is the identity), n their normal ``cpvrperp(cpvnormalize(b - a))``."""
    w, h, t = width, height, WALL_THICKNESS_M
    corners = [(0, 0), (w, 0), (w, h), (0, h)]
    rows = []
    for (ax, ay), (bx, by) in zip(corners, corners[1:] + corners[:1]):
        length = math.hypot(bx - ax, by - ay)  # build_space's arithmetic, then cpSegmentShapeInit's
        nx, ny = (by - ay) / length * t / 2, -(bx - ax) / length * t / 2
        a = float(ax + nx), float(ay + ny)
        b = float(bx + nx), float(by + ny)
        vx, vy = b[0] - a[0], b[1] - a[1]
        inv = 1.0 / (math.sqrt(vx * vx + vy * vy) + _DBL_MIN)
        rows.append((*a, *b, vy * inv, -(vx * inv)))
    table = np.array(rows)
    table.flags.writeable = False
    return table


@functools.lru_cache(maxsize=64)
def _rays(half_angle_deg: float) -> np.ndarray:
    """The sonar rays' angles from the heading as ``Geometry`` has them: (K, 2) cos, sin, read-only."""
    half = math.radians(half_angle_deg)
    angles = np.linspace(-half, half, Geometry.N_SONAR_RAYS).tolist()
    table = np.array([(math.cos(a), math.sin(a)) for a in angles])
    table.flags.writeable = False
    return table


def pillar_arrays(
    layouts: list[Layout] | tuple[Layout, ...], max_pillars: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The pillars of E layouts: ``(E, P, 3)`` (x_m, y_m, radius_m), zero-padded, and their mask ``(E, P)``.

    P is ``max_pillars``, or the most pillars of any layout when it is ``None``.
    """
    counts = [len(layout.obstacles) for layout in layouts]
    p = max(counts, default=0) if max_pillars is None else max_pillars
    if max(counts, default=0) > p:
        raise ValueError(f"pillar_arrays: a layout has {max(counts)} pillars, more than max_pillars={p}")
    pillars = np.zeros((len(layouts), p, 3))
    mask = np.zeros((len(layouts), p), dtype=bool)
    for e, layout in enumerate(layouts):
        if counts[e]:
            pillars[e, : counts[e]] = layout.obstacles
            mask[e, : counts[e]] = True
    return pillars, mask


# --------------------------------------------------------------------------------------------
# chipmunk's queries, one shape and one ray (a segment query of radius 0); inf: no hit
# --------------------------------------------------------------------------------------------


@njit(cache=True, nogil=True, error_model="numpy")
def _circle_segment(ax, ay, bx, by, cx, cy, r):
    """``CircleSegmentQuery``: alpha of the ray from a to b on the circle (c, r), in [0, 1], or inf.
    (chipmunk's rsum = r + 0 is r.)"""
    dax, day = ax - cx, ay - cy
    dbx, dby = bx - cx, by - cy
    aa = dax * dax + day * day
    ab = dax * dbx + day * dby
    qa = aa - 2.0 * ab + (dbx * dbx + dby * dby)
    qb = ab - aa
    det = qb * qb - qa * (aa - r * r)
    if det >= 0.0:
        t = (-qb - math.sqrt(det)) / qa
        if 0.0 <= t and t <= 1.0:
            return t
    return math.inf


@njit(cache=True, nogil=True, error_model="numpy")
def _inside_circle(px, py, cx, cy, r):
    """``cpCircleShapePointQuery``'s distance <= 0: the point p in the circle (c, r)."""
    dx, dy = px - cx, py - cy
    return math.sqrt(dx * dx + dy * dy) - r <= 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def _circle(ax, ay, bx, by, cx, cy, r):
    """``cpShapeSegmentQuery`` on a circle: 0 where the ray starts inside it, else its segment query."""
    if _inside_circle(ax, ay, cx, cy, r):
        return 0.0
    return _circle_segment(ax, ay, bx, by, cx, cy, r)


@njit(cache=True, nogil=True, error_model="numpy")
def _inside_wall(px, py, wall, r):
    """``cpSegmentShapePointQuery``'s distance <= 0: the point p within r of the segment ``wall``
    (a row of :func:`_walls`); the closest point by ``cpClosetPointOnSegment``."""
    ax, ay, bx, by = wall[0], wall[1], wall[2], wall[3]
    dx, dy = ax - bx, ay - by
    f = (dx * (px - bx) + dy * (py - by)) / (dx * dx + dy * dy)
    f = f if f < 1.0 else 1.0  # cpfclamp01: cpfmax(0, cpfmin(f, 1))
    f = 0.0 if 0.0 > f else f
    gx, gy = px - (bx + dx * f), py - (by + dy * f)
    return math.sqrt(gx * gx + gy * gy) - r <= 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def _wall_segment(sx, sy, ex, ey, wall, r):
    """``cpSegmentShapeSegmentQuery``: alpha of the ray from s to e on the segment ``wall`` of radius r, or inf."""
    ax, ay, bx, by, nx, ny = wall[0], wall[1], wall[2], wall[3], wall[4], wall[5]
    d = (ax - sx) * nx + (ay - sy) * ny
    fx, fy = (-nx, -ny) if d > 0.0 else (nx, ny)
    ox, oy = fx * r - sx, fy * r - sy
    sax, say = ax + ox, ay + oy
    sbx, sby = bx + ox, by + oy
    dx, dy = ex - sx, ey - sy
    if (dx * say - dy * sax) * (dx * sby - dy * sbx) <= 0.0:
        d_offset = d + (-r if d > 0.0 else r)
        ad = -d_offset
        bd = (dx * nx + dy * ny) - d_offset
        if ad * bd < 0.0:
            return ad / (ad - bd)
        return math.inf
    if r != 0.0:  # the end caps; chipmunk keeps the second on a tie
        t1 = _circle_segment(sx, sy, ex, ey, ax, ay, r)
        t2 = _circle_segment(sx, sy, ex, ey, bx, by, r)
        return t1 if t1 < t2 else t2
    return math.inf


# --------------------------------------------------------------------------------------------
# the kernels
# --------------------------------------------------------------------------------------------


@njit(cache=True, nogil=True, error_model="numpy")
def _sonar(pose, pillars, mask, walls, wall_r, rays, reach, rad):
    """(E, R) sonar readings: ``Geometry.sonar`` for each env (see :func:`sonar`)."""
    n_env, n, n_pillars = pose.shape[0], pose.shape[1], pillars.shape[1]
    out = np.empty((n_env, n))
    for e in range(n_env):
        for i in range(n):
            x, y = pose[e, i, 0], pose[e, i, 1]
            inside = False  # the point queries, the same for every ray
            for w in range(4):
                inside = inside or _inside_wall(x, y, walls[w], wall_r)
            for p in range(n_pillars):
                inside = inside or (
                    mask[e, p] and _inside_circle(x, y, pillars[e, p, 0], pillars[e, p, 1], pillars[e, p, 2])
                )
            for j in range(n):
                inside = inside or (j != i and _inside_circle(x, y, pose[e, j, 0], pose[e, j, 1], rad))
            best = 1.0
            if inside:
                best = 0.0
            else:
                c, s = reach * math.cos(pose[e, i, 2]), reach * math.sin(pose[e, i, 2])
                for k in range(rays.shape[0]):
                    ca, sa = rays[k, 0], rays[k, 1]
                    ex, ey = x + c * ca - s * sa, y + s * ca + c * sa  # the ray at phi + a, by the angle-sum rule
                    for w in range(4):
                        alpha = _wall_segment(x, y, ex, ey, walls[w], wall_r)
                        if alpha < best:
                            best = alpha
                    for p in range(n_pillars):
                        if mask[e, p]:
                            alpha = _circle_segment(x, y, ex, ey, pillars[e, p, 0], pillars[e, p, 1], pillars[e, p, 2])
                            if alpha < best:
                                best = alpha
                    for j in range(n):
                        if j != i:
                            alpha = _circle_segment(x, y, ex, ey, pose[e, j, 0], pose[e, j, 1], rad)
                            if alpha < best:
                                best = alpha
            v = best * reach - rad
            out[e, i] = 0.0 if 0.0 > v else v  # Python's max(v, 0.0)
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def _line_of_sight(pose, pillars, mask, e, i, j, rad):
    """Whether chipmunk's first hit of the ray from i's centre to j's, i's body ignored, is j's body:
    j's alpha below every pillar's (static: met first, and they win a tie), below 1, and below every
    third robot's (a tie between two robots is counted as hidden)."""
    xi, yi, xj, yj = pose[e, i, 0], pose[e, i, 1], pose[e, j, 0], pose[e, j, 1]
    best = 1.0
    for p in range(pillars.shape[1]):
        if mask[e, p]:
            alpha = _circle(xi, yi, xj, yj, pillars[e, p, 0], pillars[e, p, 1], pillars[e, p, 2])
            if alpha < best:
                best = alpha
    mine = _circle(xi, yi, xj, yj, xj, yj, rad)
    if not mine < best:
        return False
    for k in range(pose.shape[1]):
        if k != i and k != j and not mine < _circle(xi, yi, xj, yj, pose[e, k, 0], pose[e, k, 1], rad):
            return False
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def _camera(pose, pillars, mask, direction, half_fov, reach, rad):
    """``visible`` and ``bearing`` (E, R, R): ``Geometry.camera`` for each env (see :func:`camera`);
    ``direction[e, i, j]`` is NumPy's arctan2 of j's offset from i."""
    n_env, n = pose.shape[0], pose.shape[1]
    visible = np.zeros((n_env, n, n), dtype=np.bool_)
    bearing = np.zeros((n_env, n, n))
    two_pi = 2 * math.pi
    for e in range(n_env):
        for i in range(n):
            for j in range(i + 1, n):
                dx, dy = pose[e, j, 0] - pose[e, i, 0], pose[e, j, 1] - pose[e, i, 1]
                if not dx * dx + dy * dy <= reach * reach:
                    continue
                b_ij = (direction[e, i, j] - pose[e, i, 2] + math.pi) % two_pi - math.pi
                b_ji = (direction[e, i, j] - pose[e, j, 2]) % two_pi - math.pi
                sees_ij, sees_ji = abs(b_ij) <= half_fov, abs(b_ji) <= half_fov
                if (sees_ij or sees_ji) and _line_of_sight(pose, pillars, mask, e, i, j, rad):
                    if sees_ij:
                        visible[e, i, j], bearing[e, i, j] = True, b_ij
                    if sees_ji:
                        visible[e, j, i], bearing[e, j, i] = True, b_ji
    return visible, bearing


@njit(cache=True, nogil=True, error_model="numpy")
def _offsets(pose):
    """(2, E, R, R): ``[0, e, i, j]`` = y_j - y_i, ``[1, e, i, j]`` = x_j - x_i, for NumPy's arctan2."""
    n_env, n = pose.shape[0], pose.shape[1]
    out = np.empty((2, n_env, n, n))
    for e in range(n_env):
        for i in range(n):
            for j in range(n):
                out[0, e, i, j] = pose[e, j, 1] - pose[e, i, 1]
                out[1, e, i, j] = pose[e, j, 0] - pose[e, i, 0]
    return out


def _kernel_array(a, dtype) -> np.ndarray:
    """``a`` as a C-contiguous, writeable array of ``dtype``: one numba type for each argument, so
    that each kernel compiles once (a read-only array would be another type)."""
    a = np.ascontiguousarray(a, dtype=dtype)
    return a if a.flags.writeable else a.copy()


def _batch(pose, pillars, pillar_mask) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The kernels' arguments: float64 poses and pillars and a bool mask (:func:`_kernel_array`), shapes checked."""
    pose, pillars = _kernel_array(pose, np.float64), _kernel_array(pillars, np.float64)
    mask = _kernel_array(pillar_mask, np.bool_)
    if pose.ndim != 3 or pose.shape[2] != 3:
        raise ValueError(f"pose: expected (E, R, 3), got {pose.shape}")
    if pillars.ndim != 3 or pillars.shape[::2] != (pose.shape[0], 3) or mask.shape != pillars.shape[:2]:
        raise ValueError(
            f"pillars {pillars.shape}, pillar_mask {mask.shape}: expected (E, P, 3) and (E, P), E = {len(pose)}"
        )
    return pose, pillars, mask


def sonar(
    pose: np.ndarray, pillars: np.ndarray, pillar_mask: np.ndarray, arena: ArenaParams, robot: RobotParams
) -> np.ndarray:
    """(E, R) true distance from each robot's front to the nearest thing in its sonar cone, m: ``Geometry.sonar``.

    Each robot casts ``Geometry.N_SONAR_RAYS`` rays of length body radius + sonar range from its
    centre, its own body ignored; nothing within range reads ``sonar_range_m``.
    """
    pose, pillars, mask = _batch(pose, pillars, pillar_mask)
    rad = robot.body_radius_m
    reach = rad + robot.sonar_range_m
    walls = _walls(arena.width_m, arena.height_m)
    return _sonar(pose, pillars, mask, walls, _WALL_R, _rays(robot.sonar_half_angle_deg), float(reach), float(rad))


def camera(
    pose: np.ndarray, pillars: np.ndarray, pillar_mask: np.ndarray, robot: RobotParams
) -> tuple[np.ndarray, np.ndarray]:
    """Which peers each robot sees and their bearings: ``Geometry.camera`` for E teams.

    Returns ``visible`` (E, R, R) bool and ``bearing`` (E, R, R) rad, counter-clockwise from the
    viewer's heading, 0 where not visible. For each pair i < j within range and in one of the two
    fields of view, the ray from i's centre to j's must meet j's body first (not a pillar or a
    third robot); its result holds for both directions.
    """
    pose, pillars, mask = _batch(pose, pillars, pillar_mask)
    offsets = _offsets(pose)
    direction = np.arctan2(offsets[0], offsets[1])  # NumPy's, as Geometry's (see the module docstring)
    reach = robot.camera_range_m + robot.body_radius_m
    half_fov = math.radians(robot.camera_half_fov_deg)
    return _camera(pose, pillars, mask, direction, half_fov, float(reach), float(robot.body_radius_m))
