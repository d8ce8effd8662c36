"""What the team knows of itself: where its robots are relative to each other, and what each can do.

The robots have no map and no position fix. Each one knows its own heading (compass), its own
wheel speeds (encoders) and what its camera sees (each peer in view: bearing and range). They
share these by radio every step, so each one also knows what the others see. :class:`TeamPicture`
keeps, for every ordered pair (i, j), the vector from robot i to robot j in the compass frame
(x along heading 0 deg, y along 90 deg; m) and how many steps old it is:

* a robot that sees a peer sets the pair's vector from its camera: range times the unit vector of
  its heading plus the bearing (both robots of a pair seeing each other: the mean of the two);
* a robot that sees two peers gives the vector between them (the difference of its two sightings),
  for a pair that does not see each other;
* between sightings each vector moves with the two robots' odometry: each robot's displacement
  over the step, its mean wheel speed (by its commands, or its encoders where they disagree)
  times the wheel radius along its heading (none
  forward while its trusted sonar reads under ``contact_m``: it pushes what it touches).

A robot whose compass reading has repeated to the bit for ``frozen_steps`` steps (a compass with
noise never does; a stuck one does at once) turns its headings from its own wheels instead: the
turn rate r (w_right - w_left) / 2b, integrated from the last reading before the repeats began
(the first stuck value is a jump away from the truth). Its own frame then drifts from the
others', so its sightings serve its own estimates only, and it takes none of theirs; nor do the
others take a sighting made with a reading that repeated the last one, or that jumped by more
than ``jump_deg`` beyond the wheels' turn (a compass sticking gives itself away so before the
repeats have lasted long enough). (An offset compass, a few degrees off, still gives the frame.) The same repetition marks a frozen sonar
(:meth:`TeamPicture.sonar_frozen`; readings at the range's limits, 0 m and the maximum, repeat
honestly and do not count). An estimate older than ``memory_steps`` is dropped. All of it is
what the robots measure or are told: no ground truth.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .kernels import picture_update

__all__ = ["Capability", "TeamPicture"]


@dataclass(frozen=True)
class Capability:
    """What the team's FDI layers say one robot can do (all True: nothing found wrong).

    ``sonar``: the sensor may be trusted (layer 2 has not marked it suspect or faulty); ``drives``:
    the robot can drive straight as commanded (layer 1 has isolated no stuck wheel); ``turns``: it
    can turn on the spot (not both wheels stuck). The behaviours plan around a robot that cannot
    drive or turn, and do not steer by a sonar that is not trusted.
    """

    sonar: bool = True
    drives: bool = True
    turns: bool = True


CAPABLE = Capability()


class TeamPicture:
    """Relative positions of ``n`` robots from their shared readings (see the module docstring).

    ``update(rows)`` once per control step with each robot's core observation row
    (encoders, rate, compass, sonar, then per peer in view, bearing, range; robot i's peer k is
    robot (i + 1 + k) mod n); ``vector(i, j)`` is then the estimate (dx, dy) from i to j or None,
    ``locate(i, j)`` the same as robot i sees it: (bearing from i's heading, deg; centre distance,
    m; age in steps).

    The state is NumPy arrays, updated in place by the kernel
    :func:`~coopfdi_env.control.kernels.picture_update`: ``vec`` (n, n, 2) the estimates, valid where
    ``known`` (n, n) is True; ``age`` (n, n) int64, their ages; ``heading_deg`` (n,) the headings,
    valid where ``heading_known`` (n,); ``compass_ok`` (n,) bool, whose compass gives the shared
    frame this step. Read them through the methods, or as arrays.
    """

    def __init__(
        self,
        n: int,
        wheel_radius_m: float = 0.03,
        axle_length_m: float = 0.16,
        dt_s: float = 0.1,
        memory_steps: int = 300,
        frozen_steps: int = 3,
        sonar_range_m: float = 3.0,
        contact_m: float = 0.02,
        motor_time_constant_s: float = 0.05,
        encoder_tol_rad_s: float = 3.0,
        jump_deg: float = 20.0,
    ):
        self.n, self.r, self.axle, self.dt = int(n), float(wheel_radius_m), float(axle_length_m), float(dt_s)
        self.memory_steps, self.frozen_steps, self.sonar_range_m = int(memory_steps), int(frozen_steps), sonar_range_m
        self.contact_m, self.encoder_tol_rad_s, self.jump_deg = contact_m, encoder_tol_rad_s, jump_deg
        self._lag = math.exp(-self.dt / motor_time_constant_s)  # the motors' lag over a step
        self._params = np.array(
            [self.r, self.axle, self.dt, self._lag, sonar_range_m, contact_m, encoder_tol_rad_s, jump_deg],
            dtype=np.float64,
        )
        self._all_trusted = np.ones(self.n, dtype=np.bool_)
        self._no_commands = np.zeros((self.n, 2))
        self.reset()

    def reset(self) -> None:
        """Forget everything (a new episode)."""
        n = self.n
        self.vec = np.zeros((n, n, 2))  # the vector from robot i to robot j, where ``known[i, j]``
        self.known = np.zeros((n, n), dtype=np.bool_)
        self.age = np.zeros((n, n), dtype=np.int64)  # steps since the estimate was set (where known)
        self.heading_deg = np.zeros(n)  # each robot's heading as the team uses it, where ``heading_known``
        # per robot: its heading is set; its compass gives the shared frame this step; its compass
        # reading this step gives the frame the team shares; _last holds its readings of a step
        self._flags = np.zeros((4, n), dtype=np.bool_)
        self._flags[1] = True
        self.heading_known, self.compass_ok = self._flags[0], self._flags[1]
        self._last = np.zeros((n, 2))  # (compass, sonar) of the last step
        self._repeats = np.zeros((n, 2), dtype=np.int64)  # steps in a row each reading repeated to the bit
        self._anchor = np.zeros((n, 2))  # (the compass reading before the latest run began, the wheels' turn since)
        self._model = np.zeros((n, 2))  # each robot's wheel speeds by its commands, rad/s

    def sonar_frozen(self, i: int) -> bool:
        """Robot i's sonar reading (strictly inside its range) repeated to the bit for ``frozen_steps`` steps."""
        return self._repeats.item(i, 1) >= self.frozen_steps

    def heading(self, i: int) -> float | None:
        """Robot i's heading as the picture uses it (deg), None before the first update."""
        return self.heading_deg.item(i) if self.heading_known.item(i) else None

    def update(
        self,
        rows: Sequence[Sequence[float]],
        sonar_trusted: Sequence[bool] | None = None,
        commands_rad_s: Sequence[Sequence[float]] | None = None,
    ) -> None:
        """One control step of every robot (see the class docstring); ``sonar_trusted``: whose sonar
        the FDI layers have not found suspect or faulty (None: all), for the contact rule;
        ``commands_rad_s``: the wheel speeds each robot was commanded for the step, (n, 2), right and
        left (None: not known): the commanded speeds through the motors' lag, unless an encoder reads
        more than ``encoder_tol_rad_s`` from them (a wheel that does not follow its command: then the
        encoder's reading). The encoders' noise is far larger than the model's error, and a heading
        turned from them drifts by degrees a second. The arithmetic is
        :func:`coopfdi_env.control.kernels.picture_update`'s."""
        rows = np.ascontiguousarray(rows, dtype=np.float64)
        trusted = self._all_trusted if sonar_trusted is None else np.ascontiguousarray(sonar_trusted, dtype=np.bool_)
        if commands_rad_s is None:
            commands = self._no_commands
        else:
            commands = np.ascontiguousarray(np.asarray(commands_rad_s, dtype=np.float64)[:, :2])
        n = self.n  # the kernel reads within these shapes (numba checks no bounds)
        if rows.ndim != 2 or rows.shape[0] != n or rows.shape[1] < 5 + 3 * (n - 1):
            raise ValueError(
                f"rows: expected {n} core observation rows of {5 + 3 * (n - 1)}+ entries, got {rows.shape}"
            )
        if trusted.shape != (n,) or commands.shape != (n, 2):
            raise ValueError(
                f"sonar_trusted, commands_rad_s: expected ({n},) and ({n}, 2), got {trusted.shape} and {commands.shape}"
            )
        picture_update(
            rows,
            trusted,
            commands,
            commands_rad_s is not None,
            self._params,
            self.memory_steps,
            self.frozen_steps,
            self.vec,
            self.known,
            self.age,
            self.heading_deg,
            self._flags,
            self._last,
            self._repeats,
            self._anchor,
            self._model,
        )

    def forget(self, i: int, j: int) -> None:
        """Drop the estimate of robot j from robot i (looked for there and not found)."""
        self.known[i, j] = False

    def vector(self, i: int, j: int) -> tuple[float, float] | None:
        """The estimated vector from robot i to robot j (dx, dy in the compass frame, m), or None."""
        if not self.known.item(i, j):
            return None
        vec = self.vec
        return vec.item(i, j, 0), vec.item(i, j, 1)

    def locate(self, i: int, j: int, max_age: int | None = None) -> tuple[float, float, int] | None:
        """Robot j as robot i would see it: (bearing from i's heading, deg, CCW positive, in
        [-180, 180); centre distance, m; the estimate's age, steps), or None when unknown or older
        than ``max_age`` steps (None: any age)."""
        if not (self.known.item(i, j) and self.heading_known.item(i)):
            return None
        age = self.age.item(i, j)
        if max_age is not None and age > max_age:
            return None
        vec = self.vec
        x, y, h = vec.item(i, j, 0), vec.item(i, j, 1), self.heading_deg.item(i)
        bearing = (math.degrees(math.atan2(y, x)) - h + 180.0) % 360.0 - 180.0
        return bearing, math.hypot(x, y), age
