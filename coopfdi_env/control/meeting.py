"""A scripted meeting behaviour: find a peer, face it close up, hold until the check completes, move on.

The cooperative FDI layer (paper section 4) tests sonars and compasses only while two robots
meet. ``MeetingPolicy`` makes the team do that, closed loop, from the robots' own observations
and what they tell each other (any coopfdi team env, wrapped or not, whose observation starts
with the core layout):

| index | used as |
|---|---|
| 0, 1 | encoders: odometry, for where the peers are between sightings |
| 3 | compass heading, deg: the frame the robots share |
| 4 | sonar distance ahead, m (only to explore without bumping into things, while it is trusted) |
| 5 + 3k, 6 + 3k, 7 + 3k | peer k in view (0/1), its bearing (deg, CCW positive), the camera's range to its centre (m); robot i's peer k is robot (i + 1 + k) mod n |

It is built for the close-range meeting of ``CooperativeFDI`` (``meeting="close"``, the
default): a meeting starts only when each robot sees the other fill its sonar cone, which at the
robots' size (``cone_fill`` 0.6) means a gap under 0.26 m face to face, under 0.16 m at 2° off. The approach is
driven by the **camera's range**, never by the sonar: the sonar is one of the sensors under
test, and a faulty one must not decide where the test is made.

**What the team shares.** Called with every robot's observation of a step (``policy(observations)``,
or :meth:`MeetingPolicy.observe_team` first), the behaviour keeps a
:class:`~coopfdi_env.control.team.TeamPicture`: where each robot's peers are, from every robot's
camera and odometry (the robots' radio). A peer out of view is approached where the picture puts
it, passing the robots in the way. ``observe_team(rows, capability)`` also takes what the FDI
layers say each robot can do (:class:`~coopfdi_env.control.team.Capability`):

* a partner that **cannot turn** (both wheels stuck, by its layer 1) is met at its front: the
  mobile robot drives to a point on the partner's axis (its heading from its compass message),
  then in along the axis, steering by the partner's camera bearing of it (told by radio) until
  both face each other squarely;
* a robot whose **sonar** is suspect or faulty does not steer by it: it explores by scanning
  with its camera in place, and lets the others come;
* a robot whose **compass** reading is frozen turns its headings from its wheels (the picture's docstring).

**Sizing a sonar.** A robot whose own sonar reads 0 m when a close meeting completes has a
negative offset larger than the gap (or is stuck at 0): the reading was clipped and sizes
nothing (layer 2 keeps an upper bound and asks for a test at a longer gap,
``CooperativeDiagnoser.needs_sizing``). Its next ``sizing_meetings`` meetings are held
``sizing_gap_m`` apart, where an offset up to about minus that gap still reads above 0.

Per robot, a small state machine (its settings, in ``MeetingParams``, named in backquotes):

* ``search``: no eligible peer in view or in the picture: **explore**. A full scan on the spot
  (``scan_steps`` and a random part of half as many again) records the sonar against the heading;
  the mean of the readings as vectors points to open space (toward the middle of the arena), and
  the robot drives that way up to ``explore_leg_m`` (twice the vector's length), stopping short
  of what the sonar sees, then scans again. Near the middle (the vector shorter than
  ``explore_min_m``), or with its sonar not trusted, it scans on the spot. Eligible: a peer this
  robot has not met in this cycle.
* ``approach``: an eligible peer is located; the one with the lowest index among those in view
  (else the nearest in the picture) becomes the target (every robot choosing by the same order, three robots never end up each waiting for the next
  in a cycle, as "the peer nearest to my heading" lets them). The robot turns toward it and drives while it is
  roughly ahead, by the camera's gap estimate (range minus the two radii, ``body_radius_m``), to
  ``distance_m``: briskly while far, slowly near, back when too near. Both robots of the pair drive
  to the same gap, so a robot that cannot drive (a stuck wheel) need only turn to face its peer.
  Arrived (the gap within ``distance_tol_m`` and the bearing within ``align_deg``): ``hold``. Lost from view for
  ``lost_steps`` where the picture puts it: back to ``search``; not arrived after ``approach_steps``: give this peer up for
  now, as if met.
* ``hold``: keep facing the peer (turn when |bearing| > ``align_deg``) and keep the gap (creep
  when it is off by more than ``distance_tol_m``), until ``done(i, target)`` says the meeting
  completed, or the robot's patience runs out: ``hold_steps`` and, with a ``done`` callback, a
  random part of half as many again (unanswered, the peer faces someone else: three robots can
  each face the next in a ring, and the random patience lets one of them give up first, turn to
  the robot facing it, and meet). The peer out of view for ``lost_steps``: over. Either way the
  peer then counts as met (for this cycle).
* ``leave``: back off for ``back_steps``, then spin away for ``spin_away_steps``: the diagnoser
  counts one test per meeting until the pair separates, so leaving is also what makes the next
  meeting possible. Then ``search`` again.

Rotation: after a hold with a peer the robot counts it as *met* and ignores it while it looks for
the others; once it has met every peer the cycle starts again (with the last one still ignored,
so that a pair does not meet twice in a row; with two robots, nobody). So each robot meets all
its peers in turn, and the pairs rotate. Without a ``done`` callback a robot cannot tell a
completed meeting from a peer that faced someone else, and counts both as met: three robots in a
tight triangle can then cycle through two of the pairs (tests/control/test_meeting.py, seed 4).

While approaching, a nearer peer in the way (by the camera, or the picture) is passed on the side nearer the
target, instead of being pushed and faced at close range.

Deterministic given ``seed`` (the exploration's scan lengths and the spin directions draw from it). ``done``
example, with the CooperativeFDI wrapper's diagnoser::

    diag = coopfdi_env.wrappers.find_diagnoser(env)
    policy = MeetingPolicy(done=lambda i, j: any(set(m.robots) == {i, j} for m in diag.last_meetings))

The closed-loop layer-2 campaign of ``coopfdi reproduce`` (:func:`coopfdi_env.runner.layer2.layer2_closed_run`)
drives the team with it and measures what it costs and what it finds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from coopfdi_env._checks import positive_fields

from .team import CAPABLE, Capability, TeamPicture
from .wander import WanderPolicy

SEARCH, APPROACH, HOLD, LEAVE = "search", "approach", "hold", "leave"
_SCAN, _GO = "scan", "go"


@dataclass(frozen=True)
class MeetingParams:
    """The behaviour's settings (units in the names; steps are control steps of 0.1 s)."""

    distance_m: float = 0.18
    """Gap to meet at, front to front, by the camera's range: near enough that the peer fills the
    sonar cone (the close-range meeting's condition: at ``cone_fill`` 0.6 a gap up to 0.20 m with
    the bearing within 1 deg), far enough that a negative sonar offset of 3 D_THs (0.15 m) still
    reads above 0. Both robots of a pair drive to it, so either closes the gap when the other
    cannot drive (a stuck wheel)."""
    distance_tol_m: float = 0.02
    """Arrived when the camera's gap is within this of ``distance_m``."""
    sizing_gap_m: float = 0.7
    """Gap to meet at while a robot of the pair has a sonar to size (see the module docstring): in
    the paper's geometry (layer 2 accepts 0.3-1.5 m for such a pair), past the task's largest
    negative offset (0.5 m) by several sonar sigmas."""
    sizing_tol_m: float = 0.04
    """Arrived at ``sizing_gap_m`` within this."""
    sizing_meetings: int = 2
    """Meetings at ``sizing_gap_m`` a robot asks for once its sonar read 0 m in a close meeting:
    layer 2 sizes an offset from two consistent tests."""
    align_deg: float = 1.0
    """Facing the peer: |bearing| within this."""
    hold_steps: int = 30
    """Steps to hold facing an unanswering peer at least (with a ``done`` callback, plus a random part
    of half as many again): the diagnoser's n_readings (5) and room for a late peer."""
    speed: float = 0.9
    """Largest forward command, a fraction of the wheel-speed limit."""
    approach_gain: float = 1.5
    """Forward command per metre of gap error while closing in (at least 0.08, at most ``speed``).
    At 1.5 a robot closing alone takes about 3 s over the last 0.1 m (wheels at 0.3 m/s full
    speed); ``HuddlePolicy`` uses 4.0 (``coopfdi_env.control.huddle.HUDDLE_APPROACH``)."""
    turn_gain_per_deg: float = 1.0 / 40.0
    """Turn command per degree of bearing error."""
    max_turn: float = 0.3
    """Largest turn command while facing a peer."""
    drive_within_deg: float = 15.0
    """The robot drives toward the peer only while |bearing| is within this (else it turns first)."""
    scan_steps: int = 35
    """Steps of a scanning spin (a full turn at ``scan_turn``), and a random part of half as many again."""
    lost_steps: int = 10
    """Steps the target may be out of view (holding), or out of view where the picture puts it
    (approaching), before it counts as lost."""
    approach_steps: int = 150
    """An approach that has not reached a hold by then gives the peer up (as if met)."""
    back_steps: int = 2
    """Steps backing off after a hold (the pair then separates, so the diagnoser may count it again)."""
    spin_away_steps: int = 2
    """Steps turning away after backing off."""
    scan_turn: float = 0.5
    """Turn command of the scanning spin."""
    located_steps: int = 150
    """A peer the picture placed within this many steps is approached where it is placed; older
    estimates are explored for."""
    explore_min_m: float = 0.3
    """Exploring: the scan's mean reading vector shorter than this means open space all round (the
    middle of the arena): scan on the spot."""
    explore_leg_m: float = 1.5
    """Exploring: the longest drive between two scans."""
    explore_stop_m: float = 0.35
    """Exploring: a leg ends when the (trusted) sonar reads less than this."""
    axis_gain: float = 1.5
    """Meeting a partner that cannot turn: the steer off its bearing per degree of the partner's
    camera bearing of this robot (which is 0 on the partner's axis)."""
    front_clear_m: float = 0.4
    """Meeting a partner that cannot turn from beside or behind it: first to the point this far
    beyond the meeting gap on its axis."""
    body_radius_m: float = 0.10
    """The robots' radius (RobotParams.body_radius_m): the camera ranges a peer's centre."""
    wheel_radius_m: float = 0.03
    """The wheels' radius (RobotParams.wheel_radius_m), for odometry."""
    axle_length_m: float = 0.16
    """The axle's length (RobotParams.axle_length_m), for a turn from the wheels."""
    dt_s: float = 0.1
    """The control step, s."""
    pass_margin_m: float = 0.05
    """A nearer peer whose disc comes within this of the line to the target is in the way: the
    approach steers past it (else the robot would push it, and face it at close range: a meeting
    with the wrong peer)."""
    detour_deg: float = 25.0
    """The largest steer off the target's bearing when passing a peer (the camera sees +-30 deg)."""
    detour_steps: int = 12
    """Steps of driving twice ``detour_deg`` off the line to a peer out of view, when the sonar sees
    something nearer than the peer on the way."""

    def __post_init__(self) -> None:
        positive_fields(self)
        for name, tol in (("distance_m", "distance_tol_m"), ("sizing_gap_m", "sizing_tol_m")):
            if getattr(self, tol) >= getattr(self, name):
                raise ValueError(
                    f"MeetingParams.{tol}: expected less than {name} ({getattr(self, name)!r}), got {getattr(self, tol)!r}"
                )


