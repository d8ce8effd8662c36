"""Sensors: true state in, noisy (and possibly faulty) readings out (the README, *Noise presets*).

Order per reading: the true value, plus white Gaussian noise, then the sensor's fault. An offset
adds to the noisy value; a stuck sensor returns its one constant, without noise; an encoder that
reads zero returns 0 plus noise (the paper's model: a zero row in C, measurement noise kept).

Readings are clipped to each sensor's range, so observations are bounded: encoders to twice the
wheel-speed limit, the rate channel to four times the largest turn rate, the sonar to
[0, sonar_range_m]; the compass is wrapped to [0, 360) degrees and bearings lie in the camera's
field of view. The noise is far inside these limits, so the clipping does not bias the readings
the FDI layers use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import NoiseParams, RobotParams
from .faults import FaultSpec
from .world import Geometry


@dataclass(frozen=True)
class Measurements:
    """One step's readings of every robot (what the robots themselves can know)."""

    encoders_rad_s: np.ndarray  # (n, 2): right, left
    rate_rad_s: np.ndarray  # (n,): phi_dot from successive compass readings
    compass_deg: np.ndarray  # (n,): heading in [0, 360)
    sonar_m: np.ndarray  # (n,): distance ahead; sonar_range_m when nothing is in range
    visible: np.ndarray  # (n, n) bool: visible[i, j] when robot i sees robot j's ball
    bearing_deg: np.ndarray  # (n, n): bearing of j from i's heading, CCW positive; 0 if not visible
    range_m: np.ndarray  # (n, n): the camera's estimate of the distance to j's centre, m; 0 if not visible


class Sensors:
    """All robots' sensors, read in one flat buffer per step.

    Layout of the buffer: encoders (2n, right and left of each robot), rate (n), compass (n),
    sonar (n), bearings (n x n). One noise draw fills it all, in a fixed order, so the noise
    stream does not depend on what is in view.
    """

    def __init__(self, robot: RobotParams, noise: NoiseParams, dt_s: float, n_robots: int):
        self.robot, self.noise, self.dt_s, self.n = robot, noise, dt_s, n_robots
        self.encoder_limit = 2.0 * robot.max_wheel_speed_rad_s
        self.rate_limit = 4.0 * robot.max_turn_rate_rad_s
        n = n_robots
        self._slices = {
            "enc": slice(0, 2 * n),
            "rate": slice(2 * n, 3 * n),
            "compass": slice(3 * n, 4 * n),
            "sonar": slice(4 * n, 5 * n),
            "bearing": slice(5 * n, 5 * n + n * n),
        }
        parts = [  # (noise std, low, high) per block
            (noise.encoder_rad_s, -self.encoder_limit, self.encoder_limit, 2 * n),
            (noise.rate_rad_s, -self.rate_limit, self.rate_limit, n),
            (noise.compass_deg, 0.0, 360.0, n),
            (noise.sonar_m, 0.0, robot.sonar_range_m, n),
            (noise.camera_bearing_deg, -robot.camera_half_fov_deg, robot.camera_half_fov_deg, n * n),
        ]
        self._scale = np.concatenate([np.full(k, sd) for sd, _, _, k in parts])
        self._low = np.concatenate([np.full(k, lo) for _, lo, _, k in parts])
        self._high = np.concatenate([np.full(k, hi) for _, _, hi, k in parts])
        self._rate_gain = math.pi / 180.0 / dt_s
        self._range_per_m = noise.camera_range_per_m
        self.range_limit = 2.0 * (robot.camera_range_m + robot.body_radius_m)  # the range estimate's clip

    def reset(self, rng: np.random.Generator, faults: tuple[FaultSpec, ...], range_rng: np.random.Generator) -> None:
        """A new episode: ``rng`` draws the readings' noise, ``range_rng`` the camera range's (a stream
        of its own, so that the other readings do not depend on it)."""
        self.rng, self.range_rng = rng, range_rng
        self.faults = faults
        self._prev_compass: np.ndarray | None = None

    def read(self, time_s: float, pose: np.ndarray, wheel_speed: np.ndarray, geometry: Geometry) -> Measurements:
        n, sl = self.n, self._slices
        v = self.rng.standard_normal(self._scale.size)
        v *= self._scale
        v[sl["enc"]] += wheel_speed.ravel()
        v[sl["compass"]] += pose[:, 2] * _DEG
        v[sl["sonar"]] += geometry.sonar(pose)
        visible, bearing = geometry.camera(pose)
        # range from the ball's apparent size: relative error grows with the range (sigma = k d^2)
        x, y = pose[:, 0], pose[:, 1]
        d = np.hypot(x[:, None] - x, y[:, None] - y)
        rng_m = self._range_per_m * d  # d (1 + k d z), in place
        rng_m *= self.range_rng.standard_normal((n, n))
        rng_m += 1.0
        rng_m *= d
        np.maximum(rng_m, 0.0, out=rng_m)  # np.clip's overhead is most of this block's
        np.minimum(rng_m, self.range_limit, out=rng_m)
        rng_m *= visible
        b = v[sl["bearing"]]
        b += bearing.ravel() * _DEG
        b *= visible.ravel()
        for spec in self.faults:
            if time_s < spec.onset_s:
                continue
            i, fault = spec.robot, spec.fault
            if fault == "right_encoder_zero":
                v[2 * i] -= wheel_speed[i, 0]
            elif fault == "left_encoder_zero":
                v[2 * i + 1] -= wheel_speed[i, 1]
            elif fault == "sonar_offset":
                v[4 * n + i] += spec.magnitude
            elif fault == "sonar_stuck":
                v[4 * n + i] = spec.magnitude
            elif fault == "compass_offset":
                v[3 * n + i] += spec.magnitude
            elif fault == "compass_stuck":
                v[3 * n + i] = spec.magnitude
        compass = v[sl["compass"]]
        compass %= 360.0
        compass[compass >= 360.0] = 0.0  # -1e-17 % 360 rounds to 360
        if self._prev_compass is not None:
            turned = (compass - self._prev_compass + 180.0) % 360.0 - 180.0
            v[sl["rate"]] += turned * self._rate_gain
        self._prev_compass = compass.copy()
        np.minimum(v, self._high, out=v)
        np.maximum(v, self._low, out=v)
        return Measurements(
            v[sl["enc"]].reshape(n, 2),
            v[sl["rate"]],
            compass,
            v[sl["sonar"]],
            visible,
            v[sl["bearing"]].reshape(n, n),
            rng_m,
        )


_DEG = 180.0 / math.pi
