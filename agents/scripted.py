"""The scripted baseline for the active-diagnosis task (``coopfdi_env.task``).

From each robot's own task observation only (layout: ``coopfdi_env.task.obs_layout``):

* **Probe** as soon as a slip or stuck alarm appears: P(H0) below the detection threshold
  P_DT (0.01) for ``alarm_steps`` (3) steps in a row, with the most probable fault one of
  H1..H5 (the faults the probe can test), and no probe running or confirmed. While a probe runs
  the robot drives ahead, so that reversing a wheel shows in the readings.
* **Meet** otherwise: ``coopfdi_env.control.meeting.MeetingPolicy`` turns toward a visible peer, approaches,
  holds facing it until the meeting completes (the task observation's "steps since the last
  meeting with this peer" drops to 0), backs off, and takes the peers in turn; it scans and
  wanders when no peer is in view.

That is the scripted baseline of the task as specified, and the default. One option goes
beyond it:

* **Investigate** (``investigate_below``, off by default): while P(H0) is below this, with a
  wheel slip (H1 or H2) the most probable fault and no probe running or confirmed,
  drive straight at ``investigate_speed`` (ahead; back when the sonar reads under
  ``INVESTIGATE_CLEAR_M``) instead of meeting, until the alarm (then probe as above) or until
  the evidence fades. Layer 1 sees a slip only in the heading rate the wheels should have
  produced and did not, so a robot that stands still in a meeting hold, or turns slowly while
  approaching, shows it late; driving both wheels hard and straight also separates the wheels
  (spinning on the spot makes H1 and H2 predict nearly the same turn rate). The option also
  lets a stuck compass, which looks like a slip to layer 1 while the robot turns, agree with the
  wheels again, so that no alarm comes. Stuck wheels (H3..H5) are left out: layer 1 alarms on
  them soon anyway, and a stuck wheel driven hard and straight can be taken for a dead encoder
  (which isolates without a probe). Measured (how soon a slip is found and confirmed, the
  stuck compasses and stuck wheels on the validation seeds): docs/rl_baseline.md
  ("scripted-investigate").

A second option replaces the meetings (``meeting="huddle"``): ``coopfdi_env.control.huddle.HuddlePolicy``, in
which the pairs take turns by the clock, the team stays together, and robots rock in place
between meetings instead of standing still (how often it meets: docs/rl_baseline.md,
"scripted-huddle").

A third, **stuck steering** (``stuck_steering``): a robot whose layer 1 gives one stuck wheel
(P(H3) or P(H4) above P_IS, 0.99) puts the turn of its command on the other wheel alone
(``coopfdi_env.control.steering.one_wheel``), so it can still turn to face a partner, which
closes the gap. ``meeting_params`` and ``huddle_params`` set the meeting behaviour's settings
(None: its defaults).

``scripted-huddle`` is the huddle with stuck steering (with the huddle's defaults: a brisker
final approach, and no rocking while it faces its partner). The three were chosen on the
validation seeds (docs/layer2_closed_loop.md, "Stuck steering, a brisker approach, no rocking at
the partner").

Deterministic given its seed (``reset(seed)`` at each episode).
"""

from __future__ import annotations

import numpy as np

from coopfdi_env.control.huddle import HuddleParams, HuddlePolicy
from coopfdi_env.control.meeting import MeetingParams, MeetingPolicy
from coopfdi_env.control.steering import one_wheel
from coopfdi_env.fdi.models import BankParams
from coopfdi_env.task import capability, obs_layout

P_DETECT = BankParams().p_detect  # layer 1's detection threshold P_DT (0.01)
INVESTIGATE_CLEAR_M = 0.6  # investigating, drive back instead of ahead when the sonar reads less
INVESTIGATE_BELOW = 0.95  # the level of the "scripted-investigate" variant (how it was chosen: docs/rl_baseline.md)

# The named variants (``coopfdi evaluate --policy NAME``): ScriptedPolicy keywords.
VARIANTS: dict[str, dict] = {
    "scripted": {},
    "scripted-investigate": {"investigate_below": INVESTIGATE_BELOW},
    "scripted-huddle": {
        "investigate_below": INVESTIGATE_BELOW,
        "meeting": "huddle",
        "stuck_steering": True,
    },
}
MEETINGS = {"nearest": MeetingPolicy, "huddle": HuddlePolicy}  # ScriptedPolicy(meeting=...)