class MeetingPolicy:
    """Scripted meetings for ``n_agents`` robots; see the module docstring.

    ``act(i, obs)`` gives robot i's normalised wheel commands ``[right, left]`` (float32);
    calling the policy with a PettingZoo observation dict gives the actions dict (after
    :meth:`observe_team` with every robot's observation). ``done(i, j)`` (optional) says whether
    robot i's meeting with robot j has just completed.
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
        self.wander = WanderPolicy(n_agents=self.n, speed=0.6, seed=seed)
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
        self.mode = [SEARCH] * n
        self.target: list[int | None] = [None] * n
        self.lost = [0] * n
        self.last_bearing = [0.0] * n
        self.met: list[set[int]] = [set() for _ in range(n)]
        self.steps = [0] * n
        self.spin_sign = [1.0 if self.rng.random() < 0.5 else -1.0 for _ in range(n)]
        self.timer = [self.p.scan_steps] * n  # steps left in the current approach / hold / leave
        self.holds_completed = [0] * n  # holds ended by the callback (or by the time-out without one)
        self.sizing_left = [0] * n  # meetings at the sizing gap this robot still asks for
        self.explore = [_SCAN] * n
        self.scan_left = [0] * n
        self.scan: list[list[tuple[float, float]]] = [[] for _ in range(n)]  # (heading, sonar) of the scan
        self.leg = [(0.0, 0.0)] * n  # exploring: the leg's heading (deg) and metres left
        self.detour = [0] * n  # steps left passing an obstacle on the way to a peer out of view
        self.detour_sign = [1.0] * n

    # ------------------------------------------------------------------ the team's messages
    def observe_team(self, rows: Sequence[Sequence[float]], capability: Sequence[Capability] | None = None) -> None:
        """Every robot's observation of this step (rows starting with the core layout, robot i in
        row i) and, optionally, what each can do: call once per step before the robots act."""
        caps = [CAPABLE] * self.n if capability is None else list(capability)
        self.capability = caps
        self.rows = [r.tolist() if isinstance(r, np.ndarray) else list(r) for r in rows]
        self.picture.update(self.rows)

    def completed(self, i: int, j: int, obs: Sequence[float]) -> None:
        """Robot i's meeting with j completed at this step (its observation ``obs``): a sonar clipped
        at 0 m after a close meeting asks for meetings at the sizing gap; one there counts down."""
        sizing = self.sizing_left[i] > 0 or self.sizing_left[j] > 0
        if not sizing and float(obs[4]) <= 0.0:
            self.sizing_left[i] = self.p.sizing_meetings
        elif self.sizing_left[i] > 0:
            self.sizing_left[i] -= 1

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
            loc = self.picture.locate(i, j)
            if loc is not None and loc[2] <= self.p.located_steps:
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

    def _finish_hold(self, i: int) -> None:
        target = self.target[i]
        self.met[i].add(target)
        if len(self.met[i]) >= self.n - 1:  # met everyone: a new cycle, the last peer still skipped
            self.met[i] = {target} if self.n > 2 else set()
        self.holds_completed[i] += 1
        self.mode[i], self.target[i], self.timer[i] = LEAVE, None, self.p.back_steps + self.p.spin_away_steps
        self.spin_sign[i] = 1.0 if self.rng.random() < 0.5 else -1.0

    def _scan_length(self) -> int:
        """A scan's steps: a full turn and a random part of another, so that what follows sets off in
        a new direction (a robot pinned against a pillar by a sonar that cannot see it gets free)."""
        return self.p.scan_steps + int(self.rng.integers(0, self.p.scan_steps // 2 + 1))

    def _start_search(self, i: int) -> None:
        self.mode[i], self.target[i] = SEARCH, None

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
        bearing, gap, seen = located[j]
        distance, tol = self._pair_gap(i, j)
        if not self.capability[j].turns:
            return self._front(i, j, located, distance, tol)
        aim = self._aim(located, j)
        if not seen:  # where the picture puts it, passing the robots in the way and round obstacles
            return self._unseen(i, aim, gap, obs), False
        wheels, arrived = self._close_in(aim, gap, distance, tol)
        return wheels, arrived and aim == bearing

    def _unseen(self, i: int, bearing: float, gap: float, obs: Sequence[float]) -> np.ndarray:
        """Toward a peer out of view at ``bearing`` and ``gap`` (the picture's): ahead, unless the
        (trusted) sonar sees something nearer on the way, which the robot then passes on one side
        (``detour_steps`` of driving ``detour_deg`` off the line)."""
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

    def _partner_bearing(self, j: int, i: int) -> float | None:
        """Robot j's camera bearing of robot i (by radio), else where j's picture puts i; None if unknown."""
        if self.rows is not None:
            row = self.rows[j]
            k = (i - j - 1) % self.n
            if row[5 + 3 * k] > 0.5:
                return float(row[6 + 3 * k])
        loc = self.picture.locate(j, i)
        return None if loc is None else loc[0]

    def _front(self, i: int, j: int, located: dict, distance: float, tol: float) -> tuple[np.ndarray, bool]:
        """Meeting a partner j that cannot turn: to its front, then in along its axis (module docstring)."""
        p = self.p
        bearing, gap, seen = located[j]
        back = self._partner_bearing(j, i)  # 0 on j's axis
        if seen and back is not None and abs(back) <= p.detour_deg:
            aim = bearing + min(max(p.axis_gain * back, -p.detour_deg), p.detour_deg)
            # misaligned, keep off: the gap it may close to grows with the partner's bearing of it
            target = distance + min(p.front_clear_m, 0.03 * max(0.0, abs(back) - p.align_deg))
            wheels, arrived = self._close_in(aim, gap, target, tol)
            return wheels, arrived and abs(back) <= p.align_deg and abs(bearing) <= p.align_deg
        v, h = self.picture.vector(i, j), self.picture.heading(j)
        mine = self.picture.heading(i)
        if v is None or h is None or mine is None:  # nothing to plan by: face it where it is
            return self._wheels(0.0, self._turn(bearing)), False
        a = math.radians(h)
        ux, uy = math.cos(a), math.sin(a)
        reach = distance + 2.0 * p.body_radius_m + p.front_clear_m
        tx, ty = v[0] + reach * ux, v[1] + reach * uy  # the point on j's axis, from robot i
        if back is not None and abs(back) > 90.0:  # behind j: first beside it, clear of its disc
            side = 1.0 if (ux * -v[1] - uy * -v[0]) >= 0.0 else -1.0  # which side of j's axis i is on
            off = 2.5 * p.body_radius_m
            tx, ty = v[0] - side * off * uy, v[1] + side * off * ux
        to = (math.degrees(math.atan2(ty, tx)) - mine + 180.0) % 360.0 - 180.0
        return self._drive(to, math.hypot(tx, ty)), False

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
        if self.scan_left[i] <= 0 and trusted and self.scan[i]:
            x = sum(d * math.cos(math.radians(h)) for h, d in self.scan[i]) / len(self.scan[i])
            y = sum(d * math.sin(math.radians(h)) for h, d in self.scan[i]) / len(self.scan[i])
            length = math.hypot(x, y)
            if length >= p.explore_min_m:
                self.explore[i] = _GO
                self.leg[i] = (math.degrees(math.atan2(y, x)), min(2.0 * length, p.explore_leg_m))
        return self._wheels(0.0, self.spin_sign[i] * p.scan_turn)

    # ------------------------------------------------------------------ the behaviour
    def act(self, i: int, obs: np.ndarray) -> np.ndarray:
        """Robot i's wheel commands from its own observation ``obs`` (and what the team shared)."""
        peers = self._peers(i, obs)
        self.steps[i] += 1
        mode = self.mode[i]

        if mode == LEAVE:
            self.timer[i] -= 1
            if self.timer[i] <= 0:
                self._start_search(i)
            elif self.timer[i] >= self.p.spin_away_steps:
                return self._wheels(-self.p.speed, 0.0)
            else:
                return self._wheels(0.0, self.spin_sign[i] * self.p.scan_turn)
            mode = SEARCH

        located = self._located(i, peers)
        if mode == SEARCH:
            eligible = [j for j in located if j not in self.met[i]]
            if not eligible:
                return self._explore(i, obs)
            in_view = [j for j in eligible if located[j][2]]
            # the lowest index in view: no cycle of robots waiting for each other; else the nearest placed
            self.target[i] = min(in_view) if in_view else min(eligible, key=lambda j: (located[j][1], j))
            self.mode[i], self.lost[i], self.timer[i] = APPROACH, 0, self.p.approach_steps
            mode = APPROACH

        target = self.target[i]
        loc = located.get(target)
        if loc is None or not loc[2]:  # out of view
            self.lost[i] += 1
            if self.lost[i] > self.p.lost_steps and (mode == HOLD or loc is None or loc[1] < self.p.distance_m):
                if mode == HOLD:
                    self._finish_hold(i)  # the peer left: its meeting is over, or it never came
                else:
                    self._start_search(i)
                return self._wheels(0.0, 0.0)
            if mode == HOLD or loc is None:  # turn back the way it went out of view
                return self._wheels(0.0, math.copysign(0.5 * self.p.max_turn, self.last_bearing[i]))
        else:
            self.lost[i] = 0
            self.last_bearing[i] = loc[0]

        if mode == APPROACH:
            self.timer[i] -= 1
            if self.timer[i] <= 0:  # cannot get there (something in the way): try the others first
                self._finish_hold(i)
                return self._wheels(0.0, 0.0)
            wheels, arrived = self._meet(i, target, located, obs)
            if arrived:
                patience = self.p.hold_steps
                if self.done is not None:
                    patience += int(self.rng.integers(0, self.p.hold_steps // 2 + 1))
                self.mode[i], self.timer[i] = HOLD, patience
            return wheels

        # HOLD: keep facing the peer at the gap until the check completes
        self.timer[i] -= 1
        if self.done is not None and self.done(i, target):
            self.completed(i, target, obs)
            self._finish_hold(i)
            return self._wheels(0.0, 0.0)
        if self.timer[i] <= 0:
            self._finish_hold(i)
            return self._wheels(0.0, 0.0)
        wheels, _ = self._meet(i, target, located, obs)
        return wheels

    def __call__(self, observations: dict) -> dict:
        """Actions for a PettingZoo parallel env's observation dict (agents robot_0, robot_1, ...)."""
        agents = sorted(observations, key=lambda a: int(a.rsplit("_", 1)[1]))
        if len(agents) == self.n:
            self.observe_team([observations[a] for a in agents])
        return {a: self.act(int(a.rsplit("_", 1)[1]), o) for a, o in observations.items()}
