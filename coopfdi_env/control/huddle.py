"""A scheduled meeting behaviour: the team gathers and the pairs take turns by the clock.

``coopfdi_env.control.meeting.MeetingPolicy`` lets every robot pick the nearest peer it has not met; with three
robots their choices can cross (0 waits for 1, 1 for 2, 2 for 0) and hold every robot up
(docs/rl_baseline.md, "scripted-huddle"). ``HuddlePolicy`` removes the choice: time is cut into
slots of ``slot_steps`` and in each slot the pairs of a round-robin schedule meet
(``round_robin``: with three robots, one pair per slot and the third robot idle), the same
schedule for every robot, from the step count alone (each robot counts its own steps from the
episode's start; no message is needed). Per robot and step:

* **in this slot's pair**, with its partner in view: approach it as ``MeetingPolicy`` does
  (``TeamApproach._close_in``, ``coopfdi_env.control.approach``: turn toward the peer, close the gap by the camera's range to
  ``distance_m``, at ``HUDDLE_APPROACH``'s brisker gain), then face it squarely and hold still
  until the meeting completes (``done(i, j)``); then hold on, rocking, to the end of the slot (or,
  while either robot's sonar asks for tests at the sizing gap, meet again there). A
  robot that has met its partner stays where it is, and the next slot's partner is near: once the
  team has gathered (a huddle), the next meeting needs little more than a turn.
* **idle** (no partner this slot): the same approach toward the partner of the next slot, and it
  faces that partner, which is busy facing another robot; when the partner turns to it (its own
  meeting over, or in the next slot) their meeting starts at once.
* **partner not in view**: approach it where the team's picture puts it (``coopfdi_env.control.approach``:
  every robot's camera and odometry, shared by radio), passing the robots in
  the way; never placed, or placed too long ago: explore for it (scan
  on the spot, then drive toward open space). A partner that cannot turn is met at its front.
* **out of the way**: a robot that would rock within ``clear_m`` of the line between two robots
  approaching each other drives off it.
* **rock** wherever the robot would otherwise stand still (its meeting done, waiting for the
  slot's end; facing its partner before the check too, with ``rock_facing``):
  both wheels at ``rock_speed``, back for ``rock_steps`` then ahead as long, and so on (counted
  on the episode's clock, so two robots facing each other move apart and together in step).
  Layer 1 sees a slip or a stuck wheel only in what the wheels should have done and did not; a
  robot standing still shows nothing. Rocking straight keeps the heading and the bearing to the
  peer, so it does not disturb the sonar and compass tests (both robots' readings are taken at
  the same steps, so they range the same gap).

What rocking gives layer 1 (how soon a slip is found and confirmed, against standing still) and
what the settings gave on the validation seeds (meetings per episode, sensor faults isolated) are
in docs/rl_baseline.md ("scripted-huddle").

Known limits: a robot with a stuck wheel turns too slowly to face its partner with its command
spread over both wheels (layer 1 isolates that fault anyway), so its slots are lost, unless its
turn goes on the working wheel (``coopfdi_env.control.steering.one_wheel``); a team that never
gathers (peers out of the cameras' 3 m, behind pillars) meets little (how little, on the
validation seeds: docs/rl_baseline.md, "scripted-huddle: the schedule and the rocking").

Deterministic given ``seed``. Each robot's clock starts at ``reset()``: call it at the env's reset.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from coopfdi_env._checks import positive_fields
from coopfdi_env.control.approach import MeetingParams, TeamApproach


@dataclass(frozen=True)
class HuddleParams:
    """The schedule's settings (steps are control steps of 0.1 s)."""

    slot_steps: int = 40
    """Steps per slot of the schedule: a meeting's time, with room to gather at first."""
    rock_speed: float = 0.6
    """Wheel command while rocking in place; 0 holds still instead."""
    rock_steps: int = 5
    """Steps of each half of a rock (back, then ahead)."""
    rock_facing: bool = False
    """Rock while facing the partner, before the check completes (True); False: hold still there.
    A partner still closing in chases the gap of a robot that rocks (docs/layer2_closed_loop.md)."""
    clear_m: float = 0.3
    """A robot that would rock within this of the line between two robots approaching each other
    (by the team's picture) drives off it instead, so that they see each other, m."""

    def __post_init__(self) -> None:
        positive_fields(self, zero_ok=("rock_speed",), skip=("rock_facing",))
        if not isinstance(self.rock_facing, bool):
            raise TypeError(f"HuddleParams.rock_facing: expected a bool, got {type(self.rock_facing).__name__}")
        if self.rock_speed > 1:
            raise ValueError(f"HuddleParams.rock_speed: expected a wheel command <= 1, got {self.rock_speed!r}")


