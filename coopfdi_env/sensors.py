"""Sensors: true state in, noisy (and possibly faulty) readings out (DESIGN section 4).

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


class Sensors:
    def __init__(self, robot: RobotParams, noise: NoiseParams, dt_s: float, n_robots: int):
        self.robot, self.noise, self.dt_s, self.n = robot, noise, dt_s, n_robots
        self.encoder_limit = 2.0 * robot.max_wheel_speed_rad_s
        self.rate_limit = 4.0 * robot.max_turn_rate_rad_s
        self._fov_deg = robot.camera_half_fov_deg
        n = n_robots
        self._scale = np.concatenate(
            [
                np.full(2 * n, noise.encoder_rad_s),
                np.full(n, noise.rate_rad_s),
                np.full(n, noise.compass_deg),
                np.full(n, noise.sonar_m),
                np.full(n * n, noise.camera_bearing_deg),
            ]
        )

    def reset(self, rng: np.random.Generator, faults: tuple[FaultSpec, ...]) -> None:
        self.rng = rng
        self.faults = faults
        self._prev_compass: np.ndarray | None = None

    def read(self, time_s: float, pose: np.ndarray, wheel_speed: np.ndarray, geometry: Geometry) -> Measurements:
        n = self.n
        e = self.rng.standard_normal(self._scale.size) * self._scale
        encoders = wheel_speed + e[: 2 * n].reshape(n, 2)
        rate_noise = e[2 * n : 3 * n]
        compass = np.degrees(pose[:, 2]) + e[3 * n : 4 * n]
        sonar = geometry.sonar(pose) + e[4 * n : 5 * n]
        visible, bearing = geometry.camera(pose)
        bearing = np.where(visible, np.degrees(bearing) + e[5 * n :].reshape(n, n), 0.0)
        for spec in self.faults:
            if time_s < spec.onset_s:
                continue
            i, fault = spec.robot, spec.fault
            if fault == "right_encoder_zero":
                encoders[i, 0] -= wheel_speed[i, 0]
            elif fault == "left_encoder_zero":
                encoders[i, 1] -= wheel_speed[i, 1]
            elif fault == "sonar_offset":
                sonar[i] += spec.magnitude
            elif fault == "sonar_stuck":
                sonar[i] = spec.magnitude
            elif fault == "compass_offset":
                compass[i] += spec.magnitude
            elif fault == "compass_stuck":
                compass[i] = spec.magnitude
        compass %= 360.0
        compass[compass >= 360.0] = 0.0  # -1e-17 % 360 rounds to 360
        prev = compass if self._prev_compass is None else self._prev_compass
        turned = (compass - prev + 180.0) % 360.0 - 180.0
        rate = np.radians(turned) / self.dt_s + rate_noise
        self._prev_compass = compass
        np.clip(encoders, -self.encoder_limit, self.encoder_limit, out=encoders)
        np.clip(rate, -self.rate_limit, self.rate_limit, out=rate)
        np.clip(sonar, 0.0, self.robot.sonar_range_m, out=sonar)
        np.clip(bearing, -self._fov_deg, self._fov_deg, out=bearing)
        return Measurements(encoders, rate, compass, sonar, visible, bearing)

