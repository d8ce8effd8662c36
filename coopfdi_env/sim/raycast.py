"""The sonar, the camera and the free-pose test as closed forms over a batch of envs.

:class:`~coopfdi_env.sim.world.Geometry` casts each ray with chipmunk's
``cpSpaceSegmentQueryFirst``, one C call per ray and one env at a time. Here the same queries are
NumPy array programs over a leading env axis E, so that a batch of teams costs a fixed number of
array operations: poses ``(E, R, 3)`` (x_m, y_m, heading_rad), pillars ``(E, P, 3)`` (x_m, y_m,
radius_m) padded to a common P with a mask ``(E, P)`` (:func:`pillar_arrays`).

The results are bit-identical to ``Geometry``'s (``tests/sim/test_raycast.py`` pins them), so a
team of a batch (``coopfdi_env.sim.batched``) reads what the scalar env's team reads: each query
repeats chipmunk's floating-point formulas operation by operation, in doubles (pymunk's
``cpFloat``). The headings' sines and cosines and the camera's arc tangents are NumPy's, in
``Geometry`` too: one function on both sides, so they agree on any CPU, whichever kernels NumPy
dispatches to (on AVX-512 its kernels can differ from the C library's in the last bit; here they
equal Python's ``math``), as long as an element's result does not depend on its place in the
array, which the kinematic plant's ``integrate_pose`` assumes as well. A segment query of radius 0 first asks
whether the ray starts inside the shape, and then hits it at alpha 0; otherwise it hits

* a circle (a pillar, a robot) at the smaller root of the ray's quadratic, when that lies in
  [0, 1] (``CircleSegmentQuery``);
* a wall, a segment of radius t/2 whose inner face is the arena's edge, where the ray crosses the
  face's plane, when the ray's line passes between the face's ends; else at the first of its two
  rounded end caps, as circles (``cpSegmentShapeSegmentQuery``). The caps lie outside the arena,
  so a ray from inside meets one only where its line passes within a rounding error of a corner:
  there the test against the face's ends can fail in rounding, and a cap, met almost tangentially,
  answers instead of the face, up to ~1e-12 m further. Such a ray can make the reading: a robot
  along a wall whose outermost ray grazes the far corner has that ray as its nearest.

``cpSpaceSegmentQueryFirst`` keeps the smallest alpha below 1. Its bounding-box tree could only
change that where two shapes are hit at the same alpha to within a rounding error; for such ties
the camera keeps chipmunk's order (the pillars, static, before the robots) and counts a tie
between two robots as hidden.

The walls take a reduced form of chipmunk's query (:func:`_wall_roots`): from a start inside the
arena, the face a ray leaves by is the first plane it crosses, and every other wall (plane or
caps) is met later, unless the ray's line passes a corner within a rounding error; across each
axis only the wall ahead of the ray can be met. The rays of a start within ``_MARGIN_M`` of a
face or beyond it, or whose line passes that close to the corner ahead of it (the one it moves
towards across both axes; it moves away from the others), take chipmunk's full query
(:func:`_wall_alpha_exact`). The camera needs no walls: a line of sight
between two centres inside the arena cannot meet them.

The sonar solves the quadratic only for the (circle, robot) pairs that a ray of the cone could
meet (:func:`_may_meet`: within reach, a ray line that can pass within the circle's radius of
its centre, the centre not behind the start; with ``_MARGIN_M`` to spare). The others cannot be
hit, so dropping them changes no reading; with a 7.5 deg cone most pairs are dropped.

The large intermediate arrays are computed in place, in work arrays kept from call to call: at
E = 256 fresh arrays cost more in page faults than in arithmetic. So two threads must not query
at once.
"""

import math

import numpy as np

from .config import ArenaParams, RobotParams
from .world import WALL_THICKNESS_M, Geometry, Layout

_DBL_MIN = 2.2250738585072014e-308  # chipmunk's CPFLOAT_MIN, added to the length in cpvnormalize
_MARGIN_M = 1e-9  # the reduced wall query needs ~1e-14 m of clearance; its tests (d_offset, cross) err by as much


