"""A scripted meeting behaviour: find a peer, face it close up, hold until the check completes, move on.

The cooperative FDI layer (paper section 4) tests sonars and compasses only while two robots
meet. ``MeetingPolicy`` makes the team do that, closed loop, from the robots' own observations
and what they tell each other (any coopfdi team env, wrapped or not, whose observation starts
with the core layout; the entries it reads are those of ``coopfdi_env.control.approach``'s table).

It is built for the close-range meeting of ``CooperativeFDI`` (``meeting="close"``, the
default): a meeting starts only when each robot sees the other fill its sonar cone, which at the
robots' size (``cone_fill`` 0.6) means a gap under 0.26 m face to face, under 0.16 m at 2° off. The approach is
driven by the **camera's range**, never by the sonar: the sonar is one of the sensors under
test, and a faulty one must not decide where the test is made.

The approach itself, and what the robots tell each other (the team's picture of where its robots
are, what the FDI layers say each can do, sizing a sonar at a longer gap), are
:class:`~coopfdi_env.control.approach.TeamApproach`'s, which ``HuddlePolicy`` shares.

Per robot, a small state machine (its settings, in ``MeetingParams``, named in backquotes):

* ``search``: no eligible peer in view or in the picture: **explore**. A full scan on the spot
  (``scan_steps`` and a random part of half as many again) records the sonar against the heading;
  the mean of the readings as vectors points to open space (toward the middle of the arena), and
  the robot drives that way up to ``explore_leg_m`` (twice the vector's length), stopping short
  of what the sonar sees, then scans again. Near the middle (the vector shorter than
  ``explore_min_m``: a pillar may hide the peers) it drives ``explore_blind_m`` the way of its
  longest reading; with its sonar not trusted, that far a random way. Eligible: a peer this robot has not met in this cycle.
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

import numpy as np

from .approach import MeetingParams, TeamApproach

__all__ = ["MeetingParams", "MeetingPolicy", "SEARCH", "APPROACH", "HOLD", "LEAVE"]

SEARCH, APPROACH, HOLD, LEAVE = "search", "approach", "hold", "leave"


class MeetingPolicy(TeamApproach):
    """Scripted meetings for ``n_agents`` robots; see the module docstring.

    ``act(i, obs)`` gives robot i's normalised wheel commands ``[right, left]`` (float32);
    calling the policy with a PettingZoo observation dict gives the actions dict (after
    :meth:`observe_team` with every robot's observation). ``done(i, j)`` (optional) says whether
    robot i's meeting with robot j has just completed.
    """

    def reset(self, seed: int | None = None) -> None:
        """Forget every robot's state (call at the env's reset); an int ``seed`` restarts the generators."""
        super().reset(seed)
        n = self.n
        self.mode = [SEARCH] * n
        self.lost = [0] * n
        self.last_bearing = [0.0] * n
        self.met: list[set[int]] = [set() for _ in range(n)]
        self.timer = [self.p.scan_steps] * n  # steps left in the current approach / hold / leave
        self.commands = None  # the team's last actions, for its odometry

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
            self.observe_team([observations[a] for a in agents], commands=self.commands)
        actions = {a: self.act(int(a.rsplit("_", 1)[1]), o) for a, o in observations.items()}
        self.commands = [actions[a] for a in agents] if len(agents) == self.n else None
        return actions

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
