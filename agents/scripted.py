"""The scripted baseline for the active-diagnosis task (``coopfdi_env.task``).

From each robot's own task observation only (layout: ``coopfdi_env.task.obs_layout``):

* **Probe** as soon as a slip or stuck alarm appears: P(H0) below the detection threshold
  P_DT (0.01) for ``alarm_steps`` (3) steps in a row, with the most probable fault one of
  H1..H5 (the faults the probe can test), and no probe running or confirmed. While a probe runs
  the robot drives ahead, so that reversing a wheel shows in the readings.
* **Meet** otherwise: ``agents.meeting.MeetingPolicy`` turns toward a visible peer, approaches,
  holds facing it until the meeting completes (the task observation's "steps since the last
  meeting with this peer" drops to 0), backs off, and takes the peers in turn; it scans and
  wanders when no peer is in view.

Deterministic given its seed (``reset(seed)`` at each episode).
"""

from __future__ import annotations

import numpy as np

from agents.meeting import MeetingPolicy
from coopfdi_env.task import obs_layout

P_DETECT = 0.01  # BankParams.p_detect


class ScriptedPolicy:
    """``policy(observations) -> actions`` for the task's PettingZoo parallel env."""

    name = "scripted"

    def __init__(self, n_agents: int = 3, seed: int = 0, alarm_steps: int = 3, probe_speed: float = 0.5):
        if isinstance(n_agents, bool) or not isinstance(n_agents, int) or n_agents < 2:
            raise ValueError(f"n_agents: expected an int >= 2 (the team task), got {n_agents!r}")
        self.n, self.alarm_steps, self.probe_speed = n_agents, int(alarm_steps), float(probe_speed)
        self.layout = obs_layout(n_agents)
        self.reset(seed)

    def reset(self, seed: int) -> None:
        """A new episode."""
        self._obs: list[np.ndarray | None] = [None] * self.n
        self.meeting = MeetingPolicy(self.n, seed=int(seed), done=self._met)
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
        alarm = self.low_steps[i] >= self.alarm_steps and 1 <= int(np.argmax(p[1:])) + 1 <= 5
        probe = alarm and not running and not confirmed
        if running or probe:
            wheels = np.array([self.probe_speed, self.probe_speed], np.float32)
        return np.array([wheels[0], wheels[1], 1.0 if probe else -1.0], dtype=np.float32)

    def __call__(self, observations: dict) -> dict:
        return {a: self.act(int(a.rsplit("_", 1)[1]), o) for a, o in sorted(observations.items())}
