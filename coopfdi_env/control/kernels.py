"""The team picture's step as a numba kernel (:class:`~coopfdi_env.control.team.TeamPicture`).

:func:`picture_update` is one control step of the picture, in place on its arrays: the same floating
point operations, in the same order, as the rules of :mod:`coopfdi_env.control.team` state them
(``math.degrees``, ``math.radians``, ``math.cos``, ``math.sin`` and ``%`` on floats behave in numba
as in Python: the C library's functions, and the result of ``%`` takes the divisor's sign). No
fastmath. ``NUMBA_DISABLE_JIT=1`` runs the same code as Python, with the same result bit for bit.
One compiled signature: the arrays C-contiguous, of the dtypes below.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

__all__ = ["picture_update"]

_F1 = types.Array(types.float64, 1, "C")
_F2 = types.Array(types.float64, 2, "C")
_F3 = types.Array(types.float64, 3, "C")
_I2 = types.Array(types.int64, 2, "C")
_B1 = types.Array(types.boolean, 1, "C")
_B2 = types.Array(types.boolean, 2, "C")
_F2_IN = types.Array(types.float64, 2, "C", readonly=True)  # accepts writeable C arrays too
_B1_IN = types.Array(types.boolean, 1, "C", readonly=True)


@njit(
    types.void(
        _F2_IN,  # rows
        _B1_IN,  # trusted
        _F2_IN,  # commands
        types.boolean,  # has_commands
        _F1,  # params
        types.int64,  # memory_steps
        types.int64,  # frozen_steps
        _F3,  # vec
        _B2,  # known
        _I2,  # age
        _F1,  # heading
        _B2,  # flags
        _F2,  # last
        _I2,  # repeats
        _F2,  # anchor
        _F2,  # model
    ),
    cache=True,
)
def picture_update(
    rows, trusted, commands, has_commands, params, memory_steps, frozen_steps,
    vec, known, age, heading, flags, last, repeats, anchor, model,
):  # fmt: skip
    """One step of the picture of ``n`` robots, in place.

    Inputs: ``rows`` (n, >= 5 + 3 (n - 1)) each robot's core observation row; ``trusted`` (n,) whose
    sonar the FDI layers trust; ``commands`` (n, 2) the wheel speeds commanded (right, left; rad/s),
    read when ``has_commands``; ``params`` (8,): wheel radius, axle length, dt, the motors' lag
    factor, the sonar's range, the contact distance, the encoders' tolerance, the jump threshold.

    State: ``vec`` (n, n, 2) the pair's vector, valid where ``known`` (n, n); ``age`` (n, n) its age
    in steps; ``heading`` (n,) each robot's heading, deg; ``flags`` (4, n) bool: the heading is
    set, the compass is ok, this step's reading is shared, ``last`` holds a reading;
    ``last`` (n, 2) the last (compass, sonar); ``repeats`` (n, 2) steps each of them repeated;
    ``anchor`` (n, 2) the reading before the latest run and the wheels' turn since; ``model`` (n, 2)
    each robot's wheel speeds by its commands.
    """
    n = vec.shape[0]
    r, axle, dt, lag = params[0], params[1], params[2], params[3]
    sonar_range_m, contact_m, tol, jump_deg = params[4], params[5], params[6], params[7]
    moves = np.zeros((n, 2))
    for i in range(n):
        compass, sonar = rows[i, 3], rows[i, 4]
        right, left = rows[i, 0], rows[i, 1]
        if has_commands:  # the commanded speeds through the motors' lag, unless an encoder disagrees
            w = lag * model[i, 0] + (1.0 - lag) * commands[i, 0]
            if abs(right - w) > tol:
                w = right
            model[i, 0] = w
            right = w
            w = lag * model[i, 1] + (1.0 - lag) * commands[i, 1]
            if abs(left - w) > tol:
                w = left
            model[i, 1] = w
            left = w
        turn = math.degrees(r * (right - left) / axle * dt)  # by the wheels, this step
        had = flags[3, i]  # a last reading
        before_compass, before_sonar = last[i, 0], last[i, 1]
        if had and compass == before_compass:
            repeats[i, 0] += 1
            anchor[i, 1] = anchor[i, 1] + turn
        else:
            repeats[i, 0] = 0
            if had:
                anchor[i, 0], anchor[i, 1] = before_compass, turn
            else:
                anchor[i, 0], anchor[i, 1] = compass, 0.0
        jump = (compass - before_compass - turn + 180.0) % 360.0 - 180.0 if had else 0.0
        flags[2, i] = repeats[i, 0] == 0 and abs(jump) <= jump_deg
        if had and sonar == before_sonar and 0.0 < sonar < sonar_range_m:
            repeats[i, 1] += 1
        else:
            repeats[i, 1] = 0
        last[i, 0], last[i, 1] = compass, sonar
        flags[3, i] = True
        was_ok = flags[1, i]
        ok = repeats[i, 0] < frozen_steps
        flags[1, i] = ok
        if ok or not flags[0, i]:
            h = compass
        elif was_ok:  # frozen from now on: from the reading before the repeats, by the wheels since
            h = (anchor[i, 0] + anchor[i, 1]) % 360.0
        else:  # the wheels' turn since the last step
            h = (heading[i] + turn) % 360.0
        heading[i] = h
        flags[0, i] = True
        v = r * (right + left) / 2.0 * dt
        if v > 0.0 and 0.0 <= sonar <= contact_m and trusted[i]:
            v = 0.0  # pushing what its sonar touches ahead: the wheels turn, the robot does not go
        a = math.radians(h)
        moves[i, 0] = v * math.cos(a)
        moves[i, 1] = v * math.sin(a)
    for i in range(n):  # odometry: every estimate moves with both robots, and ages
        for j in range(n):
            if i == j or not known[i, j]:
                continue
            age[i, j] += 1
            if age[i, j] > memory_steps:
                known[i, j] = False
                continue
            vec[i, j, 0] = vec[i, j, 0] + moves[j, 0] - moves[i, 0]
            vec[i, j, 1] = vec[i, j, 1] + moves[j, 1] - moves[i, 1]
    seen = np.zeros((n, n, 2))  # i's sighting of j
    sees = np.zeros((n, n), dtype=np.bool_)
    for i in range(n):
        h = heading[i]
        for k in range(n - 1):
            if rows[i, 5 + 3 * k] > 0.5:
                j = (i + 1 + k) % n
                a = math.radians(h + rows[i, 6 + 3 * k])
                d = rows[i, 7 + 3 * k]
                seen[i, j, 0] = d * math.cos(a)
                seen[i, j, 1] = d * math.sin(a)
                sees[i, j] = True
    ok = np.zeros(n, dtype=np.bool_)  # frames the others may take
    for i in range(n):
        ok[i] = flags[1, i] and flags[2, i]
    fresh = np.zeros((n, n, 2))  # (i, j): in i's frame
    new = np.zeros((n, n), dtype=np.bool_)
    for i in range(n):
        for j in range(n):
            if not sees[i, j]:
                continue
            sx, sy = seen[i, j, 0], seen[i, j, 1]
            shared = ok[i] and ok[j]  # both frames are the compass frame: sightings serve both
            if sees[j, i] and shared:
                sx, sy = (sx - seen[j, i, 0]) / 2.0, (sy - seen[j, i, 1]) / 2.0
            fresh[i, j, 0], fresh[i, j, 1] = sx, sy
            new[i, j] = True
            if shared and not sees[j, i]:
                fresh[j, i, 0], fresh[j, i, 1] = -sx, -sy
                new[j, i] = True
    for k in range(n):  # k sees i and j: the pair (i, j) through k, the first such k
        if not ok[k]:
            continue
        for i in range(n):
            if not sees[k, i] or not ok[i]:
                continue
            for j in range(n):
                if sees[k, j] and i != j and not new[i, j]:
                    fresh[i, j, 0] = seen[k, j, 0] - seen[k, i, 0]
                    fresh[i, j, 1] = seen[k, j, 1] - seen[k, i, 1]
                    new[i, j] = True
    for i in range(n):
        for j in range(n):
            if new[i, j]:
                vec[i, j, 0], vec[i, j, 1] = fresh[i, j, 0], fresh[i, j, 1]
                known[i, j] = True
                age[i, j] = 0
