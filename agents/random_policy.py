"""The random baseline: uniform actions in [-1, 1] for every robot, wheels and probe alike.

Deterministic given its seed: ``reset(seed)`` restarts the generator, so an evaluation episode
gets the same actions in any process. With a uniform probe component the robot asks for the
probe on about half of its steps, so it probes nearly all the time.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces


class RandomPolicy:
    """``policy(observations) -> actions`` for a PettingZoo parallel env's dicts."""

    name = "random"

    def __init__(self, action_space: spaces.Box, seed: int = 0):
        if not isinstance(action_space, spaces.Box):
            raise TypeError(f"action_space: expected a gymnasium Box, got {type(action_space).__name__}")
        self.action_space = action_space
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        """A new episode: an int ``seed`` restarts the generator (None: it continues)."""
        if seed is not None:
            self.rng = np.random.default_rng([int(seed), 0x4A4D])

    def __call__(self, observations: dict) -> dict:
        low, high = self.action_space.low, self.action_space.high
        return {a: self.rng.uniform(low, high).astype(np.float32) for a in sorted(observations)}