class _Walls:
    """The four walls of a ``width x height`` arena as ``build_space`` makes them and chipmunk caches them.

    ``a``, ``b`` (2, 4, 1, 1) are the segments' ends (their static body's transform is the
    identity), ``n`` (2, 4, 1, 1) their normals ``cpvrperp(cpvnormalize(b - a))``, ``r`` their
    radius. Each is axis-aligned: one component of its normal is an exact zero, so the terms it
    multiplies in chipmunk's dot products are signed zeros that leave the other term unchanged.
    So wall (k, m), the m-th wall across axis k, has the plane ``x[k] = level[k, m]`` and the
    normal component ``normal[k, m]`` ((2, 2, 1) each), m = 0 the wall of positive normal (the
    right one, the top one: the wall a ray meets across axis k when it moves towards +x[k]).
    ``far`` (2, 1, 1) is the arena's far corner (width, height); the near one is the origin.
    """

    def __init__(self, width: float, height: float):
        w, h, t = width, height, WALL_THICKNESS_M
        corners = [(0, 0), (w, 0), (w, h), (0, h)]
        a, b, n = [], [], []
        for (ax, ay), (bx, by) in zip(corners, corners[1:] + corners[:1]):
            length = math.hypot(bx - ax, by - ay)  # build_space's arithmetic, then cpSegmentShapeInit's
            nx, ny = (by - ay) / length * t / 2, -(bx - ax) / length * t / 2
            a.append((float(ax + nx), float(ay + ny)))
            b.append((float(bx + nx), float(by + ny)))
            vx, vy = b[-1][0] - a[-1][0], b[-1][1] - a[-1][1]
            inv = 1.0 / (math.sqrt(vx * vx + vy * vy) + _DBL_MIN)
            n.append((vy * inv, -(vx * inv)))
        self.a, self.b, self.n = (np.array(v).T[:, :, None, None] for v in (a, b, n))
        self.r = t / 2
        # [[right, left], [top, bottom]]: per axis, the wall of positive normal first
        across = [sorted((m for m in range(4) if n[m][k] != 0.0), key=lambda m: -n[m][k]) for k in (0, 1)]
        self.level = np.array([[a[m][k] for m in across[k]] for k in (0, 1)])[..., None]
        self.normal = np.array([[n[m][k] for m in across[k]] for k in (0, 1)])[..., None]
        assert (self.normal[:, 0] > 0.0).all() and (self.normal[:, 1] < 0.0).all()
        self.far = np.array([float(w), float(h)])[:, None, None]


_WALLS: dict[tuple[float, float], _Walls] = {}
_WORK: dict[str, np.ndarray] = {}
_RAYS: dict[float, tuple[np.ndarray, np.ndarray]] = {}
_SELF: dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
_PAIRS: dict[tuple[int, int, int], tuple[np.ndarray, ...]] = {}


def _work(name: str, shape: tuple[int, ...]) -> np.ndarray:
    """The work array ``name``, kept from call to call while its shape holds (see the module docstring)."""
    if name not in _WORK or _WORK[name].shape != shape:
        _WORK[name] = np.empty(shape)
    return _WORK[name]


def _walls(arena: ArenaParams) -> _Walls:
    key = (arena.width_m, arena.height_m)
    if key not in _WALLS:
        _WALLS[key] = _Walls(*key)
    return _WALLS[key]


