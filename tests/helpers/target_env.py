"""A tiny PettingZoo parallel env whose optimal policy is known, for the learning test of the SB3 adapter.

Each agent observes its own target ``t`` in [-1, 1], drawn anew every step, and is paid
``-|a - t|`` for its action ``a`` (clipped to [-1, 1]): the optimal policy is ``a = t``, with
reward 0. An agent's reward depends on its own observation and action only, so a VecEnv adapter
that sent one robot's action, observation or reward to another's row would leave nothing to learn.
Episodes are truncated after ``episode_steps`` steps (all agents together, as the coopfdi team).
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv


class TargetParallelEnv(ParallelEnv):
    """``n_agents`` agents; observation ``Box(-1, 1, (1,))`` = the target, action ``Box(-1, 1, (1,))``."""

    metadata = {"name": "target_v0", "render_modes": []}
    render_mode = None

    def __init__(self, n_agents: int = 3, episode_steps: int = 5):
        self.possible_agents = [f"agent_{i}" for i in range(n_agents)]
        self.agents: list[str] = []
        self.episode_steps = episode_steps
        self._space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self._rng = np.random.default_rng()
        self._targets: dict[str, np.ndarray] = {}
        self._t = 0

    def observation_space(self, agent):
        return self._space

    def action_space(self, agent):
        return self._space

    def _draw(self) -> dict[str, np.ndarray]:
        self._targets = {a: self._rng.uniform(-1.0, 1.0, (1,)).astype(np.float32) for a in self.possible_agents}
        return {a: t.copy() for a, t in self._targets.items()}

    def reset(self, seed=None, options=None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        self._t = 0
        return self._draw(), {a: {} for a in self.agents}

    def step(self, actions):
        rewards = {a: -abs(float(np.clip(actions[a][0], -1.0, 1.0)) - float(self._targets[a][0])) for a in self.agents}
        self._t += 1
        ended = self._t >= self.episode_steps
        agents = self.agents
        obs = self._draw()
        if ended:
            self.agents = []
        return obs, rewards, {a: False for a in agents}, {a: ended for a in agents}, {a: {} for a in agents}
