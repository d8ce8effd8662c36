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
robots' size means a gap of about 0.25-0.5 m and a bearing within a few degrees. The approach is
driven by the **camera's range**, never by the sonar: the sonar is one of the sensors under
test, and a faulty one must not decide where the test is made.

Per robot, a small state machine (its settings, in ``MeetingParams``, named in backquotes):

* ``search``: no eligible peer in view. Turn toward where an eligible peer was last seen (compass
  heading plus camera bearing, within ``recall_steps``); else alternately spin on the spot
  (``scan_steps`` and a random part of half as many again: a scan with the camera that sets off
  in a new direction) and wander (``coopfdi_env.control.wander.WanderPolicy``: ahead, away from
  what the sonar sees, ``wander_steps``). Eligible: a peer this robot has not met in this cycle.
* ``approach``: an eligible peer is in view; the nearest to the heading (smallest |bearing|;
  ties to the lower index) becomes the target. The robot turns toward it and drives while it is
  roughly ahead, by the camera's gap estimate (range minus the two radii, ``body_radius_m``), to a
  gap drawn for this approach from ``distance_range_m``: briskly while far, slowly near, back when
  too near. Only the robot of the pair with the lower index sets the gap (the other closes in
  while the gap is beyond the range, then only faces its peer), so the two never chase each
  other's targets. The gap varies from meeting to meeting so that a sonar stuck at some value
  agrees with its peer only by coincidence. Arrived (the gap where it should be and the bearing
  within ``align_deg``): ``hold``. Lost from view for
  ``lost_steps``: back to ``search``; not arrived after ``approach_steps``: give this peer up for
  now, as if met.
* ``hold``: keep facing the peer (turn when |bearing| > ``align_deg``) and keep the gap (creep
  when it is off by more than ``distance_tol_m``), until ``done(i, target)`` says the meeting
  completed, or ``hold_steps`` have passed (without a ``done`` callback the hold always lasts
  ``hold_steps``). The peer out of view for ``lost_steps``: over. Either way the peer then counts
  as met.
* ``leave``: back off for ``back_steps``, then spin away for ``spin_away_steps``: the diagnoser
  counts one test per meeting until the pair separates, so leaving is also what makes the next
  meeting possible. Then ``search`` again.

Rotation: after a hold with a peer the robot counts it as *met* and ignores it while it looks for
the others; once it has met every peer the cycle starts again (with the last one still ignored,
so that a pair does not meet twice in a row; with two robots, nobody). So each robot meets all
its peers in turn, and the pairs rotate.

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

from coopfdi_env._checks import positive_fields, real

from .wander import WanderPolicy

SEARCH, APPROACH, HOLD, LEAVE = "search", "approach", "hold", "leave"


@dataclass(frozen=True)
class MeetingParams:
    """The behaviour's settings (units in the names; steps are control steps of 0.1 s)."""

    distance_range_m: tuple[float, float] = (0.15, 0.25)
    """Gap to meet at, front to front, by the camera's range: drawn anew for every approach from
    this range, near enough that the peer fills the sonar cone (the close-range meeting's
    condition). The gap varies from meeting to meeting so that a sonar stuck at some value reads
    right only by coincidence."""
    distance_tol_m: float = 0.04
    """Arrived when the camera's gap is within this of the drawn gap."""
    align_deg: float = 1.0
    """Facing the peer: |bearing| within this."""
    hold_steps: int = 45
    """Steps to hold facing the peer at most: the diagnoser's n_readings (5) and room for a late peer."""
    speed: float = 0.6
    """Largest forward command, a fraction of the wheel-speed limit."""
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

    def __post_init__(self) -> None:
        rng = self.distance_range_m
        if not (isinstance(rng, tuple) and len(rng) == 2):
            raise TypeError(f"MeetingParams.distance_range_m: expected a (low, high) tuple in m, got {rng!r}")
        lo, hi = (real(v, "MeetingParams.distance_range_m") for v in rng)
        if not 0.0 < lo <= hi:
            raise ValueError(f"MeetingParams.distance_range_m: expected 0 < low <= high, got {rng!r}")
        object.__setattr__(self, "distance_range_m", (lo, hi))
        positive_fields(self, skip=("distance_range_m",))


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
        self.gap_target = [self.p.distance_range_m[0]] * n  # the gap robot i drives to, drawn per approach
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

    def _turn(self, bearing_deg: float) -> float:
        """Turn command (right wheel +, left wheel -) that turns CCW for a positive bearing."""
        return float(np.clip(self.p.turn_gain_per_deg * bearing_deg, -self.p.max_turn, self.p.max_turn))

    @staticmethod
    def _wheels(forward: float, turn: float) -> np.ndarray:
        return np.clip(np.array([forward + turn, forward - turn], dtype=np.float32), -1.0, 1.0)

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

    def _close_in(self, i: int, bearing: float, gap: float) -> tuple[np.ndarray, bool]:
        """One step of robot i toward its target at ``bearing`` and camera ``gap``: (wheels, arrived).

        Turns toward the peer; the robot of the pair with the lower index sets the gap: while the
        peer is within ``drive_within_deg`` of its heading it drives to its drawn gap (briskly while
        far, slowly near, back when too near); the other robot closes in only while the gap is
        beyond the range's top, so that the two do not chase each other's targets. Arrived when the
        gap is where it should be and the bearing is within ``align_deg``.
        """
        p = self.p
        lo, hi = p.distance_range_m
        want = self.gap_target[i] if i < self.target[i] else min(max(gap, lo), hi)
        error = gap - want
        if abs(error) <= p.distance_tol_m and abs(bearing) <= p.align_deg:
            return self._wheels(0.0, 0.0), True
        forward = 0.0
        if abs(bearing) < p.drive_within_deg and abs(error) > 0.5 * p.distance_tol_m:
            forward = math.copysign(min(p.speed, max(0.08, 1.5 * abs(error))), error)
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
                self.target[i] = min(eligible, key=lambda j: (abs(eligible[j][0]), j))
                self.mode[i], self.lost[i], self.timer[i] = APPROACH, 0, self.p.approach_steps
                self.gap_target[i] = float(self.rng.uniform(*self.p.distance_range_m))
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
            wheels, arrived = self._close_in(i, bearing, gap)
            if arrived:
                self.mode[i], self.timer[i] = HOLD, self.p.hold_steps
            return wheels

        # HOLD: keep facing the peer at the gap until the check completes
        self.timer[i] -= 1
        if (self.done is not None and self.done(i, target)) or self.timer[i] <= 0:
            self._finish_hold(i)
            return self._wheels(0.0, 0.0)
        wheels, _ = self._close_in(i, bearing, gap)
        return wheels

    def __call__(self, observations: dict) -> dict:
        """Actions for a PettingZoo parallel env's observation dict (agents robot_0, robot_1, ...)."""
        return {a: self.act(int(a.rsplit("_", 1)[1]), o) for a, o in observations.items()}