def _rays(robot: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    """The sonar rays' angles from the heading, as ``Geometry`` has them: cos (K, 1), and sin
    (2, K, 1) signed as the angle-sum rule uses it (-sin for x, +sin for y)."""
    key = robot.sonar_half_angle_deg
    if key not in _RAYS:
        half = math.radians(key)
        angles = np.linspace(-half, half, Geometry.N_SONAR_RAYS).tolist()
        cos, sin = np.array([math.cos(v) for v in angles]), np.array([math.sin(v) for v in angles])
        _RAYS[key] = cos[:, None], np.stack([-sin, sin])[:, :, None]
    return _RAYS[key]


def _own(p: int, n: int, n_env: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(row, column) in a circle table (:func:`_circle_table`) of each start's own body, and the
    start's env, for the E n starts (robot-major within an env)."""
    key = (p, n, n_env)
    if key not in _SELF:
        starts = np.arange(n_env * n)
        _SELF[key] = p + starts % n, starts, starts // n
    return _SELF[key]


def _pairs(p: int, n: int, n_env: int) -> tuple[np.ndarray, ...]:
    """The camera's pairs i < j in ``Geometry.camera``'s order, for its E M rays (pair-major within
    an env): the rows of i and j in ``pose.reshape(-1, 3)``, the rows of i and of j in a circle
    table (:func:`_circle_table`), each ray's env, the mask (P + n, E M) of the circles that are
    neither, and the (viewer, seen) entries (2 M,) of ``visible`` that the rays fill, i -> j then
    j -> i."""
    key = (p, n, n_env)
    if key not in _PAIRS:
        i, j = np.triu_indices(n, 1)
        env, cols = np.repeat(np.arange(n_env), len(i)), np.arange(n_env * len(i))
        rows_i, rows_j = p + np.tile(i, n_env), p + np.tile(j, n_env)
        others = np.ones((p + n, len(cols)), dtype=bool)
        others[rows_i, cols] = others[rows_j, cols] = False
        entries = np.concatenate([i, j]), np.concatenate([j, i])
        _PAIRS[key] = env * n + rows_i - p, env * n + rows_j - p, rows_i, rows_j, env, others, entries
    return _PAIRS[key]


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


def _circle_table(
    pose: np.ndarray, pillars: np.ndarray, pillar_mask: np.ndarray, robot: RobotParams, env: np.ndarray, out: np.ndarray
) -> np.ndarray:
    """Fills ``out`` (3, P + R, C): x, y and radius of the pillars then the robots of env ``env[c]``
    for each column c. A masked pillar's radius is NaN, which makes its roots and its inside test
    NaN, so false: it is never hit."""
    p = pillars.shape[1]
    out[:, :p] = pillars.take(env, axis=0).T  # take: much faster than indexing with env here
    np.copyto(out[2, :p], np.nan, where=~pillar_mask.take(env, axis=0).T)
    out[:2, p:] = pose[..., :2].take(env, axis=0).T
    out[2, p:] = robot.body_radius_m
    return out


def _circle_roots(
    start: np.ndarray, end: np.ndarray, table: np.ndarray, out: np.ndarray, work: np.ndarray
) -> np.ndarray:
    """``CircleSegmentQuery`` for the rays from ``start`` (2, 1, N) to ``end`` (2, K, N) and the
    circles ``table`` (3, S, N): writes minus the roots into ``out`` (S, K, N) (``work`` (2, 2, S,
    K, N) is scratch) and returns |start - centre|^2 (S, 1, N).

    Minus the root, u = (qb + sqrt(det)) / qa, is exactly -alpha (chipmunk's alpha is
    (-qb - sqrt(det)) / qa): a hit where -1 <= u <= 0; NaN where the ray's line misses.
    """
    centre, r = table[:2, :, None], table[2, :, None]
    da = start[:, None] - centre
    sq = da * da
    aa = sq[0] + sq[1]  # cpvdot(da, da): x * x + y * y
    db = np.subtract(end[:, None], centre, out=work[0])
    sq = np.multiply(da, db, out=work[1])
    ab = np.add(sq[0], sq[1], out=out)
    db *= db
    bb = np.add(db[0], db[1], out=sq[0])
    qa = np.subtract(aa, np.add(ab, ab, out=sq[1]), out=sq[1])  # 2.0 * ab is ab + ab exactly
    qa += bb
    qb = np.subtract(ab, aa, out=ab)
    det = np.multiply(qb, qb, out=db[0])
    det -= np.multiply(qa, aa - r * r, out=db[1])
    np.sqrt(det, out=det)
    np.divide(np.add(det, qb, out=det), qa, out=out)
    return aa


def _wall_roots(start: np.ndarray, delta: np.ndarray, walls: _Walls, out: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Minus the alphas (2, K, N) into ``out`` of the wall each ray moves towards across each axis,
    for the rays ``delta`` (2, K, N) from starts (2, N) inside the arena; returns d_offset (2, 2, N)
    of all four walls, and ``ahead`` (2, K, N), where the ray moves towards +x[k].

    ``cpSegmentShapeSegmentQuery`` with d > 0 (so flipped_n = -n and d_offset = d - r): the plane's
    crossing t = ad / (ad - bd), ad = -d_offset, bd = delta . n - d_offset, where ad bd < 0, i.e.
    bd > 0. Here -t = d_offset / (ad - bd): in (-1, 0) where bd > 0, <= -1 where the ray stops short
    of the plane, > 0 (or +inf) where it moves away from it: the wall behind a ray across an axis
    (the one whose normal component has the other sign than ``delta[k]``, either where it is 0) is
    never its hit, so only the wall ahead is solved.
    """
    d_offset = (walls.level - start[:, None]) * walls.normal - walls.r
    ahead = delta > 0.0
    d = np.where(ahead, d_offset[:, 0, None], d_offset[:, 1, None])
    bd = np.multiply(delta, np.where(ahead, walls.normal[:, 0, None], walls.normal[:, 1, None]), out=out)
    bd -= d
    np.divide(d, np.subtract(-d, bd, out=bd), out=out)
    return d_offset, ahead


def _near_corner(
    start: np.ndarray, delta: np.ndarray, ahead: np.ndarray, walls: _Walls, tol: float, work: np.ndarray
) -> np.ndarray:
    """(N,): whether a ray from ``start`` (2, N) along ``delta`` (2, K, N) has its line within
    tol / |delta| of the corner ahead of it: |cross(delta, corner - start)| <= tol (``work`` (2, K, N)).

    The corner ahead is the one the ray moves towards across both axes (``ahead``, from
    :func:`_wall_roots`). From a start more than ``_MARGIN_M`` inside the arena, a ray moves away
    from the other three across at least one axis, so neither its crossings of the walls ahead
    nor its points come near them: their ends cannot make chipmunk's face test round the other way.
    """
    rel = np.where(ahead, walls.far - start[:, None], -start[:, None])  # (2, K, N): corner - start
    cross = np.multiply(delta[0], rel[1], out=work[0])
    cross -= np.multiply(delta[1], rel[0], out=work[1])
    return np.logical_or.reduce(np.abs(cross, out=cross) <= tol, axis=0)


def _wall_alpha_exact(start: np.ndarray, end: np.ndarray, walls: _Walls) -> np.ndarray:
    """The walls' first alpha (K, N) by chipmunk's full query, for rays from ``start`` (2, 1, N) to ``end`` (2, K, N).

    The point query at the start (``cpSegmentShapePointQuery``: alpha 0 within the segment's
    radius), then ``cpSegmentShapeSegmentQuery``: the face where the line passes between its ends,
    else the end caps (``CircleSegmentQuery``).
    """
    a, b, n, r = walls.a, walls.b, walls.n, walls.r
    s, e = start[:, None], end[:, None]  # (2, 1, 1, N), (2, 1, K, N)
    d = (a[0] - s[0]) * n[0] + (a[1] - s[1]) * n[1]  # (4, 1, N)
    offset = np.where(d > 0.0, -n, n) * r - s
    seg_a, seg_b = a + offset, b + offset
    delta = e - s
    between = (delta[0] * seg_a[1] - delta[1] * seg_a[0]) * (delta[0] * seg_b[1] - delta[1] * seg_b[0]) <= 0.0
    ad = -(d + np.where(d > 0.0, -r, r))
    bd = (delta[0] * n[0] + delta[1] * n[1]) + ad
    face = np.where(ad * bd < 0.0, ad / (ad - bd), np.inf)
    caps = np.full((3, 8, end.shape[-1]), r)
    caps[:2] = np.concatenate([a[..., 0], b[..., 0]], axis=1)
    u = np.empty((8,) + end.shape[1:])
    with np.errstate(invalid="ignore"):
        _circle_roots(start, end, caps, u, np.empty((2, 2) + u.shape))
    u = np.where((u <= 0.0) & (u >= -1.0), u, -np.inf)
    alpha = np.where(between, face, -np.maximum(u[:4], u[4:]))
    # the point query: the distance from the start to the segment (cpClosetPointOnSegment)
    ab = a - b
    f = (ab[0] * (s[0] - b[0]) + ab[1] * (s[1] - b[1])) / (ab[0] * ab[0] + ab[1] * ab[1])
    gap = s - (b + ab * np.maximum(0.0, np.minimum(f, 1.0)))
    alpha = np.where(np.sqrt(gap[0] * gap[0] + gap[1] * gap[1]) - r <= 0.0, 0.0, alpha)
    return np.minimum.reduce(alpha, axis=0, initial=1.0)


def _cone(robot: RobotParams) -> tuple[float, float]:
    """cos and sin of the sonar cone's half angle, as ``math`` gives them."""
    half = math.radians(robot.sonar_half_angle_deg)
    return math.cos(half), math.sin(half)


def _may_meet(
    da: np.ndarray, dist: np.ndarray, r: np.ndarray, heading: np.ndarray, reach: float, cone: tuple[float, float]
) -> np.ndarray:
    """(S, N) bool: whether a ray of the cone could meet circle (S) from start (N): False only where
    none can, with ``_MARGIN_M`` to spare for rounding.

    ``da`` (2, S, N) is start - centre, ``dist`` its length, ``r`` (S, N) the radii (NaN: never
    hit, so False), ``heading`` (2, N) the unit heading, ``cone`` the cos and sin of its half
    angle. With ``along`` and ``lat`` the centre's offsets along and across the heading, a ray at
    angle |a| <= half of length ``reach`` meets the circle only if (1) dist <= reach + r; (2) its
    line passes within r of the centre, a distance of at least cos(half) |lat| - sin(half) dist;
    (3) the centre lies no more than r behind the start along the ray, an offset of at most
    cos(half) along + sin(half) dist where along < 0 (and where along >= 0 the bound holds anyway).
    """
    cos_h, sin_h = cone
    along = -(da[0] * heading[0] + da[1] * heading[1])
    lat = np.abs(da[0] * heading[1] - da[1] * heading[0])
    slack = sin_h * dist
    lim = r + _MARGIN_M
    return (dist <= reach + lim) & (cos_h * lat - slack <= lim) & (cos_h * along + slack >= -lim)


def sonar(
    pose: np.ndarray, pillars: np.ndarray, pillar_mask: np.ndarray, arena: ArenaParams, robot: RobotParams
) -> np.ndarray:
    """(E, R) true distance from each robot's front to the nearest thing in its sonar cone, m: ``Geometry.sonar``.

    Each robot casts ``Geometry.N_SONAR_RAYS`` rays of length body radius + sonar range from its
    centre, its own body ignored; nothing within range reads ``sonar_range_m``.
    """
    pose, pillars = np.asarray(pose, dtype=np.float64), np.asarray(pillars, dtype=np.float64)
    n_env, n = pose.shape[:2]
    rad = robot.body_radius_m
    reach = rad + robot.sonar_range_m
    walls = _walls(arena)
    cos, sin = _rays(robot)
    flat = pose.reshape(-1, 3)
    unit = np.empty((2, flat.shape[0]))  # (2, N): the headings' cos and sin
    np.cos(flat[:, 2], out=unit[0])
    np.sin(flat[:, 2], out=unit[1])
    cs = reach * unit[:, None]  # (2, 1, N)
    start = flat[:, :2].T[:, None]  # (2, 1, N)
    end = (start + cs * cos) + cs[::-1] * sin  # (2, K, N): x + c ca - s sa, y + s ca + c sa
    delta = end - start
    start2 = start[:, 0]  # (2, N)
    s, n_rays = pillars.shape[1] + n, end.shape[1]
    own = _own(pillars.shape[1], n, n_env)
    table = _circle_table(pose, pillars, pillar_mask, robot, own[2], _work("sonar circles", (3, s, n_env * n)))
    table[2][own[:2]] = np.nan  # its own body
    with np.errstate(invalid="ignore", divide="ignore"):
        da = start - table[:2]  # (2, S, N): _circle_roots' da, so aa is its |start - centre|^2 too
        aa = da[0] * da[0] + da[1] * da[1]
        dist = np.sqrt(aa)
        inside = np.logical_or.reduce(dist - table[2] <= 0.0, axis=0)
        # only the circles a ray of the cone could meet are cast (most lie outside the narrow cone)
        hits = _may_meet(da, dist, table[2], unit, reach, _cone(robot))
        ci, ni = np.nonzero(hits)
        u = _work("sonar walls", delta.shape)  # minus the alphas of the walls ahead
        d_offset, ahead = _wall_roots(start2, delta, walls, u)
        circles = np.full(start2.shape[1], -1.0)  # per start, minus the nearest circle's alpha (-1: none)
        if ci.size:
            roots = np.empty((1, n_rays, ci.size))
            cells = table.reshape(3, -1).take(ci * table.shape[2] + ni, axis=1)[:, None]  # table[:, ci, ni]
            _circle_roots(start.take(ni, axis=2), end.take(ni, axis=2), cells, roots, np.empty((2, 2) + roots.shape))
            np.copyto(roots, -1.0, where=roots > 0.0)  # roots behind the start (NaN, a miss, is ignored by fmax)
            np.fmax.at(circles, ni, np.fmax.reduce(roots[0], axis=0))
    rough = np.logical_or.reduce(d_offset <= _MARGIN_M, axis=(0, 1)) | _near_corner(
        start2, delta, ahead, walls, _MARGIN_M * reach, _work("sonar corners", delta.shape)
    )
    if rough.any():  # a start near a face or beyond it, a ray line near the corner ahead
        cols = np.flatnonzero(rough)
        u[1][:, cols] = -1.0
        u[0][:, cols] = -_wall_alpha_exact(start[..., cols], end[..., cols], walls)
    np.copyto(u, -1.0, where=u > 0.0)  # +inf: a ray parallel to the walls across an axis
    best = np.where(inside, 0.0, -np.fmax(np.fmax.reduce(u, axis=(0, 1), initial=-1.0), circles))
    return np.maximum(best * reach - rad, 0.0).reshape(n_env, n)


def camera(
    pose: np.ndarray, pillars: np.ndarray, pillar_mask: np.ndarray, robot: RobotParams
) -> tuple[np.ndarray, np.ndarray]:
    """Which peers each robot sees and their bearings: ``Geometry.camera`` for E teams.

    Returns ``visible`` (E, R, R) bool and ``bearing`` (E, R, R) rad, counter-clockwise from the
    viewer's heading, 0 where not visible. For each pair i < j within range and in one of the two
    fields of view, the ray from i's centre to j's must meet j's body first (not a pillar or a
    third robot); its result holds for both directions.
    """
    pose, pillars = np.asarray(pose, dtype=np.float64), np.asarray(pillars, dtype=np.float64)
    n_env, n = pose.shape[:2]
    visible = np.zeros((n_env, n, n), dtype=bool)
    bearing = np.zeros((n_env, n, n))
    if n < 2:
        return visible, bearing
    first, second, own, peer, ray_env, others, entries = _pairs(pillars.shape[1], n, n_env)
    reach = robot.camera_range_m + robot.body_radius_m
    flat = pose.reshape(-1, 3)
    a, b = flat.take(first, axis=0), flat.take(second, axis=0)  # (E M, 3): i's pose, j's (take: faster than [])
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    direction = np.arctan2(dy, dx)
    # b_ij = (direction - phi_i + pi) % 2 pi - pi and b_ji = (direction - phi_j) % 2 pi - pi, stacked
    bearings = np.concatenate([direction - a[:, 2] + math.pi, direction - b[:, 2]]) % (2 * math.pi) - math.pi
    sees = (np.abs(bearings) <= math.radians(robot.camera_half_fov_deg)).reshape(2, -1)
    cast = (dx * dx + dy * dy <= reach * reach) & (sees[0] | sees[1])
    rays = np.flatnonzero(cast)  # only these pairs' lines of sight are cast
    if rays.size:
        s, k = pillars.shape[1] + n, np.arange(rays.size)
        table = _circle_table(pose, pillars, pillar_mask, robot, ray_env[rays], np.empty((3, s, rays.size)))
        table[2, own[rays], k] = np.nan  # i's own body
        u = np.empty((s, 1, rays.size))
        with np.errstate(invalid="ignore", divide="ignore"):
            ends = (a.take(rays, axis=0)[:, :2].T[:, None], b.take(rays, axis=0)[:, :2].T[:, None])
            aa = _circle_roots(*ends, table, u, np.empty((2, 2) + u.shape))
            u, inside = u[:, 0], np.sqrt(aa[:, 0]) - table[2] <= 0.0  # (S, C)
        j = peer[rays]
        u_j = np.where(inside[j, k], 0.0, u[j, k])  # minus j's alpha
        others = others[:, rays]
        nearest = np.maximum.reduce(u, axis=0, where=(u <= 0.0) & others, initial=-1.0)
        cast[rays] = (u_j <= 0.0) & (u_j > nearest) & ~np.logical_or.reduce(inside & others, axis=0)
        seen = (sees & cast).reshape(2, n_env, -1).transpose(1, 0, 2).reshape(n_env, -1)  # (E, 2 M)
        visible[:, entries[0], entries[1]] = seen
        bearing[:, entries[0], entries[1]] = np.where(
            seen, bearings.reshape(2, n_env, -1).transpose(1, 0, 2).reshape(n_env, -1), 0.0
        )
    return visible, bearing
