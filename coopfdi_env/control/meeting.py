"""A scripted meeting behaviour: find a peer, face it at a set distance, hold still, move on.

The cooperative FDI layer (paper section 4) tests sonars and compasses only while two robots
meet: each sees the other in its camera, squarely in front, close enough, for the diagnoser's
``n_readings`` steps. ``MeetingPolicy`` makes the team do that, closed loop, from each robot's
own observation only (any coopfdi env, wrapped or not, whose observation starts with the core
layout):

| index | used as |
|---|---|
| 4 | sonar distance ahead, m |
| 5 + 2k, 6 + 2k | peer k in view (0/1), its bearing, deg, CCW positive; robot i's peer k is robot (i + 1 + k) mod n |

Per robot, a small state machine (its settings, in ``MeetingParams``, named in backquotes):

* ``search``: no eligible peer in view. Alternately spin on the spot (a full turn, to scan with
  the camera) and wander (``coopfdi_env.control.wander.WanderPolicy``: ahead, away from what the sonar
  sees). Eligible: a peer this robot has not met in the current cycle (below).
* ``approach``: an eligible peer is in view; the nearest to the heading (smallest |bearing|;
  ties to the lower index) becomes the target. While far, the robot keeps the peer at
  ``offset_deg`` (9 deg) off its heading: just outside the diagnoser's 7.5 deg meeting
  tolerance, so no meeting starts on the way in, yet inside the reach of the sonar cone's
  outermost ray, so the sonar still ranges the peer; it drives by the sonar to ``distance_m``
  (forward when farther, back when nearer). Arrived (within ``distance_tol_m``), it turns to
  face the peer squarely. Meetings therefore happen near, where the sonar cone is narrower than
  the peer and nothing else (a pillar, the third robot) can sit in it nearer than the peer: met
  from afar, one sonar may range a pillar while the other ranges the peer, and the sonar test
  fails although both sensors are healthy. A robot whose own sonar is faulty must still get
  there: a sonar that repeats one value exactly for 3 steps (stuck) or an approach older than
  ``square_after_steps`` also ends the approach, facing the peer where it stands (the healthy
  peer then closes the gap by its own sonar). Lost from view for ``lost_steps`` steps: back to
  ``search``; not there after ``approach_steps``: give this peer up for now, as if met.
* ``hold``: facing the target within ``align_deg``: stand still, correcting the heading only
  when the bearing drifts beyond ``align_deg``. The check needs the peer to face this robot
  too, which this robot cannot see, so it holds for ``hold_steps`` (45: the diagnoser's
  ``n_readings``, 5, plus a margin for a peer that is still turning to arrive and complete the
  meeting), or, with a ``done`` callback, until ``done(i, target)`` says the meeting completed
  if that is sooner. The peer out of view for ``lost_steps``: over. Either way the peer then
  counts as met: three robots each holding for the next one round a cycle would otherwise wait
  for each other for ever.
* ``leave``: back off for ``back_steps`` steps, then spin away for ``spin_away_steps``; the
  diagnoser counts one test per meeting until the pair separates, so leaving is also what makes
  the next meeting possible. Then ``search`` again.

Rotation: after a hold with a peer, the robot counts it as *met* and ignores it while it looks
for the others; once it has met every peer the cycle starts again (with the last one still
ignored, so a pair does not meet twice in a row; with two robots, nobody). So each robot meets
all its peers in turn, and the pairs rotate.

Known limit, measured when written (30 seeds per mode, 60 s, pymunk, ``paper_layer2`` noise,
``done`` callback, default CoopParams): in the open arena 29 of 30 runs per fault end with the
fault isolated and identified (and 29 of 30 healthy runs all ``ok``), 3 of 1,924 healthy
pairwise tests fail; among the default arena's pillars, 25 of 1,560 fail (sonar offsets then
isolate in 18 of 30 runs, healthy runs end all ``ok`` in 26 of 30). A pillar beside the line
between the two robots can sit inside one robot's sonar cone, nearer than the peer, while both
cameras see each other: that robot believes it has arrived, and the two sonars range different
things. Neither robot can tell from its own readings (the camera gives no distance), so the
diagnoser's handshake accepts the meeting. ``coopfdi_env.runner.layer2.layer2_run`` places the robots
instead, clear of pillars, as the paper's campaign assumed.

Deterministic given ``seed`` (the wander part draws from it). ``done`` example, with the
CooperativeFDI wrapper's diagnoser::

    diag = coopfdi_env.wrappers.find_diagnoser(env)
    policy = MeetingPolicy(done=lambda i, j: any(set(m.robots) == {i, j} for m in diag.last_meetings))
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

    distance_m: float = 0.6
    """Gap to hold the peer at, front to front, as the sonar reads it; < the diagnoser's 1.5 m range."""
    distance_tol_m: float = 0.1
    """Arrived when the sonar reads ``distance_m`` within this."""
    align_deg: float = 1.5
    """Facing the peer: |bearing| within this (the sonar's ray pattern favours small misalignments)."""
    hold_steps: int = 45
    """Steps to hold facing the peer: the diagnoser's n_readings (5) plus a margin for a late peer."""
    speed: float = 0.6
    """Largest forward command, a fraction of the wheel-speed limit."""
    turn_gain_per_deg: float = 1.0 / 40.0
    """Turn command per degree of bearing error."""
    max_turn: float = 0.3
    """Largest turn command (also the scanning spin)."""
    offset_deg: float = 9.0
    """Bearing the peer is kept at while approaching: beyond the 7.5 deg meeting tolerance."""
    scan_steps: int = 45
    """Steps of a scanning spin in ``search`` (about a full turn)."""
    wander_steps: int = 25
    """Steps of wandering between two scans."""
    lost_steps: int = 10
    """Steps the target may be out of view before it counts as lost."""
    square_after_steps: int = 150
    """An approach that has not arrived by then faces the peer where it stands."""
    approach_steps: int = 200
    """An approach that has not reached a hold by then gives the peer up (as if met)."""
    back_steps: int = 6
    """Steps backing off after a hold."""
    spin_away_steps: int = 10
    """Steps spinning away after backing off."""
    sonar_range_m: float = 3.0
    """The sonar's maximum (RobotParams.sonar_range_m): a reading there means "nothing ahead"."""

    def __post_init__(self) -> None:
        positive_fields(self)
        if self.distance_m >= 1.5:
            raise ValueError(
                f"MeetingParams.distance_m: expected a gap in (0, 1.5) m (the diagnoser's meeting range), "
                f"got {self.distance_m!r}"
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
        self.squaring = [False] * n
        self.approach_age = [0] * n
        self.still_count = [0] * n
        self.last_sonar = [math.nan] * n
        self.search_phase = ["scan"] * n
        self.spin_sign = [1.0 if self.rng.random() < 0.5 else -1.0 for _ in range(n)]
        self.timer = [self.p.scan_steps] * n  # steps left in the current search phase / approach / hold / leave
        self.holds_completed = [0] * n  # holds ended by the callback (or by the time-out without one)

    # ------------------------------------------------------------------ helpers
    def _peers(self, i: int, obs: np.ndarray) -> dict[int, float]:
        """{peer robot index: bearing_deg} for the peers in view."""
        out = {}
        for k in range(self.n - 1):
            if obs[5 + 2 * k] > 0.5:
                out[(i + 1 + k) % self.n] = float(obs[6 + 2 * k])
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

    def _start_search(self, i: int) -> None:
        self.mode[i], self.target[i] = SEARCH, None
        self.search_phase[i], self.timer[i] = "scan", self.p.scan_steps

    def _start_approach(self, i: int) -> None:
        self.squaring[i], self.approach_age[i], self.still_count[i] = False, 0, 0
        self.last_sonar[i] = math.nan

    def _close_in(self, i: int, bearing: float, sonar: float) -> np.ndarray | None:
        """One step of the far approach to the peer at ``bearing``; None once there (or stuck).

        Keeps the peer just outside the meeting tolerance, at the cone's edge, where the sonar's
        outermost ray still ranges it (no meeting starts on the way in), and drives by the sonar
        to ``distance_m``. Done when arrived (within ``distance_tol_m``), when the robot's own sonar
        repeats one value exactly for 3 steps with the peer in its cone (stuck: a healthy one has
        noise; the maximum range, "nothing ahead", repeats exactly and says nothing), or after
        ``square_after_steps``.
        """
        aim = math.copysign(self.p.offset_deg, bearing if bearing != 0.0 else 1.0)
        off = bearing - aim
        self.approach_age[i] += 1
        error = sonar - self.p.distance_m  # the peer's distance error, when the sonar sees it
        still = abs(off) < 3.0 and sonar == self.last_sonar[i] and sonar < self.p.sonar_range_m
        self.last_sonar[i] = sonar
        self.still_count[i] = self.still_count[i] + 1 if still else 0
        arrived = abs(off) < 2.0 and abs(error) <= self.p.distance_tol_m
        if arrived or self.still_count[i] >= 3 or self.approach_age[i] >= self.p.square_after_steps:
            return None
        forward = 0.0
        if abs(off) < 3.0:  # the peer in the cone's edge: drive by the sonar, briskly to the end
            forward = math.copysign(min(self.p.speed, max(0.15, 2.0 * abs(error))), error)
        return self._wheels(forward, self._turn(off))

    # ------------------------------------------------------------------ the behaviour
    def act(self, i: int, obs: np.ndarray) -> np.ndarray:
        """Robot i's wheel commands from its own observation ``obs``."""
        peers = self._peers(i, obs)
        sonar = float(obs[4])
        mode = self.mode[i]

        if mode == LEAVE:
            self.timer[i] -= 1
            if self.timer[i] <= 0:
                self._start_search(i)
            elif self.timer[i] >= self.p.spin_away_steps:
                return self._wheels(-self.p.speed, 0.0)
            else:
                return self._wheels(0.0, self.spin_sign[i] * self.p.max_turn)
            mode = SEARCH

        if mode == SEARCH:
            eligible = {j: b for j, b in peers.items() if j not in self.met[i]}
            if eligible:
                self.target[i] = min(eligible, key=lambda j: (abs(eligible[j]), j))
                self.mode[i], self.lost[i], self.timer[i] = APPROACH, 0, self.p.approach_steps
                self._start_approach(i)
                mode = APPROACH
            else:
                self.timer[i] -= 1
                if self.timer[i] <= 0:
                    scan = self.search_phase[i] == "scan"
                    self.search_phase[i] = "wander" if scan else "scan"
                    self.timer[i] = self.p.wander_steps if scan else self.p.scan_steps
                if self.search_phase[i] == "scan":
                    return self._wheels(0.0, self.spin_sign[i] * self.p.max_turn)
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
        bearing = peers[target]
        self.last_bearing[i] = bearing

        if mode == APPROACH:
            self.timer[i] -= 1
            if self.timer[i] <= 0:  # cannot get there (something in the way): try the others first
                self._finish_hold(i)
                return self._wheels(0.0, 0.0)
            if self.squaring[i]:  # near: turn to face the peer squarely, then hold
                if abs(bearing) <= self.p.align_deg:
                    self.mode[i], self.timer[i] = HOLD, self.p.hold_steps
                    return self._wheels(0.0, 0.0)
                return self._wheels(0.0, self._turn(bearing))
            wheels = self._close_in(i, bearing, sonar)
            if wheels is None:  # arrived, or the approach cannot get nearer: face the peer where it stands
                self.squaring[i] = True
                return self._wheels(0.0, self._turn(bearing))
            return wheels

        # HOLD
        self.timer[i] -= 1
        if (self.done is not None and self.done(i, target)) or self.timer[i] <= 0:
            self._finish_hold(i)
            return self._wheels(0.0, 0.0)
        if abs(bearing) > self.p.align_deg:
            return self._wheels(0.0, self._turn(bearing))
        return self._wheels(0.0, 0.0)

    def __call__(self, observations: dict) -> dict:
        """Actions for a PettingZoo parallel env's observation dict (agents robot_0, robot_1, ...)."""
        return {a: self.act(int(a.rsplit("_", 1)[1]), o) for a, o in observations.items()}
