"""The simulation core's compiled kernels: the kinematic plant's step and the sensor model (numba).

These loops are the only implementation of what they compute; :mod:`coopfdi_env.sim.arrays`
calls them with its parameters unpacked (``kinematic_step``, ``SensorModel.read``), for a batch of
E teams of R robots (E = 1 for one team). Each team's numbers depend only on its own inputs, so
team k computes the same whatever E is.

Arithmetic. Every reading and every pose is computed with the operations of the model's equations
in a fixed order, in doubles, without fastmath: the compiler may not reorder, fuse or vectorise a
sum. Sines and cosines are the C library's (numba's ``math``), as Python's ``math`` gives them, so a
result does not depend on which SIMD kernels NumPy picks for the CPU. ``NUMBA_DISABLE_JIT=1`` runs
the same code as Python, with the same numbers.

Compilation. ``cache=True``: the first call in a fresh environment compiles each kernel for its
argument types and stores the machine code beside this file (``__pycache__``); later processes
load it. Fault kinds reach the sensor kernel as a table argument (``effects``), not as globals
frozen at compile time, so a change to the fault list cannot leave a stale cached kernel.

Fault table. A robot has S slots (``faults.MAX_FAULTS_PER_ROBOT``), so the table's arrays are
(E, R, S): ``code`` (-1 an empty slot), ``onset``, ``magnitude``, ``profile`` (0 abrupt, 1 incipient,
2 intermittent: ``faults.PROFILES``), ``ramp``, ``on``, ``off`` (NaN where they do not apply). A
fault acts at its :func:`level`; an abrupt fault's level is 1 from its onset, and it is applied
with the paper's arithmetic unchanged (an offset adds its magnitude, a slip transmits it).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["level", "levels", "actuators", "kinematic", "sensors", "EFFECT_NONE", "EFFECTS", "ACTUATION"]

EFFECT_NONE = 0
EFFECTS = {  # a sensor fault's effect in the sensor kernel, by fault name (the others: EFFECT_NONE)
    "right_encoder_zero": 1,
    "left_encoder_zero": 2,
    "sonar_offset": 3,
    "sonar_stuck": 4,
    "compass_offset": 5,
    "compass_stuck": 6,
}

ACTUATION = {  # an actuator fault's wheels in the actuator kernel: (right, left), 1 = slips, 2 = locked
    "right_wheel_slip": (1, 0),
    "left_wheel_slip": (0, 1),
    "right_wheel_stuck": (2, 0),
    "left_wheel_stuck": (0, 2),
    "both_wheels_stuck": (2, 2),
}


@njit(cache=True)
def level(profile, onset, ramp, on, off, t):
    """The fraction of a fault's magnitude acting at time ``t``: 0 before ``onset``; then 1 (abrupt,
    ``profile`` 0); ``min(1, (t - onset) / ramp)`` (incipient, 1); 1 where ``(t - onset) mod (on +
    off) < on`` and 0 elsewhere (intermittent, 2)."""
    if not onset <= t:
        return 0.0
    if profile == 1:
        d = t - onset
        return d / ramp if d < ramp else 1.0
    if profile == 2:
        return 1.0 if (t - onset) % (on + off) < on else 0.0
    return 1.0


@njit(cache=True)
def levels(code, onset, profile, ramp, on, off, time_s):
    """Every slot's :func:`level` (E, R, S) at the teams' times ``time_s`` (E,); 0 for an empty slot."""
    n_env, n, slots = code.shape
    out = np.zeros((n_env, n, slots))
    for e in range(n_env):
        for i in range(n):
            for s in range(slots):
                if code[e, i, s] >= 0:
                    out[e, i, s] = level(
                        profile[e, i, s], onset[e, i, s], ramp[e, i, s], on[e, i, s], off[e, i, s], time_s[e]
                    )
    return out


@njit(cache=True)
def actuators(code, onset, magnitude, profile, ramp, on, off, time_s, wheels):
    """The wheels' traction fractions (E, R, 2) float64 and locked flags (E, R, 2) bool, from the fault
    table (E, R, S; the module docstring) and the teams' times ``time_s`` (E,): a fault acting now
    (level > 0) with ``wheels[code]`` (2,) = 1 transmits ``magnitude`` on that wheel at level 1 and
    ``1 - level (1 - magnitude)`` below, = 2 locks it; every other wheel transmits 1 and turns."""
    n_env, n, slots = code.shape
    transmit = np.ones((n_env, n, 2))
    locked = np.zeros((n_env, n, 2), np.bool_)
    for e in range(n_env):
        for i in range(n):
            for s in range(slots):
                c = code[e, i, s]
                if c < 0:
                    continue
                lv = level(profile[e, i, s], onset[e, i, s], ramp[e, i, s], on[e, i, s], off[e, i, s], time_s[e])
                if lv <= 0.0:
                    continue
                for side in range(2):
                    how = wheels[c, side]
                    if how == 1:
                        m = magnitude[e, i, s]
                        transmit[e, i, side] = m if lv >= 1.0 else 1.0 - lv * (1.0 - m)
                    elif how == 2:
                        locked[e, i, side] = True
    return transmit, locked


@njit(cache=True)
def kinematic(pose, wheel, u, transmit, locked, pole, wheel_r, axle, rad, width, height, dt, pillars):
    """One step of the ideal differential drive for E teams; returns (new pose, new wheel speeds, blocked).

    ``pose`` (E, R, 3), ``wheel``, ``u``, ``transmit`` (E, R, 2) float64, ``locked`` (E, R, 2) bool,
    ``pillars`` (3, E, 1, P) (``arrays.pillar_limits``); the rest scalars. Per robot: the wheel
    lag ``w = pole w + (1 - pole) u`` (0 if locked), the twist of eq. 12 with the traction factors,
    and the exact arc over ``dt`` (chord factor ``sin(h)/h``, ``1 - h^2/6`` for ``|h| <= 1e-9``).
    A move is cancelled (the heading still turns) where the new centre leaves the walls' inner
    faces by less than ``rad``, comes within a pillar's limit, or within ``2 rad`` of another
    robot: robot i checks those before it at their new places and those after it at their old
    ones, in index order; ``blocked`` marks the cancelled moves.
    """
    n_env, n, n_pillars = pose.shape[0], pose.shape[1], pillars.shape[3]
    new = np.empty_like(pose)
    w = np.empty_like(wheel)
    blocked = np.empty((n_env, n), np.bool_)
    lag, top_x, top_y, gap = 1.0 - pole, width - rad, height - rad, 2.0 * rad
    free = np.empty(n, np.bool_)
    clear = np.empty(n, np.bool_)
    placed = np.empty((n, 2))
    for e in range(n_env):
        for i in range(n):
            for k in range(2):
                w[e, i, k] = 0.0 if locked[e, i, k] else pole * wheel[e, i, k] + lag * u[e, i, k]
            rim_r = wheel_r * w[e, i, 0] * transmit[e, i, 0]
            rim_l = wheel_r * w[e, i, 1] * transmit[e, i, 1]
            v = 0.5 * (rim_r + rim_l)
            dphi = (rim_r - rim_l) / axle * dt
            half = 0.5 * dphi
            chord = math.sin(half) / half if abs(half) > 1e-9 else 1.0 - half * half / 6
            mid = pose[e, i, 2] + half
            step = v * dt * chord
            x = pose[e, i, 0] + step * math.cos(mid)
            y = pose[e, i, 1] + step * math.sin(mid)
            new[e, i, 0], new[e, i, 1], new[e, i, 2] = x, y, pose[e, i, 2] + dphi
            ok = x >= rad and y >= rad and x <= top_x and y <= top_y
            for p in range(n_pillars):
                if math.hypot(x - pillars[0, e, 0, p], y - pillars[1, e, 0, p]) < pillars[2, e, 0, p]:
                    ok = False  # the distance to keep; -inf for a padding entry
            free[i] = ok
        # in index order: those before i at the places they reached, those after at their old ones
        placed[:, 0] = pose[e, :, 0]
        placed[:, 1] = pose[e, :, 1]
        for i in range(n):
            ok = free[i]
            for j in range(n):
                if j != i and not math.hypot(new[e, i, 0] - placed[j, 0], new[e, i, 1] - placed[j, 1]) >= gap:
                    ok = False
            clear[i] = ok
            if ok:
                placed[i, 0], placed[i, 1] = new[e, i, 0], new[e, i, 1]
        for i in range(n):
            if not clear[i]:
                new[e, i, 0], new[e, i, 1] = pose[e, i, 0], pose[e, i, 1]
            blocked[e, i] = not clear[i]
    return new, w, blocked


@njit(cache=True)
def sensors(time_s, pose, wheel, sonar_m, visible, bearing_rad, code, onset, magnitude, profile, ramp, on, off,
            effects, v, z, prev, has_prev, fresh, scale, low, high, range_per_m, range_limit, rate_gain):  # fmt: skip
    """The readings of E teams of R robots, in place in the noise buffer ``v`` (E, size); returns the
    camera's range estimates (E, R, R).

    ``v`` holds standard normal draws on entry, laid out as ``arrays.SensorModel`` says (encoders 2R,
    rate R, compass R, sonar R, bearings R x R), and the clipped readings on return; ``z`` (E, R, R)
    the range's draws. ``code`` ... ``off`` (E, R, S) are the fault table (the module docstring), ``effects``
    maps a fault code to its effect (:data:`EFFECTS`); ``prev`` (E, R) is the last compass reading,
    used where ``has_prev`` and not ``fresh[e]``. Per reading: the true value plus the scaled noise,
    then each fault acting now (level > 0: an encoder reading zero keeps its noise, an offset adds
    level x its magnitude, a stuck sensor reads its constant), the compass wrapped to [0, 360), the rate channel plus the compass's turn over
    the step times ``rate_gain``, then the clip to [low, high]. The range is ``d (1 + k d z)``
    clipped to [0, range_limit], and 0 with the bearing where the peer is not visible.
    """
    n_env, n, size = pose.shape[0], pose.shape[1], v.shape[1]
    deg = 180.0 / math.pi
    rng_m = np.empty((n_env, n, n))
    enc, rate, compass, sonar, bearing = 0, 2 * n, 3 * n, 4 * n, 5 * n
    for e in range(n_env):
        for k in range(size):
            v[e, k] *= scale[k]
        for i in range(n):
            v[e, enc + 2 * i] += wheel[e, i, 0]
            v[e, enc + 2 * i + 1] += wheel[e, i, 1]
            v[e, compass + i] += pose[e, i, 2] * deg
            v[e, sonar + i] += sonar_m[e, i]
        for i in range(n):
            for j in range(n):
                d = math.hypot(pose[e, i, 0] - pose[e, j, 0], pose[e, i, 1] - pose[e, j, 1])
                r = range_per_m * d * z[e, i, j]
                r = min(max((r + 1.0) * d, 0.0), range_limit)
                seen = 1.0 if visible[e, i, j] else 0.0
                rng_m[e, i, j] = r * seen
                b = bearing + i * n + j
                v[e, b] = (v[e, b] + bearing_rad[e, i, j] * deg) * seen
        for i in range(n):
            for s in range(code.shape[2]):
                c = code[e, i, s]
                if c < 0:
                    continue
                lv = level(profile[e, i, s], onset[e, i, s], ramp[e, i, s], on[e, i, s], off[e, i, s], time_s[e])
                if lv <= 0.0:
                    continue
                effect, m = effects[c], magnitude[e, i, s]
                if effect == 1 or effect == 2:
                    side = effect - 1
                    v[e, enc + 2 * i + side] -= wheel[e, i, side]
                elif effect == 3:
                    v[e, sonar + i] += m if lv >= 1.0 else lv * m
                elif effect == 4:
                    v[e, sonar + i] = m
                elif effect == 5:
                    v[e, compass + i] += m if lv >= 1.0 else lv * m
                elif effect == 6:
                    v[e, compass + i] = m
        for i in range(n):
            h = v[e, compass + i] % 360.0
            v[e, compass + i] = 0.0 if h >= 360.0 else h  # -1e-17 % 360 rounds to 360
            if has_prev and not fresh[e]:
                turned = (v[e, compass + i] - prev[e, i] + 180.0) % 360.0 - 180.0
                v[e, rate + i] += turned * rate_gain
        for k in range(size):
            v[e, k] = max(min(v[e, k], high[k]), low[k])
    return rng_m