HUDDLE_APPROACH = MeetingParams(approach_gain=4.0)
"""The huddle's approach settings when none are given: ``MeetingParams`` with the last centimetres
closed faster (4.0 per metre of gap error, against 1.5; how it was chosen: docs/layer2_closed_loop.md)."""


def round_robin(n: int) -> list[list[tuple[int, int]]]:
    """The rounds of a round-robin schedule of ``n`` robots (the circle method): every pair once.

    With an odd ``n`` one robot sits out each round. ``round_robin(3)`` is
    ``[[(1, 2)], [(0, 2)], [(0, 1)]]``.
    """
    slots: list[int | None] = list(range(n)) + ([None] if n % 2 else [])
    m, rounds = len(slots), []
    for _ in range(m - 1):
        pairs = [(slots[k], slots[m - 1 - k]) for k in range(m // 2)]
        rounds.append([(min(a, b), max(a, b)) for a, b in pairs if a is not None and b is not None])
        slots = [slots[0], slots[-1]] + slots[1:-1]
    return rounds


class HuddlePolicy(TeamApproach):
    """Scheduled meetings for ``n_agents`` robots; see the module docstring.

    The interface of ``MeetingPolicy``: ``act(i, obs)`` gives robot i's normalised wheel commands
    from its own observation (the core layout), ``done(i, j)`` says whether robot i's meeting with
    robot j has just completed. ``params`` are the approach's settings (``MeetingParams``; None:
    ``HUDDLE_APPROACH``), ``huddle`` the schedule's (``HuddleParams``).
    """

    def __init__(
        self,
        n_agents: int = 3,
        *,
        params: MeetingParams | None = None,
        huddle: HuddleParams | None = None,
        done: Callable[[int, int], bool] | None = None,
        seed: int = 0,
    ):
        huddle = HuddleParams() if huddle is None else huddle
        if not isinstance(huddle, HuddleParams):
            raise TypeError(f"huddle: expected a HuddleParams or None, got {type(huddle).__name__}")
        self.h = huddle
        params = HUDDLE_APPROACH if params is None else params
        super().__init__(n_agents, params=params, done=done, seed=seed)
        # per round, {robot: its partner}; a robot absent from a round is idle in it
        self.partners = [{i: j for a, b in pairs for i, j in ((a, b), (b, a))} for pairs in round_robin(self.n)]

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)  # also each robot's clock (steps since the episode's start) and the team's picture
        n = self.n
        self.slot = [-1] * n
        self.finished = [False] * n

    def partner(self, i: int, slot: int) -> int | None:
        """Robot i's partner in schedule slot ``slot`` (None: idle)."""
        return self.partners[slot % len(self.partners)].get(i)

    def _rock(self, i: int) -> np.ndarray:
        v = self.h.rock_speed if ((self.steps[i] - 1) // self.h.rock_steps) % 2 else -self.h.rock_speed
        j = self.target[i]
        if j is not None and j < i:  # facing its partner: rock in step with it, so the gap stays the same
            v = -v
        return self._wheels(v, 0.0)

    def _set_target(self, i: int, j: int) -> None:
        if j != self.target[i]:
            self.target[i] = j

    def observe(self, i: int, obs: np.ndarray) -> dict[int, tuple[float, float]]:
        """A step of robot i's clock; the peers in view ``{robot: (bearing_deg, gap_m)}``. Call it once
        per step, before :meth:`toward` or :meth:`rock` (and :meth:`observe_team` before, for the team)."""
        self.steps[i] += 1
        return self._peers(i, obs)

    def toward(self, i: int, j: int, peers: dict[int, tuple[float, float]], obs: np.ndarray) -> np.ndarray:
        """Robot i's wheel commands to meet peer j: look for it, approach it, face it, then rock in place."""
        self._set_target(i, j)
        return self._go(i, j, peers, obs)

    def rock(self, i: int) -> np.ndarray:
        """Robot i's wheel commands to rock in place (in step with the partner it faces, if any), or,
        standing in the line between two robots approaching each other, to drive off it."""
        away = self._clear_way(i)
        return self._rock(i) if away is None else away

    def _clear_way(self, i: int) -> np.ndarray | None:
        """Wheels that take robot i off the line between a pair approaching each other, when its picture
        puts it within ``clear_m`` of that line, between the two; else None."""
        pic = self.picture
        mine = pic.heading(i)
        if mine is None:
            return None
        for a in range(self.n):
            b = self.target[a]
            if a == i or b is None or b == i:
                continue
            va, vb = pic.vector(i, a), pic.vector(i, b)
            if va is None or vb is None:
                continue
            sx, sy = vb[0] - va[0], vb[1] - va[1]  # the segment a -> b, from robot i at the origin
            length2 = sx * sx + sy * sy
            if length2 <= 0.0:
                continue
            t = -(va[0] * sx + va[1] * sy) / length2  # where i projects on it
            if not 0.0 < t < 1.0:
                continue
            cx, cy = va[0] + t * sx, va[1] + t * sy  # the nearest point of the line
            if math.hypot(cx, cy) >= self.h.clear_m:
                continue
            away = math.degrees(math.atan2(-cy, -cx)) if (cx, cy) != (0.0, 0.0) else math.degrees(math.atan2(sx, -sy))
            to = (away - mine + 180.0) % 360.0 - 180.0
            return self._drive(to, self.h.clear_m)
        return None

    def act(self, i: int, obs: np.ndarray) -> np.ndarray:
        """Robot i's wheel commands from its own observation ``obs``."""
        peers = self.observe(i, obs)
        slot = (self.steps[i] - 1) // self.h.slot_steps
        if slot != self.slot[i]:
            self.slot[i], self.finished[i], self.target[i] = slot, False, None

        j = self._choose(i, slot, obs)
        if j is None:
            return self.rock(i)
        return self.toward(i, j, peers, obs)

    def _choose(self, i: int, slot: int, obs: np.ndarray) -> int | None:
        """The peer robot i goes to now (None: rock in place)."""
        j = self.partner(i, slot)
        if j is not None and (self.finished[i] or (self.done is not None and self.done(i, j))):
            if not self.finished[i]:
                self.finished[i] = True
                self.holds_completed[i] += 1
                self.completed(i, j, obs)
            if self.sizing_left[i] > 0 or self.sizing_left[j] > 0:  # a sonar to size: again, farther apart
                return j
            return None
        if j is None:  # idle: get near the next slot's partner, if any
            j = self.partner(i, slot + 1)
        return j

    def _go(self, i: int, j: int, peers: dict[int, tuple[float, float]], obs: np.ndarray) -> np.ndarray:
        """Robot i's step toward peer j: explore for it, approach it (seen, or where the team's picture
        puts it), face it, then rock in place (or hold still)."""
        located = self._located(i, peers)
        if j not in located:
            return self._explore(i, obs)
        wheels, arrived = self._meet(i, j, located, obs)
        if not arrived:
            return wheels
        return self._rock(i) if self.h.rock_facing else self._wheels(0.0, 0.0)
