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
        self.reset()

    def reset(self) -> None:
        """Forget everything (a new episode)."""
        n = self.n
        self.vec: list[list[tuple[float, float] | None]] = [[None] * n for _ in range(n)]
        self.age = [[0] * n for _ in range(n)]
        self.heading_deg: list[float | None] = [None] * n  # each robot's heading as the team uses it
        self.compass_ok = [True] * n  # its compass gives the shared frame this step
        self._last = [(None, None)] * n  # (compass, sonar) of the last step
        self._repeats = [[0, 0] for _ in range(n)]  # steps in a row each reading repeated to the bit
        self._anchor = [(0.0, 0.0)] * n  # (the compass reading before the latest run began, the wheels' turn since)
        self._model = [[0.0, 0.0] for _ in range(n)]  # each robot's wheel speeds by its commands, rad/s
        self._shares = [True] * n  # its compass reading this step gives the frame the team shares

    def sonar_frozen(self, i: int) -> bool:
        """Robot i's sonar reading (strictly inside its range) repeated to the bit for ``frozen_steps`` steps."""
        return self._repeats[i][1] >= self.frozen_steps

    def heading(self, i: int) -> float | None:
        """Robot i's heading as the picture uses it (deg), None before the first update."""
        return self.heading_deg[i]

    def update(
        self,
        rows: Sequence[Sequence[float]],
        sonar_trusted: Sequence[bool] | None = None,
        commands_rad_s: Sequence[Sequence[float]] | None = None,
    ) -> None:
        """One control step of every robot (see the class docstring); ``sonar_trusted``: whose sonar
        the FDI layers have not found suspect or faulty (None: all), for the contact rule;
        ``commands_rad_s``: the wheel speeds each robot was commanded for the step, (n, 2), right and
        left (None: not known), for its wheel speeds (:meth:`_wheel_speeds`)."""
        n = self.n
        moves = []
        for i, row in enumerate(rows):
            compass, sonar = float(row[3]), float(row[4])
            right, left = self._wheel_speeds(
                i, float(row[0]), float(row[1]), None if commands_rad_s is None else commands_rad_s[i]
            )
            turn = math.degrees(self.r * (right - left) / self.axle * self.dt)  # by the wheels, this step
            before, reps = self._last[i], self._repeats[i]
            if compass == before[0]:
                reps[0] += 1
                self._anchor[i] = (self._anchor[i][0], self._anchor[i][1] + turn)
            else:
                reps[0] = 0
                self._anchor[i] = (compass if before[0] is None else before[0], 0.0 if before[0] is None else turn)
            # a reading that repeats, or jumps by more than the wheels turned, does not go to the others
            jump = 0.0 if before[0] is None else (compass - before[0] - turn + 180.0) % 360.0 - 180.0
            self._shares[i] = reps[0] == 0 and abs(jump) <= self.jump_deg
            reps[1] = reps[1] + 1 if sonar == before[1] and 0.0 < sonar < self.sonar_range_m else 0
            self._last[i] = (compass, sonar)
            was_ok = self.compass_ok[i]
            self.compass_ok[i] = ok = reps[0] < self.frozen_steps
            last = self.heading_deg[i]
            if ok or last is None:
                h = compass
            elif was_ok:  # frozen from now on: from the reading before the repeats, by the wheels since
                h = (self._anchor[i][0] + self._anchor[i][1]) % 360.0
            else:  # the wheels' turn since the last step
                h = (last + turn) % 360.0
            self.heading_deg[i] = h
            v = self.r * (right + left) / 2.0 * self.dt
            if v > 0.0 and 0.0 <= sonar <= self.contact_m and (sonar_trusted is None or sonar_trusted[i]):
                v = 0.0  # pushing what its sonar touches ahead: the wheels turn, the robot does not go
            a = math.radians(h)
            moves.append((v * math.cos(a), v * math.sin(a)))
        for i in range(n):  # odometry: every estimate moves with both robots, and ages
            for j in range(n):
                e = self.vec[i][j]
                if i == j or e is None:
                    continue
                self.age[i][j] += 1
                if self.age[i][j] > self.memory_steps:
                    self.vec[i][j] = None
                    continue
                self.vec[i][j] = (e[0] + moves[j][0] - moves[i][0], e[1] + moves[j][1] - moves[i][1])
        seen: dict[tuple[int, int], tuple[float, float]] = {}  # (i, j): i's sighting of j
        for i, row in enumerate(rows):
            h = self.heading_deg[i]
            for k in range(n - 1):
                if row[5 + 3 * k] > 0.5:
                    j = (i + 1 + k) % n
                    a = math.radians(h + float(row[6 + 3 * k]))
                    d = float(row[7 + 3 * k])
                    seen[(i, j)] = (d * math.cos(a), d * math.sin(a))
        ok = [a and b for a, b in zip(self.compass_ok, self._shares)]  # frames the others may take
        fresh: dict[tuple[int, int], tuple[float, float]] = {}  # (i, j): in i's frame
        for (i, j), s in seen.items():
            back = seen.get((j, i))
            shared = ok[i] and ok[j]  # both frames are the compass frame: sightings serve both
            if back is not None and shared:
                s = ((s[0] - back[0]) / 2.0, (s[1] - back[1]) / 2.0)
            fresh[(i, j)] = s
            if shared and (j, i) not in seen:
                fresh[(j, i)] = (-s[0], -s[1])
        for (k, i), a in seen.items():  # k sees i and j: the pair (i, j) through k
            for (k2, j), b in seen.items():
                if k2 == k and i != j and (i, j) not in fresh and ok[k] and ok[i]:
                    fresh[(i, j)] = (b[0] - a[0], b[1] - a[1])
        for (i, j), e in fresh.items():
            self.vec[i][j], self.age[i][j] = e, 0

    def _wheel_speeds(self, i: int, right: float, left: float, command) -> tuple[float, float]:
        """Robot i's wheel speeds over the step: the commanded speeds through the motors' lag, unless
        an encoder reads more than ``encoder_tol_rad_s`` from them (a wheel that does not follow its
        command: then the encoder's reading). The encoders' noise is far larger than the model's
        error, and a heading turned from them drifts by degrees a second."""
        if command is None:
            return right, left
        a = self._lag
        model = self._model[i]
        out = []
        for k, (read, u) in enumerate(((right, float(command[0])), (left, float(command[1])))):
            w = a * model[k] + (1.0 - a) * u
            if abs(read - w) > self.encoder_tol_rad_s:
                w = read
            model[k] = w
            out.append(w)
        return out[0], out[1]

    def forget(self, i: int, j: int) -> None:
        """Drop the estimate of robot j from robot i (looked for there and not found)."""
        self.vec[i][j] = None

    def vector(self, i: int, j: int) -> tuple[float, float] | None:
        """The estimated vector from robot i to robot j (dx, dy in the compass frame, m), or None."""
        return self.vec[i][j]

    def locate(self, i: int, j: int, max_age: int | None = None) -> tuple[float, float, int] | None:
        """Robot j as robot i would see it: (bearing from i's heading, deg, CCW positive, in
        [-180, 180); centre distance, m; the estimate's age, steps), or None when unknown or older
        than ``max_age`` steps (None: any age)."""
        e, h, age = self.vec[i][j], self.heading_deg[i], self.age[i][j]
        if e is None or h is None or (max_age is not None and age > max_age):
            return None
        bearing = (math.degrees(math.atan2(e[1], e[0])) - h + 180.0) % 360.0 - 180.0
        return bearing, math.hypot(e[0], e[1]), age
