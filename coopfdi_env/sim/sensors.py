"""Sensors: true state in, noisy (and possibly faulty) readings out (the README, *Noise presets*).

Order per reading: the true value, plus white Gaussian noise, then the sensor's fault. An offset
adds to the noisy value; a stuck sensor returns its one constant, without noise; an encoder that
reads zero returns 0 plus noise (the paper's model: a zero row in C, measurement noise kept).

Readings are clipped to each sensor's range, so observations are bounded: encoders to twice the
wheel-speed limit, the rate channel to four times the largest turn rate, the sonar to
[0, sonar_range_m]; the compass is wrapped to [0, 360) degrees and bearings lie in the camera's
field of view. The noise is far inside these limits, so the clipping does not bias the readings
the FDI layers use.

The arithmetic is :class:`coopfdi_env.sim.arrays.SensorModel`'s, for a batch of teams; this class
is one team's sensors, the batch of one, with its two noise streams.
"""

from __future__ import annotations

import numpy as np

from .arrays import FaultTable, Measurements, SensorModel
from .config import NoiseParams, RobotParams
from .faults import FaultSpec
from .world import Geometry

__all__ = ["Measurements", "Sensors"]


class Sensors:
    """All robots' sensors of one team (see :class:`~coopfdi_env.sim.arrays.SensorModel` for the buffer)."""

    def __init__(self, robot: RobotParams, noise: NoiseParams, dt_s: float, n_robots: int):
        self.robot, self.noise, self.dt_s, self.n = robot, noise, dt_s, n_robots
        self.model = SensorModel(robot, noise, dt_s, n_robots)
        self.encoder_limit = self.model.encoder_limit
        self.rate_limit = self.model.rate_limit
        self.range_limit = self.model.range_limit

    def reset(self, rng: np.random.Generator, faults: tuple[FaultSpec, ...], range_rng: np.random.Generator) -> None:
        """A new episode: ``rng`` draws the readings' noise, ``range_rng`` the camera range's (a stream
        of its own, so that the other readings do not depend on it)."""
        self.rng, self.range_rng = rng, range_rng
        self.faults = faults
        self.table = FaultTable.from_specs([faults], self.n)
        self._prev_compass: np.ndarray | None = None

    def read(self, time_s: float, pose: np.ndarray, wheel_speed: np.ndarray, geometry: Geometry) -> Measurements:
        """The team's readings from its true ``pose`` (n, 3) and ``wheel_speed`` (n, 2); ``geometry``
        casts the sonar and camera rays (chipmunk's queries; a batch uses their closed forms,
        :mod:`coopfdi_env.sim.raycast`, which give the same numbers)."""
        n = self.n
        v = self.rng.standard_normal(self.model.size)[None]
        visible, bearing = geometry.camera(pose)
        z = self.range_rng.standard_normal((n, n))[None]
        m = self.model.read(
            np.array([time_s]),
            pose[None],
            wheel_speed[None],
            geometry.sonar(pose)[None],
            visible[None],
            bearing[None],
            self.table,
            v,
            z,
            self._prev_compass,
        )
        self._prev_compass = m.compass_deg.copy()
        return m.team(0)
