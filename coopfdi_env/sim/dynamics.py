"""Differential-drive kinematics: how wheel speeds become body motion, in NumPy.

The kinematic plant's compiled step (:func:`coopfdi_env.sim.kernels.kinematic`) implements the
same equations itself, robot by robot; both plants take the motor lag's pole from :func:`motor_pole`.

Frames: world x right, y up; heading phi counter-clockwise from +x. Wheel 1 is the right wheel
and wheel 2 the left (the paper's w1, w2, r1, r2). Eq. 12 of the paper with its fault factors:

    v       = (lambda r w1 + mu r w2) / 2          forward speed, m/s
    phi_dot = (lambda r w1 - mu r w2) / (2 b)      turn rate, rad/s

lambda and mu are the fractions of each wheel's rim speed that reach the ground: 1 healthy,
the traction fraction for a slip, 0 for a wheel that does not turn.
"""

from __future__ import annotations

import math

import numpy as np

from .config import RobotParams


def motor_pole(dt_s: float, time_constant_s: float) -> float:
    """a = exp(-dt / tau): the wheel-speed lag w' = a w + (1 - a) u over one interval dt."""
    return math.exp(-dt_s / time_constant_s)


def body_twist(w: np.ndarray, transmit: np.ndarray, robot: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    """Forward speed and turn rate (eq. 12) from wheel speeds ``w`` (..., 2) and factors (..., 2)."""
    rim = robot.wheel_radius_m * w * transmit
    v = 0.5 * (rim[..., 0] + rim[..., 1])
    phi_dot = (rim[..., 0] - rim[..., 1]) / robot.axle_length_m
    return v, phi_dot


def integrate_pose(pose: np.ndarray, v: np.ndarray, phi_dot: np.ndarray, dt_s: float) -> np.ndarray:
    """Exact integration of a constant twist over dt: an arc (a line when phi_dot is 0).

    ``pose`` is (..., 3) of x_m, y_m, heading_rad (one team (n, 3) or a batch (E, n, 3)); returns
    a new array.
    """
    x, y, phi = pose[..., 0], pose[..., 1], pose[..., 2]
    dphi = phi_dot * dt_s
    # chord factor sin(dphi/2)/(dphi/2), written to stay exact as dphi -> 0
    half = 0.5 * dphi
    big = np.abs(half) > 1e-9
    if big.all():  # the usual case: no robot's heading holds still, no series needed
        chord = np.sin(half) / half
    else:
        chord = np.where(big, np.sin(half) / np.where(half == 0, 1.0, half), 1.0 - half**2 / 6)
    mid = phi + half
    step = v * dt_s * chord
    out = np.empty(pose.shape)  # filled column by column: np.stack costs more than the arithmetic for a team
    np.add(x, step * np.cos(mid), out=out[..., 0])
    np.add(y, step * np.sin(mid), out=out[..., 1])
    np.add(phi, dphi, out=out[..., 2])
    return out


def wrap_angle(angle):
    """Wrap radians into [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi
