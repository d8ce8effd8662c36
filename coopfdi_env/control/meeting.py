"""A scripted meeting behaviour: find a peer, face it close up, hold until the check completes, move on.

The cooperative FDI layer (paper section 4) tests sonars and compasses only while two robots
meet. ``MeetingPolicy`` makes the team do that, closed loop, from each robot's own observation
only (any coopfdi team env, wrapped or not, whose observation starts with the core layout):

| index | used as |
|---|---|
| 4 | sonar distance ahead, m (only to wander without bumping into things) |
| 5 + 3k, 6 + 3k, 7 + 3k | peer k in view (0/1), its bearing (deg, CCW positive), the camera's range to its centre (m); robot i's peer k is robot (i + 1 + k) mod n |

It is built for the close-range meeting of ``CooperativeFDI`` (``meeting="close"``, the
default): a meeting starts only when each robot sees the other fill its sonar cone, which at the
robots' size (``cone_fill`` 0.6) means a gap under 0.26 m face to face, under 0.16 m at 2° off. The approach is
driven by the **camera's range**, never by the sonar: the sonar is one of the sensors under
test, and a faulty one must not decide where the test is made.

Per robot, a small state machine (its settings, in ``MeetingParams``, named in backquotes):

* ``search``: no eligible peer in view. Turn toward where an eligible peer was last seen (compass
  heading plus camera bearing, within ``recall_steps``); else alternately spin on the spot
  (``scan_steps`` and a random part of half as many again: a scan with the camera that sets off
  in a new direction) and wander (``coopfdi_env.control.wander.WanderPolicy``: ahead, away from
  what the sonar sees, ``wander_steps``). Eligible: a peer this robot has not met in this cycle.
* ``approach``: an eligible peer is in view; the one with the lowest index becomes the target
  (every robot choosing by the same order, three robots never end up each waiting for the next
  in a cycle, as "the peer nearest to my heading" lets them). The robot turns toward it and drives while it is
  roughly ahead, by the camera's gap estimate (range minus the two radii, ``body_radius_m``), to
  ``distance_m``: briskly while far, slowly near, back when too near. Both robots of the pair drive
  to the same gap, so a robot that cannot drive (a stuck wheel) need only turn to face its peer.
  Arrived (the gap within ``distance_tol_m`` and the bearing within ``align_deg``): ``hold``. Lost from view for
  ``lost_steps``: back to ``search``; not arrived after ``approach_steps``: give this peer up for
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

While approaching, a nearer peer in the way (by the camera) is passed on the side nearer the
target, instead of being pushed and faced at close range.

Deterministic given ``seed`` (the wander part and the spin directions draw from it). ``done``
example, with the CooperativeFDI wrapper's diagnoser::

    diag = coopfdi_env.wrappers.find_diagnoser(env)
    policy = MeetingPolicy(done=lambda i, j: any(set(m.robots) == {i, j} for m in diag.last_meetings))

The closed-loop layer-2 campaign of ``coopfdi reproduce`` (:func:`coopfdi_env.runner.layer2.layer2_closed_run`)
drives the team with it and measures what it costs and what it finds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from coopfdi_env._checks import positive_fields

from .wander import WanderPolicy

SEARCH, APPROACH, HOLD, LEAVE = "search", "approach", "hold", "leave"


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
    """Steps of a scanning spin in ``search`` (a full turn at ``scan_turn``)."""
    wander_steps: int = 40
    """Steps of wandering between two scans."""
    lost_steps: int = 10
    """Steps the target may be out of view before it counts as lost."""
    approach_steps: int = 150
    """An approach that has not reached a hold by then gives the peer up (as if met)."""
    back_steps: int = 2
    """Steps backing off after a hold (the pair then separates, so the diagnoser may count it again)."""
    spin_away_steps: int = 2
    """Steps turning away after backing off."""
    scan_turn: float = 0.5
    """Turn command of the scanning spin, and of the turn toward a peer's remembered direction."""
    recall_steps: int = 100
    """A peer seen within this many steps is looked for where it was seen (compass heading plus
    camera bearing, remembered per peer) before the robot scans blindly."""
    body_radius_m: float = 0.10
    """The robots' radius (RobotParams.body_radius_m): the camera ranges a peer's centre."""
    pass_margin_m: float = 0.05
    """A nearer peer whose disc comes within this of the line to the target is in the way: the
    approach steers past it (else the robot would push it, and face it at close range: a meeting
    with the wrong peer)."""
    detour_deg: float = 25.0
    """The largest steer off the target's bearing when passing a peer (the camera sees +-30 deg)."""

    def __post_init__(self) -> None:
        positive_fields(self)
        if self.distance_tol_m >= self.distance_m:
            raise ValueError(
                f"MeetingParams.distance_tol_m: expected less than distance_m ({self.distance_m!r}), "
                f"got {self.distance_tol_m!r}"
            )


