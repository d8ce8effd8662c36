"""How a robot of the team gets to face a peer for a layer-2 test: the approach the meeting behaviours share.

:class:`TeamApproach` is the machinery of ``MeetingPolicy`` (``coopfdi_env.control.meeting``) and
``HuddlePolicy`` (``coopfdi_env.control.huddle``): locating a peer, closing in on it by the
camera's range, meeting a partner that cannot turn, exploring for peers nobody has placed, and
sizing a sonar at a longer gap. Each step it reads every robot's observation (the core layout of
any coopfdi team env, wrapped or not):

| index | used as |
|---|---|
| 0, 1 | encoders: odometry, for where the peers are between sightings |
| 3 | compass heading, deg: the frame the robots share |
| 4 | sonar distance ahead, m (only to explore without bumping into things, while it is trusted) |
| 5 + 3k, 6 + 3k, 7 + 3k | peer k in view (0/1), its bearing (deg, CCW positive), the camera's range to its centre (m); robot i's peer k is robot (i + 1 + k) mod n |

**What the team shares.** Called with every robot's observation of a step (``policy(observations)``,
or :meth:`TeamApproach.observe_team` first), the behaviour keeps a
:class:`~coopfdi_env.control.team.TeamPicture`: where each robot's peers are, from every robot's
camera and odometry (the robots' radio). A peer out of view is approached where the picture puts
it, passing the robots in the way. ``observe_team(rows, capability)`` also takes what the FDI
layers say each robot can do (:class:`~coopfdi_env.control.team.Capability`):

* a partner that **cannot turn** (both wheels stuck, by its layer 1) is met at its front: the
  mobile robot drives to a point on the partner's axis (the axis from the two cameras' bearings of
  each other, or the partner's compass message), then in along the axis, steering by the partner's
  camera bearing of it (told by radio) until both face each other squarely;
* a robot whose **sonar** is suspect or faulty (or frozen, the picture's docstring) does not
  steer by it: it explores by scanning with its camera and short blind legs;
* a robot whose **compass** reading is frozen turns its headings from its wheels (the picture's docstring).

**Sizing a sonar.** A robot whose own sonar read 0 m in a close meeting that completed has a
negative offset larger than the gap (or is stuck at 0): the reading was clipped and sizes
nothing (layer 2 keeps an upper bound and asks for a test at a longer gap,
``CooperativeDiagnoser.needs_sizing``). Its next ``sizing_meetings`` meetings are held
``sizing_gap_m`` apart, where an offset up to about minus that gap still reads above 0; once
that many read above 0 (or once a pair held there ``sizing_wait_steps`` without a test: layer 2
sized the offset already), it asks no more in the episode. Between two such meetings with the same
partner, both turn off each other for ``blink_steps``, so that the pair parts and meets anew; a
pair that stays together tests again so every ``retest_steps``. A test there that the partner's
sonar finds obstructed (layer 2 voids it) sends the robot round its partner for
``sizing_relocate_steps`` (more each time, alternately either way) to test along another line; after
``sizing_obstructed_max`` of them it asks no more.

**Exploring** (no peer located): a full scan on the spot (``scan_steps`` and a random part of half
as many again) records the sonar against the heading; the mean of the readings as vectors points
to open space (toward the middle of the arena), and the robot drives that way up to
``explore_leg_m`` (twice the vector's length), stopping short of what the sonar sees, then scans
again. Near the middle (the vector shorter than ``explore_min_m``: a pillar may hide the peers) it
drives ``explore_blind_m`` the way of its longest reading; with its sonar not trusted, that far a
random way.

**Closing in** (``_close_in``): turn toward the peer and, while it is roughly ahead, drive to the
gap by the camera's gap estimate (range minus the two radii, ``body_radius_m``): briskly while far,
slowly near, back when too near. A nearer peer in the way (by the camera, or the picture) is passed
on the side nearer the target (not within ``pass_within_m``), instead of being pushed and faced at
close range.

Deterministic given ``reset(seed)`` (the scan lengths, the spin directions and the wander draw from it).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence

import numpy as np

from .params import MeetingParams
from .team import CAPABLE, Capability, TeamPicture
from .wander import WanderPolicy

__all__ = ["MeetingParams", "TeamApproach"]

_SCAN, _GO = "scan", "go"
_LINE, _IN = "line", "in"


class TeamApproach:
    """The approach machinery for ``n_agents`` robots (see the module docstring); a base class.

    Call :meth:`observe_team` once per step with every robot's observation, :meth:`completed` when
    a robot's meeting completes; the subclasses' ``act(i, obs)`` then give robot i's normalised
    wheel commands ``[right, left]`` (float32). ``done(i, j)`` (optional) says whether robot i's
    meeting with robot j has just completed.
    """

    def __init__(
        self,
        n_agents: int = 3,
        *,
        params: MeetingParams | None = None,
        done: Callable[[int, int], bool] | None = None,
        seed: int = 0,
    ):
        if isinstance(n_agents, bool) or not isinstance(n_agents, int) or n_agents < 2:
            raise ValueError(f"n_agents: expected an int >= 2 (a meeting takes two), got {n_agents!r}")
        params = MeetingParams() if params is None else params
        if not isinstance(params, MeetingParams):
            raise TypeError(f"params: expected a MeetingParams or None, got {type(params).__name__}")
        if done is not None and not callable(done):
            raise TypeError(f"done: expected a callable done(i, j) -> bool or None, got {done!r}")
        self.n, self.p, self.done = int(n_agents), params, done
        self.wander = WanderPolicy(n_agents=self.n, speed=0.6, seed=seed, escape_after=3)
        p = params
        self.picture = TeamPicture(self.n, p.wheel_radius_m, p.axle_length_m, p.dt_s)
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        """Forget every robot's state (call at the env's reset); an int ``seed`` restarts the generators."""
        if seed is not None:
            self.wander.reset(seed)
            self.rng = np.random.default_rng([seed, 1])
        else:
            self.wander.reset()
        n = self.n
        self.picture.reset()
        self.capability: list[Capability] = [CAPABLE] * n
        self.rows: list[Sequence[float]] | None = None  # the team's last observations (its messages)
        self.target: list[int | None] = [None] * n
        self.steps = [0] * n
        self.spin_sign = [1.0 if self.rng.random() < 0.5 else -1.0 for _ in range(n)]
        self.holds_completed = [0] * n  # holds ended by the callback (or by the time-out without one)
        self.sizing_left = [0] * n  # meetings at the sizing gap this robot still asks for
        self.sized = [0] * n  # its meetings at the sizing gap that read above 0 (enough: it asks no more)
        self.sonar_history = [deque(maxlen=self.p.meeting_readings) for _ in range(n)]  # the last readings
        self.blink = [0] * n  # steps left turning off the partner, so that layer 2 counts the next test anew
        self.relocate = [0] * n  # steps left circling the partner after an obstructed test at the sizing gap
        self.obstructed = [0] * n  # its obstructed tests at the sizing gap
        self.last_test: list[tuple[int | None, int]] = [(None, 0)] * n  # (partner, step) of its last completed test
        self.at_sizing_gap: list[tuple[int | None, int]] = [(None, 0)] * n  # (partner, step) arrived at the sizing gap
        self.explore = [_SCAN] * n
        self.scan_left = [0] * n
        self.scan: list[list[tuple[float, float]]] = [[] for _ in range(n)]  # (heading, sonar) of the scan
        self.leg = [(0.0, 0.0)] * n  # exploring: the leg's heading (deg) and metres left
        self.chase: list[tuple[int | None, float, int]] = [(None, 0.0, 0)] * n  # (peer, nearest gap, steps since)
        self.detour = [0] * n  # steps left passing an obstacle on the way to a peer out of view
        self.detour_sign = [1.0] * n
        self.front_phase = [_LINE] * n  # meeting a partner that cannot turn: to its axis, or in along it
        self.front_axis: list[tuple[int | None, float]] = [(None, 0.0)] * n  # (partner, its axis in i's frame, deg)

    # ------------------------------------------------------------------ the team's messages
    def observe_team(
        self,
        rows: Sequence[Sequence[float]],
        capability: Sequence[Capability] | None = None,
        commands: Sequence[Sequence[float]] | None = None,
    ) -> None:
        """Every robot's observation of this step (rows starting with the core layout, robot i in
        row i) and, optionally, what each can do and the wheel commands each was given for the step
        (normalised, (n, 2) or wider: the first two entries; for its odometry): call once per step
        before the robots act."""
        caps = [CAPABLE] * self.n if capability is None else list(capability)
        self.capability = caps
        if isinstance(rows, np.ndarray) and rows.ndim == 2:  # the picture reads the array as it is
            self.rows, table = rows.tolist(), rows
        else:
            self.rows = [r.tolist() if isinstance(r, np.ndarray) else list(r) for r in rows]
            table = self.rows
        for i, r in enumerate(self.rows):
            self.sonar_history[i].append(float(r[4]))
        rad_s = None
        if commands is not None:  # the same products as float(c[0]) * unit, one robot at a time
            rad_s = np.asarray(commands, dtype=np.float64)[:, :2] * self.p.max_wheel_speed_rad_s
        self.picture.update(table, [c.sonar for c in caps], rad_s)

    def completed(self, i: int, j: int, obs: Sequence[float]) -> None:
        """Robot i's meeting with j completed at this step (its observation ``obs``): a sonar clipped
        at 0 m after a close meeting asks for meetings at the sizing gap; one there counts down."""
        sizing = self.sizing_left[i] > 0 or self.sizing_left[j] > 0
        clipped = min(self.sonar_history[i], default=float(obs[4])) <= 0.0  # in the meeting's last readings
        if not sizing and clipped and self.sized[i] < self.p.sizing_meetings:
            self.sizing_left[i] = self.p.sizing_meetings
        elif self.sizing_left[i] > 0 and self._obstructed(j, i):  # void in layer 2: test along another line
            self.obstructed[i] += 1
            if self.obstructed[i] >= self.p.sizing_obstructed_max:
                self.sizing_left[i], self.sized[i] = 0, self.p.sizing_meetings
            else:
                self.relocate[i] = self.obstructed[i] * self.p.sizing_relocate_steps
        elif self.sizing_left[i] > 0:
            self.sizing_left[i] -= 1
            self.sized[i] += not clipped  # one that read above 0 throughout: it sizes the offset
        if self.sizing_left[i] > 0 or self.sizing_left[j] > 0:  # another test at the sizing gap: part first
            self.blink[i] = self.p.blink_steps
        self.last_test[i] = (j, self.steps[i])
        self.at_sizing_gap[i] = (None, 0)

    def _obstructed(self, j: int, i: int) -> bool:
        """Robot j's sonar (by radio) reads well below its camera's gap to robot i: something stands
        between them, and layer 2 does not count such a test (``CoopParams.obstruction_margin_m``)."""
        if self.rows is None:
            return False
        row = self.rows[j]
        k = (i - j - 1) % self.n
        if row[5 + 3 * k] <= 0.5:
            return False
        return float(row[4]) < float(row[7 + 3 * k]) - 2.0 * self.p.body_radius_m - self.p.obstruction_m

    # ------------------------------------------------------------------ helpers
    def _peers(self, i: int, obs: np.ndarray) -> dict[int, tuple[float, float]]:
        """{peer robot index: (bearing_deg, gap_m)} for the peers in view; the gap from the camera's range."""
        out = {}
        two_r = 2.0 * self.p.body_radius_m
        for k in range(self.n - 1):
            if obs[5 + 3 * k] > 0.5:
                out[(i + 1 + k) % self.n] = (float(obs[6 + 3 * k]), float(obs[7 + 3 * k]) - two_r)
        return out

    def _located(self, i: int, peers: dict[int, tuple[float, float]]) -> dict[int, tuple[float, float, bool]]:
        """{peer: (bearing_deg, gap_m, in view)}: the peers in view, then the others where the picture
        places them (estimates younger than ``located_steps``)."""
        out = {j: (b, g, True) for j, (b, g) in peers.items()}
        two_r = 2.0 * self.p.body_radius_m
        for j in range(self.n):
            if j == i or j in out:
                continue
            loc = self.picture.locate(i, j, self.p.located_steps)
            if loc is not None:
                out[j] = (loc[0], loc[1] - two_r, False)
        return out

    def sonar_ok(self, i: int) -> bool:
        """Robot i may steer by its sonar: the FDI layers have not found it suspect or faulty and its
        reading is not frozen (:class:`~coopfdi_env.control.team.TeamPicture`)."""
        return self.capability[i].sonar and not self.picture.sonar_frozen(i)

    def _pair_gap(self, i: int, j: int) -> tuple[float, float]:
        """The gap (and its tolerance) robots i and j meet at: the sizing gap while either asks for it."""
        if self.sizing_left[i] > 0 or self.sizing_left[j] > 0:
            return self.p.sizing_gap_m, self.p.sizing_tol_m
        return self.p.distance_m, self.p.distance_tol_m

    def _aim(self, peers: dict, target: int) -> float:
        """The bearing to steer by toward ``target``: its own, or, when a nearer peer stands in the
        way (its disc within ``pass_margin_m`` of the line to the target), past that peer's side
        nearer the target, at most ``detour_deg`` off the target so it stays in the camera's view.
        ``peers`` maps each located peer to (bearing_deg, gap_m, ...)."""
        bearing, gap = peers[target][:2]
        if gap <= self.p.pass_within_m:  # too near to pass anything: face it
            return bearing
        clear = 2.0 * self.p.body_radius_m + self.p.pass_margin_m
        for k, (b, g, *_) in peers.items():
            centre = g + 2.0 * self.p.body_radius_m
            off = math.radians(b - bearing)
            if k == target or g >= gap or math.cos(off) <= 0.0 or centre * abs(math.sin(off)) >= clear:
                continue
            side = 1.0 if bearing >= b else -1.0
            past = b + side * math.degrees(math.asin(min(1.0, clear / centre)))
            return bearing + min(max(past - bearing, -self.p.detour_deg), self.p.detour_deg)
        return bearing

    def _turn(self, bearing_deg: float) -> float:
        """Turn command (right wheel +, left wheel -) that turns CCW for a positive bearing."""
        return min(max(self.p.turn_gain_per_deg * bearing_deg, -self.p.max_turn), self.p.max_turn)

    @staticmethod
    def _wheels(forward: float, turn: float) -> np.ndarray:
        # clipped before the float32 rounding, which gives the same numbers (rounding is monotonic
        # and keeps -1 and 1); min and max of floats cost less than np.clip here
        return np.array([min(max(forward + turn, -1.0), 1.0), min(max(forward - turn, -1.0), 1.0)], np.float32)

    def _scan_length(self) -> int:
        """A scan's steps: a full turn and a random part of another, so that what follows sets off in
        a new direction (a robot pinned against a pillar by a sonar that cannot see it gets free)."""
        return self.p.scan_steps + int(self.rng.integers(0, self.p.scan_steps // 2 + 1))

    def _close_in(
        self, bearing: float, gap: float, distance: float | None = None, tol: float | None = None
    ) -> tuple[np.ndarray, bool]:
        """One step toward the peer at ``bearing`` and camera ``gap``: (wheels, arrived).

        Turns toward the peer and, while it is within ``drive_within_deg`` of the heading, drives
        to ``distance`` (default ``distance_m``; ``approach_gain`` per metre of error: briskly while
        far, slowly near, back when too near). Arrived when the gap is within ``tol`` (default
        ``distance_tol_m``) and the bearing within ``align_deg``.
        """
        p = self.p
        distance = p.distance_m if distance is None else distance
        tol = p.distance_tol_m if tol is None else tol
        error = gap - distance
        if abs(error) <= tol and abs(bearing) <= p.align_deg:
            return self._wheels(0.0, 0.0), True
        forward = 0.0
        if abs(bearing) < p.drive_within_deg and abs(error) > 0.5 * tol:
            forward = math.copysign(min(p.speed, max(0.08, p.approach_gain * abs(error))), error)
        return self._wheels(forward, self._turn(bearing)), False

    def _drive(self, bearing: float, distance_m: float) -> np.ndarray:
        """Toward a point ``distance_m`` away at ``bearing`` (deg), seen or not: turn, then drive
        while it lies within ``drive_within_deg`` (briskly while far)."""
        p = self.p
        forward = 0.0
        if abs(bearing) < p.drive_within_deg:
            forward = min(p.speed, max(0.15, p.approach_gain * distance_m))
        return self._wheels(forward, min(max(p.turn_gain_per_deg * bearing, -p.scan_turn), p.scan_turn))

    def _meet(self, i: int, j: int, located: dict, obs: Sequence[float]) -> tuple[np.ndarray, bool]:
        """Robot i's step toward meeting j, which ``located`` holds: (wheels, arrived at the hold)."""
        wheels, arrived = self._reach(i, j, located, obs)
        if not self._facing_at_sizing_gap(i, j, located):
            self.at_sizing_gap[i] = (None, 0)
        elif self.at_sizing_gap[i][0] != j:
            self.at_sizing_gap[i] = (j, self.steps[i])
        elif self.steps[i] - self.at_sizing_gap[i][1] >= self.p.sizing_wait_steps:  # no test there: ask no more
            for k in (i, j):
                if self.sizing_left[k] > 0:
                    self.sizing_left[k], self.sized[k] = 0, self.p.sizing_meetings
            self.at_sizing_gap[i] = (None, 0)
        return wheels, arrived

    def _facing_at_sizing_gap(self, i: int, j: int, located: dict) -> bool:
        """A sizing pair in the geometry layer 2 tests it in: each in the other's view within
        ``drive_within_deg / 2`` (7.5 deg), the gap within twice ``sizing_tol_m`` of ``sizing_gap_m``."""
        if self.sizing_left[i] == 0 and self.sizing_left[j] == 0:
            return False
        bearing, gap, seen = located[j]
        back = self._sighting(j, i)
        square = self.p.drive_within_deg / 2.0
        return (
            seen
            and back is not None
            and abs(bearing) <= square
            and abs(back) <= square
            and abs(gap - self.p.sizing_gap_m) <= 2.0 * self.p.sizing_tol_m
        )

    def _reach(self, i: int, j: int, located: dict, obs: Sequence[float]) -> tuple[np.ndarray, bool]:
        """``_meet``'s way to the hold, at the pair's gap: (wheels, arrived)."""
        p = self.p
        bearing, gap, seen = located[j]
        distance, tol = self._pair_gap(i, j)
        partner, when = self.last_test[i]
        if partner == j and self.steps[i] - when >= p.retest_steps:  # still at it: part, and test again
            self.blink[i], self.last_test[i] = p.blink_steps, (j, self.steps[i])
        if self.relocate[i] > 0 and self.capability[i].drives:  # round the partner, to test along another line
            self.relocate[i] -= 1
            side = 90.0 if self.obstructed[i] % 2 else -90.0
            return self._drive(bearing + side, gap), False
        if self.blink[i] > 0:  # off the partner's bearing for a moment: the pair parts, then meets again
            self.blink[i] -= 1
            return self._wheels(0.0, p.max_turn), False
        if not self.capability[j].turns:
            return self._front(i, j, located, distance, tol, obs)
        aim = self._aim(located, j)
        if not seen:  # where the picture puts it, passing the robots in the way and round obstacles
            last, best, since = self.chase[i]
            if last != j or gap < best - p.progress_m:
                self.chase[i] = (j, gap, 0)
            else:
                self.chase[i] = (j, best, since + 1)
            there = gap < p.distance_m and abs(bearing) < p.drive_within_deg
            if there or since >= p.progress_steps:  # there and nothing in view, or it gets no nearer
                self.picture.forget(i, j)
                self.chase[i] = (None, 0.0, 0)
            return self._toward(i, aim, gap, obs), False
        wheels, arrived = self._close_in(aim, gap, distance, tol)
        return wheels, arrived and aim == bearing

    def _toward(self, i: int, bearing: float, gap: float, obs: Sequence[float]) -> np.ndarray:
        """Toward a point at ``bearing`` and ``gap`` (a peer out of view where the picture puts it, or
        the point in front of a partner that cannot turn): ahead, unless the (trusted) sonar sees
        something nearer on the way, which the robot then passes on one side (``detour_steps`` of
        driving twice ``detour_deg`` off the line)."""
        p = self.p
        if self.detour[i] > 0:
            self.detour[i] -= 1
            return self._drive(bearing + self.detour_sign[i] * 2.0 * p.detour_deg, gap)
        sonar = float(obs[4])
        if self.sonar_ok(i) and abs(bearing) < p.drive_within_deg and sonar < p.explore_stop_m and gap > sonar + 0.2:
            self.detour[i] = p.detour_steps
            self.detour_sign[i] = 1.0 if bearing >= 0.0 else -1.0
            return self._drive(bearing + self.detour_sign[i] * 2.0 * p.detour_deg, gap)
        return self._drive(bearing, gap)

    def _sighting(self, j: int, i: int) -> float | None:
        """Robot j's camera bearing of robot i (told by radio), None when j does not see i."""
        if self.rows is None:
            return None
        row = self.rows[j]
        k = (i - j - 1) % self.n
        return float(row[6 + 3 * k]) if row[5 + 3 * k] > 0.5 else None

    def _front(
        self, i: int, j: int, located: dict, distance: float, tol: float, obs: Sequence[float]
    ) -> tuple[np.ndarray, bool]:
        """Meeting a partner j that cannot turn: to the point on its axis ``front_clear_m`` beyond the
        meeting gap (round what the sonar sees on the way, as :meth:`_toward`), then in along the
        axis (the module docstring); (wheels, arrived)."""
        p = self.p
        bearing, gap, seen = located[j]
        back = self._sighting(j, i)  # 0 on j's axis
        mine = self.picture.heading(i)
        if seen and back is not None and mine is not None:  # j's axis from the two cameras alone
            self.front_axis[i] = (j, mine + bearing + 180.0 - back)
        axis = self.front_axis[i][1] if self.front_axis[i][0] == j else None
        if axis is None and self.picture.compass_ok[j]:
            axis = self.picture.heading(j)  # j's compass, by radio (i's own frame may have drifted a little)
        # the partner's camera must see this robot fill its sonar cone too (the close meeting's
        # condition, CoopParams.cone_fill, at 0.6 here): at the close gap within about 1.5 deg
        close = distance < p.sizing_gap_m
        square = p.front_align_deg if close else p.drive_within_deg / 2.0  # layer 2's 7.5 deg at the sizing gap
        reline = p.front_reline_deg if close else 1.5 * square
        if self.front_phase[i] == _IN:
            if not seen or back is None or abs(back) > reline:
                self.front_phase[i] = _LINE
            elif abs(back) > square and gap < distance + p.front_reach_m:
                self.front_phase[i] = _LINE  # there but off the axis: out again and back in
            else:
                aim = bearing  # at the gap: face the partner squarely; before it, steer onto its axis
                if abs(gap - distance) > tol:
                    aim += min(max(p.axis_gain * back, -p.detour_deg), p.detour_deg)
                wheels, arrived = self._close_in(aim, gap, distance, tol)
                slow = min(1.0, p.front_speed / max(abs(float(wheels[0]) + float(wheels[1])) / 2.0, 1e-9))
                wheels = self._wheels(
                    (float(wheels[0]) + float(wheels[1])) / 2.0 * slow, (float(wheels[0]) - float(wheels[1])) / 2.0
                )
                return wheels, arrived and abs(back) <= square and abs(bearing) <= p.align_deg
        v = self.picture.vector(i, j)
        if axis is None or v is None or mine is None:  # nothing to plan by: face it where it is
            return self._wheels(0.0, self._turn(bearing)), False
        a = math.radians(axis)
        ux, uy = math.cos(a), math.sin(a)
        reach = distance + 2.0 * p.body_radius_m + (p.front_clear_m if close else 0.0)
        tx, ty = v[0] + reach * ux, v[1] + reach * uy  # the point on j's axis, from robot i
        if math.hypot(tx, ty) < p.front_reach_m:
            self.front_phase[i] = _IN
            return self._wheels(0.0, self._turn(bearing)), False
        if -v[0] * ux - v[1] * uy < 0.0:  # behind j: first beside it, clear of its disc
            side = 1.0 if (ux * -v[1] - uy * -v[0]) >= 0.0 else -1.0  # which side of j's axis i is on
            off = 2.5 * p.body_radius_m
            tx, ty = v[0] - side * off * uy, v[1] + side * off * ux
        to = (math.degrees(math.atan2(ty, tx)) - mine + 180.0) % 360.0 - 180.0
        if seen and abs(to) > 180.0 - p.drive_within_deg:  # straight behind: back up, the partner kept in view
            behind = (to + 360.0) % 360.0 - 180.0
            return self._wheels(
                -min(p.speed, max(0.15, p.approach_gain * math.hypot(tx, ty))), self._turn(behind)
            ), False
        return self._toward(i, to, math.hypot(tx, ty), obs), False

    def _explore(self, i: int, obs: Sequence[float]) -> np.ndarray:
        """Robot i's step of exploring for peers (module docstring, ``search``)."""
        p = self.p
        trusted = self.sonar_ok(i)
        heading = self.picture.heading(i)
        heading = float(obs[3]) if heading is None else heading
        if self.explore[i] == _GO:
            direction, left = self.leg[i]
            to = (direction - heading + 180.0) % 360.0 - 180.0
            moved = abs(p.wheel_radius_m * (float(obs[0]) + float(obs[1])) / 2.0 * p.dt_s)
            left -= moved
            self.leg[i] = (direction, left)
            if left > 0.0 and not (trusted and float(obs[4]) < p.explore_stop_m and abs(to) < p.drive_within_deg):
                return self._drive(to, left)
            self.explore[i], self.scan_left[i], self.scan[i] = _SCAN, self._scan_length(), []
        if self.scan_left[i] <= 0:
            self.scan_left[i], self.scan[i] = self._scan_length(), []
        self.scan_left[i] -= 1
        if trusted:
            self.scan[i].append((heading, float(obs[4])))
        if self.scan_left[i] <= 0 and not trusted:  # no sonar to go by: a blind leg, a random way
            self.explore[i] = _GO
            self.leg[i] = (float(self.rng.uniform(0.0, 360.0)), p.explore_blind_m)
        elif self.scan_left[i] <= 0 and self.scan[i]:
            x = sum(d * math.cos(math.radians(h)) for h, d in self.scan[i]) / len(self.scan[i])
            y = sum(d * math.sin(math.radians(h)) for h, d in self.scan[i]) / len(self.scan[i])
            length = math.hypot(x, y)
            self.explore[i] = _GO
            if length >= p.explore_min_m:
                self.leg[i] = (math.degrees(math.atan2(y, x)), min(2.0 * length, p.explore_leg_m))
            else:  # open all round, and still nobody in view (a pillar between): the longest reading's way
                far = max(self.scan[i], key=lambda hd: hd[1])
                self.leg[i] = (far[0], p.explore_blind_m)
        return self._wheels(0.0, self.spin_sign[i] * p.scan_turn)

    # ------------------------------------------------------------------ the behaviour
