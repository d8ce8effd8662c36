"""The sonar and the camera as compiled loops over a batch of envs, chipmunk's queries bit for bit.

:class:`~coopfdi_env.sim.world.Geometry` casts each ray with chipmunk's
``cpSpaceSegmentQueryFirst``, one C call per ray and one env at a time. Here the same queries are
numba kernels over a leading env axis E: poses ``(E, R, 3)`` (x_m, y_m, heading_rad), pillars
``(E, P, 3)`` (x_m, y_m, radius_m) padded to a common P with a mask ``(E, P)``
(:func:`pillar_arrays`). Each kernel loops over the envs, robots, rays and shapes and runs
chipmunk's full query for each ray and shape: the four walls as segments of radius t/2, the
unmasked pillars and the other robots as circles (the sonar leaves out the shapes that no ray of
a robot's cone can meet, below).

The results are bit-identical to ``Geometry``'s (``tests/sim/test_raycast.py`` pins them), so
every team of a ``BatchSim`` (``coopfdi_env.sim.batched``), with either plant, reads what
chipmunk's queries on its space would give: each query repeats chipmunk's floating-point formulas
operation by operation, in doubles (pymunk's ``cpFloat``), in chipmunk's order. The kernels are
compiled without fastmath, so LLVM neither reorders nor fuses (FMA) their operations;
``NUMBA_DISABLE_JIT=1`` runs the same code as Python, with the same numbers (pinned too).
``cpShapeSegmentQuery`` with radius 0 first asks whether the ray starts inside the shape (its
point query: the distance from the start to the shape, minus its radius, is <= 0), and then hits
it at alpha 0; otherwise it hits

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
any shape reads 0, as each of its rays would hit that shape at alpha 0. Then it casts each ray at
the shapes that a ray of the cone may meet, and leaves out (with no change to any alpha below 1):

* a wall whose face the start lies more than ``_MARGIN_M`` inside (chipmunk's d > 0 and
  d_offset = d - t/2 > ``_MARGIN_M``), when the heading turns away from the wall by more than the
  cone's half angle (the heading's dot product with the wall's normal below -sin(half), with
  ``_MARGIN_COS`` to spare), so that every ray moves away from it (cpvdot(delta, n) < 0). Then the
  face is never hit, exactly: ad = -d_offset and bd = cpvdot(delta, n) - d_offset are both
  negative, so ad bd < 0 fails. Its end caps, and the whole wall, lie beyond the face's plane,
  more than ``_MARGIN_M`` from every point of the ray: for them ``CircleSegmentQuery``'s
  discriminant is negative, or both roots lie behind the start, by far more than its rounding
  errors. And its point query's distance exceeds its radius by as much, so it is not asked.
* a circle that no ray of the cone comes within ``_MARGIN_M`` of (:func:`_may_meet`: too far, its
  centre too far off the cone's rays' lines, or behind the start): its discriminant is negative,
  or its root lies outside [0, 1], by far more than the rounding errors (a ray near a tangent has
  the worst-conditioned root, off by about sqrt(eps) ~ 1e-8 of the ray's length, against the
  margin's 3e-5).

``tests/sim/test_raycast_kernels.py`` runs rays along the walls, about the first bound;
``tests/sim/test_raycast.py``'s cone-edge and range-edge cases put peers about the second.

``cpSpaceSegmentQueryFirst`` keeps the smallest alpha below 1. Its bounding-box tree could only
change that where two shapes are hit at the same alpha to within a rounding error; for such ties
the camera keeps chipmunk's order (the pillars, static, before the robots) and counts a tie
between two robots as hidden. The camera needs no walls: a line of sight between two centres
inside the arena cannot meet them.

The trigonometry. The kernels take the headings' sines and cosines from ``math.sin`` and
``math.cos``: the C library's (compiled, numba calls the process's libm, as Python's ``math``
does). ``Geometry`` takes NumPy's (``np.sin``, ``np.cos``). The readings are bit-identical to
``Geometry``'s only where the two are equal (they are on the machine of docs/batched.md, which
gives the check): on a CPU whose NumPy SIMD kernels for float64 sin or cos
differ from the C library's in the last bit, a ray's end would differ from ``Geometry``'s by an
ulp, a reading could differ in its last bits, and ``tests/sim/test_raycast.py`` would fail there
(the cure then: NumPy's sines and cosines in the Python wrapper, passed to the kernel, as the arc
tangents are). The camera's arc tangents are NumPy's on both sides, for that reason: NumPy's
float64 arctan2 may differ from the C library's ``atan2`` in the last bit (it does on that
machine: docs/batched.md), so :func:`camera` computes the directions with ``np.arctan2`` between
two kernels. That relies on NumPy's result for an element not depending on its place in the
array (alone, in a long array at any offset, or in a strided view).

The kernels divide as C does (numba's NumPy error model): a division by zero gives an infinity or
NaN, as in chipmunk, not an exception (a line of sight of length 0, between two robots at one
point, hits no pillar). They keep no state between calls: the module holds only read-only tables
computed once (the walls of an arena, the sonar's ray angles), so threads may query at once, and
the kernels release the GIL while they run. They compile at their first call, into numba's cache
(``cache=True``), so a process that casts no ray compiles none of them;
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
_MARGIN_M = 1e-4  # the sonar leaves out a shape that no ray of the cone comes within this of
_MARGIN_COS = 1e-6  # nor a wall that the cone's heading turns away from by this much more than the half angle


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
def _inside_wall(px, py, walls, w, r):
    """``cpSegmentShapePointQuery``'s distance <= 0: the point p within r of the segment ``walls[w]``
    (:func:`_walls`); the closest point by ``cpClosetPointOnSegment``. (The walls and an index, not a
    row: a view would cost a reference count in the loops.)"""
    ax, ay, bx, by = walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3]
    dx, dy = ax - bx, ay - by
    f = (dx * (px - bx) + dy * (py - by)) / (dx * dx + dy * dy)
    f = f if f < 1.0 else 1.0  # cpfclamp01: cpfmax(0, cpfmin(f, 1))
    f = 0.0 if 0.0 > f else f
    gx, gy = px - (bx + dx * f), py - (by + dy * f)
    return math.sqrt(gx * gx + gy * gy) - r <= 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def _wall_segment(sx, sy, ex, ey, walls, w, r):
    """``cpSegmentShapeSegmentQuery``: alpha of the ray from s to e on the segment ``walls[w]`` of
    radius r, or inf."""
    ax, ay, bx, by, nx, ny = walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3], walls[w, 4], walls[w, 5]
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
def _may_meet(dax, day, dist, r, cos_p, sin_p, reach, cos_h, sin_h):
    """Whether a ray of the sonar cone could come within ``_MARGIN_M`` of the circle of radius r whose
    centre is at (-dax, -day) from the start, ``dist`` away; (cos_p, sin_p) is the heading, (cos_h,
    sin_h) the cone's half angle, ``reach`` the rays' length. With ``along`` and ``lat`` the centre's
    offsets along and across the heading, a ray at angle |a| <= half comes within r of the centre
    only if (1) dist <= reach + r; (2) its line passes within r of the centre, a distance of at
    least cos(half) lat - sin(half) dist; (3) the centre lies no more than r behind the start along
    the ray, an offset of at most cos(half) along + sin(half) dist where along < 0 (where along >= 0
    the bound holds anyway)."""
    along = -(dax * cos_p + day * sin_p)
    lat = abs(dax * sin_p - day * cos_p)
    slack = sin_h * dist
    lim = r + _MARGIN_M
    return dist <= reach + lim and cos_h * lat - slack <= lim and cos_h * along + slack >= -lim


@njit(cache=True, nogil=True, error_model="numpy")
def _sonar(pose, pillars, mask, walls, wall_r, rays, reach, rad, cos_h, sin_h):
    """(E, R) sonar readings: ``Geometry.sonar`` for each env (see :func:`sonar`), each robot's rays
    cast at the shapes that its cone may meet (see the module docstring)."""
    n_env, n, n_pillars = pose.shape[0], pose.shape[1], pillars.shape[1]
    out = np.empty((n_env, n))
    near_walls = np.empty(4, dtype=np.int64)  # a robot's walls that a ray of its cone may meet
    circles = np.empty((n_pillars + n, 3))  # its circles (x, y, r) that a ray may meet
    for e in range(n_env):
        for i in range(n):
            x, y = pose[e, i, 0], pose[e, i, 1]
            cos_p, sin_p = math.cos(pose[e, i, 2]), math.sin(pose[e, i, 2])
            inside = False  # the point queries, the same for every ray
            n_walls = 0
            for w in range(4):
                d = (walls[w, 0] - x) * walls[w, 4] + (walls[w, 1] - y) * walls[w, 5]  # chipmunk's d
                ahead = True
                if d > 0.0 and d - wall_r > _MARGIN_M:  # the start this far inside the face: not in the wall
                    ahead = cos_p * walls[w, 4] + sin_p * walls[w, 5] >= -sin_h - _MARGIN_COS
                elif _inside_wall(x, y, walls, w, wall_r):
                    inside = True
                if ahead:
                    near_walls[n_walls] = w
                    n_walls += 1
            n_circles = 0
            for q in range(n_pillars + n):
                if q < n_pillars:
                    if not mask[e, q]:
                        continue
                    cx, cy, r = pillars[e, q, 0], pillars[e, q, 1], pillars[e, q, 2]
                else:
                    if q - n_pillars == i:
                        continue  # its own body
                    cx, cy, r = pose[e, q - n_pillars, 0], pose[e, q - n_pillars, 1], rad
                dax, day = x - cx, y - cy
                dist = math.sqrt(dax * dax + day * day)  # cpCircleShapePointQuery's
                if dist - r <= 0.0:
                    inside = True
                elif _may_meet(dax, day, dist, r, cos_p, sin_p, reach, cos_h, sin_h):
                    circles[n_circles, 0], circles[n_circles, 1], circles[n_circles, 2] = cx, cy, r
                    n_circles += 1
            best = 1.0
            if inside:
                best = 0.0
            else:
                c, s = reach * cos_p, reach * sin_p
                for k in range(rays.shape[0]):
                    ca, sa = rays[k, 0], rays[k, 1]
                    ex, ey = x + c * ca - s * sa, y + s * ca + c * sa  # the ray at phi + a, by the angle-sum rule
                    for q in range(n_walls):
                        alpha = _wall_segment(x, y, ex, ey, walls, near_walls[q], wall_r)
                        if alpha < best:
                            best = alpha
                    for q in range(n_circles):
                        alpha = _circle_segment(x, y, ex, ey, circles[q, 0], circles[q, 1], circles[q, 2])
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
    half = math.radians(robot.sonar_half_angle_deg)
    rays = _rays(robot.sonar_half_angle_deg)
    return _sonar(pose, pillars, mask, walls, _WALL_R, rays, float(reach), float(rad), math.cos(half), math.sin(half))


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