class MeetingPolicy:
    """Scripted meetings for ``n_agents`` robots; see the module docstring.

    ``act(i, obs)`` gives robot i's normalised wheel commands ``[right, left]`` (float32);
    calling the policy with a PettingZoo observation dict gives the actions dict. ``done(i, j)``
    (optional) says whether robot i's meeting with robot j has just completed.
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
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        """Forget every robot's state (call at the env's reset); an int ``seed`` restarts the generators."""
        if seed is not None:
            self.wander.reset(seed)
            self.rng = np.random.default_rng([seed, 1])
        else:
            self.wander.reset()
        n = self.n
        self.mode = [SEARCH] * n
        self.target: list[int | None] = [None] * n
        self.lost = [0] * n
        self.last_bearing = [0.0] * n
        self.met: list[set[int]] = [set() for _ in range(n)]
        self.search_phase = ["scan"] * n
        self.seen_deg: list[list[float | None]] = [[None] * n for _ in range(n)]  # peer j's world direction
        self.seen_step = [[-(10**9)] * n for _ in range(n)]
        self.steps = [0] * n
        self.spin_sign = [1.0 if self.rng.random() < 0.5 else -1.0 for _ in range(n)]
        self.timer = [self.p.scan_steps] * n  # steps left in the current search phase / approach / hold / leave
        self.holds_completed = [0] * n  # holds ended by the callback (or by the time-out without one)

    # ------------------------------------------------------------------ helpers
    def _peers(self, i: int, obs: np.ndarray) -> dict[int, tuple[float, float]]:
        """{peer robot index: (bearing_deg, gap_m)} for the peers in view; the gap from the camera's range."""
        out = {}
        two_r = 2.0 * self.p.body_radius_m
        for k in range(self.n - 1):
            if obs[5 + 3 * k] > 0.5:
                out[(i + 1 + k) % self.n] = (float(obs[6 + 3 * k]), float(obs[7 + 3 * k]) - two_r)
        return out

    def _aim(self, peers: dict[int, tuple[float, float]], target: int) -> float:
        """The bearing to steer by toward ``target``: its own, or, when a nearer peer stands in the
        way (its disc within ``pass_margin_m`` of the line to the target), past that peer's side
        nearer the target, at most ``detour_deg`` off the target so it stays in the camera's view."""
        bearing, gap = peers[target]
        clear = 2.0 * self.p.body_radius_m + self.p.pass_margin_m
        for k, (b, g) in peers.items():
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
        """A scan's steps: a full turn and a random part of another, so that the wander after it sets
        off in a new direction (a robot pinned against a pillar by a sonar that cannot see it gets free)."""
        return self.p.scan_steps + int(self.rng.integers(0, self.p.scan_steps // 2 + 1))

    def _start_search(self, i: int) -> None:
        self.mode[i], self.target[i] = SEARCH, None
        self.search_phase[i], self.timer[i] = "scan", self._scan_length()

    def _close_in(self, bearing: float, gap: float) -> tuple[np.ndarray, bool]:
        """One step toward the peer at ``bearing`` and camera ``gap``: (wheels, arrived).

        Turns toward the peer and, while it is within ``drive_within_deg`` of the heading, drives
        to ``distance_m`` (``approach_gain`` per metre of error: briskly while far, slowly near,
        back when too near). Arrived when the gap is within ``distance_tol_m`` and the bearing
        within ``align_deg``.
        """
        p = self.p
        error = gap - p.distance_m
        if abs(error) <= p.distance_tol_m and abs(bearing) <= p.align_deg:
            return self._wheels(0.0, 0.0), True
        forward = 0.0
        if abs(bearing) < p.drive_within_deg and abs(error) > 0.5 * p.distance_tol_m:
            forward = math.copysign(min(p.speed, max(0.08, p.approach_gain * abs(error))), error)
        return self._wheels(forward, self._turn(bearing)), False

    # ------------------------------------------------------------------ the behaviour
    def act(self, i: int, obs: np.ndarray) -> np.ndarray:
        """Robot i's wheel commands from its own observation ``obs``."""
        peers = self._peers(i, obs)
        self.steps[i] += 1
        compass = float(obs[3])
        for j, (bearing, _) in peers.items():
            self.seen_deg[i][j], self.seen_step[i][j] = compass + bearing, self.steps[i]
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

        if mode == SEARCH:
            eligible = {j: s for j, s in peers.items() if j not in self.met[i]}
            if eligible:
                self.target[i] = min(eligible)  # the lowest index: no cycle of robots waiting for each other
                self.mode[i], self.lost[i], self.timer[i] = APPROACH, 0, self.p.approach_steps
                mode = APPROACH
            else:
                recent = [
                    j
                    for j in range(self.n)
                    if j != i and j not in self.met[i] and self.steps[i] - self.seen_step[i][j] <= self.p.recall_steps
                ]
                if recent:  # turn the short way toward where an eligible peer was last seen
                    j = max(recent, key=lambda k: self.seen_step[i][k])
                    error = (self.seen_deg[i][j] - compass + 180.0) % 360.0 - 180.0
                    if abs(error) >= self.p.drive_within_deg:
                        return self._wheels(0.0, math.copysign(self.p.scan_turn, error))
                    self.seen_step[i][j] = -(10**9)  # looked there and it is not in view: search
                self.timer[i] -= 1
                if self.timer[i] <= 0:
                    scan = self.search_phase[i] == "scan"
                    self.search_phase[i] = "wander" if scan else "scan"
                    self.timer[i] = self.p.wander_steps if scan else self._scan_length()
                if self.search_phase[i] == "scan":
                    return self._wheels(0.0, self.spin_sign[i] * self.p.scan_turn)
                return self.wander.act(i, obs)

        target = self.target[i]
        if target not in peers:  # out of view
            self.lost[i] += 1
            if self.lost[i] > self.p.lost_steps:
                if mode == HOLD:
                    self._finish_hold(i)  # the peer left: its meeting is over, or it never came
                else:
                    self._start_search(i)
                return self._wheels(0.0, 0.0)
            # turn back the way it went out of view
            return self._wheels(0.0, math.copysign(0.5 * self.p.max_turn, self.last_bearing[i]))
        self.lost[i] = 0
        bearing, gap = peers[target]
        self.last_bearing[i] = bearing

        if mode == APPROACH:
            self.timer[i] -= 1
            if self.timer[i] <= 0:  # cannot get there (something in the way): try the others first
                self._finish_hold(i)
                return self._wheels(0.0, 0.0)
            aim = self._aim(peers, target)
            wheels, arrived = self._close_in(aim, gap)
            if arrived and aim == bearing:  # not while passing a peer in the way
                patience = self.p.hold_steps
                if self.done is not None:
                    patience += int(self.rng.integers(0, self.p.hold_steps // 2 + 1))
                self.mode[i], self.timer[i] = HOLD, patience
            return wheels

        # HOLD: keep facing the peer at the gap until the check completes
        self.timer[i] -= 1
        if (self.done is not None and self.done(i, target)) or self.timer[i] <= 0:
            self._finish_hold(i)
            return self._wheels(0.0, 0.0)
        wheels, _ = self._close_in(bearing, gap)
        return wheels

    def __call__(self, observations: dict) -> dict:
        """Actions for a PettingZoo parallel env's observation dict (agents robot_0, robot_1, ...)."""
        return {a: self.act(int(a.rsplit("_", 1)[1]), o) for a, o in observations.items()}