class ScriptedPolicy:
    """``policy(observations) -> actions`` for the task's PettingZoo parallel env."""

    name = "scripted"

    def __init__(
        self,
        n_agents: int = 3,
        seed: int = 0,
        alarm_steps: int = 3,
        probe_speed: float = 0.5,
        investigate_below: float | None = None,
        investigate_speed: float = 1.0,
        meeting: str = "nearest",
        stuck_steering: bool = False,
        meeting_params: MeetingParams | None = None,
        huddle_params: HuddleParams | None = None,
    ):
        if isinstance(n_agents, bool) or not isinstance(n_agents, int) or n_agents < 2:
            raise ValueError(f"n_agents: expected an int >= 2 (the team task), got {n_agents!r}")
        if investigate_below is not None and (
            isinstance(investigate_below, bool)
            or not isinstance(investigate_below, (int, float))
            or not P_DETECT < investigate_below < 1
        ):
            raise ValueError(
                f"investigate_below: expected None or a P(H0) level in ({P_DETECT}, 1), got {investigate_below!r}"
            )
        if (
            isinstance(investigate_speed, bool)
            or not isinstance(investigate_speed, (int, float))
            or not 0 < investigate_speed <= 1
        ):
            raise ValueError(f"investigate_speed: expected a wheel command in (0, 1], got {investigate_speed!r}")
        if not isinstance(meeting, str) or meeting not in MEETINGS:
            raise ValueError(f"meeting: expected one of {', '.join(MEETINGS)}, got {meeting!r}")
        if not isinstance(stuck_steering, bool):
            raise TypeError(f"stuck_steering: expected a bool, got {type(stuck_steering).__name__}")
        if huddle_params is not None and meeting != "huddle":
            raise ValueError(f"huddle_params: only with meeting='huddle', got meeting={meeting!r}")
        self.meeting_kind, self.stuck_steering = meeting, stuck_steering
        self.n, self.alarm_steps, self.probe_speed = n_agents, int(alarm_steps), float(probe_speed)
        self.investigate_below = None if investigate_below is None else float(investigate_below)
        self.investigate_speed = float(investigate_speed)
        self.layout = obs_layout(n_agents)
        extra = {} if huddle_params is None else {"huddle": huddle_params}
        self.meeting = MEETINGS[meeting](self.n, params=meeting_params, seed=int(seed), done=self._met, **extra)
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        """A new episode; an int ``seed`` restarts the meeting behaviour's generators."""
        self._obs: list[np.ndarray | None] = [None] * self.n
        self._sent: list[np.ndarray] | None = None  # the last actions, for the team's odometry
        self.meeting.reset(None if seed is None else int(seed))
        self.low_steps = np.zeros(self.n, dtype=int)

    def _met(self, i: int, j: int) -> bool:
        """Robot i's meeting with peer j completed at this step (from i's own observation)."""
        obs = self._obs[i]
        k = (j - i - 1) % self.n  # peer k of robot i is robot (i + 1 + k) mod n
        return obs is not None and float(obs[self.layout["since_met"]][k]) == 0.0

    def act(self, i: int, obs: np.ndarray) -> np.ndarray:
        self._obs[i] = obs
        lay = self.layout
        p = obs[lay["probabilities"]]
        idle, running, _, confirmed = obs[lay["probe"]] > 0.5
        self.low_steps[i] = self.low_steps[i] + 1 if p[0] < P_DETECT else 0
        wheels = self.meeting.act(i, obs[lay["core"]])
        lead = int(np.argmax(p[1:])) + 1  # the most probable fault, H1..H7
        alarm = self.low_steps[i] >= self.alarm_steps and lead <= 5  # one the probe tests
        probe = alarm and not running and not confirmed
        if running or probe:
            wheels = np.array([self.probe_speed, self.probe_speed], np.float32)
        elif (
            self.investigate_below is not None and p[0] < self.investigate_below and not confirmed and lead <= 2
        ):  # a slip leads
            v = self.investigate_speed if obs[lay["core"]][4] > INVESTIGATE_CLEAR_M else -self.investigate_speed
            wheels = np.array([v, v], np.float32)
        if self.stuck_steering and not running and not probe:
            wheels = one_wheel(wheels, p)
        return np.array([wheels[0], wheels[1], 1.0 if probe else -1.0], dtype=np.float32)

    def __call__(self, observations: dict) -> dict:
        rows = [o for _, o in sorted(observations.items(), key=lambda kv: int(kv[0].rsplit("_", 1)[1]))]
        if len(rows) == self.n:  # the team's messages: every robot's readings, and what its FDI says of it
            lay = self.layout
            values = [r.tolist() for r in rows]
            self.meeting.observe_team(
                [v[lay["core"]] for v in values], [capability(v, lay) for v in values], self._sent
            )
        actions = {a: self.act(int(a.rsplit("_", 1)[1]), o) for a, o in sorted(observations.items())}
        self._sent = [actions[a] for a in sorted(actions, key=lambda a: int(a.rsplit("_", 1)[1]))]
        return actions


def make_scripted(variant: str = "scripted", n_agents: int = 3, seed: int = 0) -> ScriptedPolicy:
    """The scripted policy of a named variant (``VARIANTS``)."""
    if not isinstance(variant, str) or variant not in VARIANTS:
        raise ValueError(f"scripted variant: expected one of {', '.join(VARIANTS)}, got {variant!r}")
    policy = ScriptedPolicy(n_agents, seed=seed, **VARIANTS[variant])
    policy.name = variant
    return policy
