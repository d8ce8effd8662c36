"""A scripted wander policy: drive ahead, turn away from what the sonar sees, and vary a little.

It reads only the robot's own observation (index 4 is the sonar distance), so it works on any of
the envs, wrapped or not. Deterministic given its seed.
"""

from __future__ import annotations

import numpy as np


class WanderPolicy:
    """Forward at ``speed``; when the sonar reads less than ``avoid_m``, spin away for a while.

    The wheels get different speeds now and then so that both wheels are excited, which the
    layer-1 detector needs (a robot driving dead straight tells it little about a slip).

    With ``escape_after`` set (None: never, the single robot of the layer-1 campaign, which reads a
    healthy sonar), a sonar that still reads an obstacle after that many spins in a row (a sonar
    stuck at a short reading sees one in every direction) is ignored for ``escape_steps`` steps of
    driving ahead. ``act(i, obs, sonar_trusted=False)`` (the team's FDI found the sonar suspect or faulty)
    drives without it: ahead, turning a random way at random times.
    """

    def __init__(
        self,
        n_agents: int = 3,
        speed: float = 0.6,
        avoid_m: float = 0.45,
        seed: int = 0,
        escape_after: int | None = None,
        escape_steps: int = 15,
    ):
        self.n, self.speed, self.avoid_m = int(n_agents), speed, avoid_m
        self.escape_after = None if escape_after is None else int(escape_after)
        self.escape_steps = int(escape_steps)
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        """A new episode: every robot drives ahead again; an int ``seed`` restarts the generator."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        # per-robot state as Python lists: act() reads and writes single entries
        self.turning = [0] * self.n
        self.turn_sign = [1.0] * self.n
        self.bias = [0.0] * self.n
        self.spins = [0] * self.n  # spins away in a row, the sonar still reading an obstacle after each
        self.blind = [0] * self.n  # steps left driving ahead without the sonar

    def act(self, i: int, obs: np.ndarray, sonar_trusted: bool = True) -> np.ndarray:
        if self.turning[i] == 0 and self.blind[i] == 0:
            if not sonar_trusted:
                if self.rng.random() < 0.04:  # a blind turn now and then, for 8-20 steps
                    self.turning[i] = int(self.rng.integers(8, 20))
                    self.turn_sign[i] = 1.0 if self.rng.random() < 0.5 else -1.0
            elif obs[4] < self.avoid_m:
                # it sees something wherever it turns: ignore it a while
                if self.escape_after is not None and self.spins[i] >= self.escape_after:
                    self.spins[i], self.blind[i] = 0, self.escape_steps
                else:
                    self.spins[i] += 1
                    self.turning[i] = int(self.rng.integers(8, 20))
                    self.turn_sign[i] = 1.0 if self.rng.random() < 0.5 else -1.0
            else:
                self.spins[i] = 0
        if self.turning[i] > 0:
            self.turning[i] -= 1
            s = self.turn_sign[i] * self.speed
            return np.array([s, -s], dtype=np.float32)
        if self.blind[i] > 0:
            self.blind[i] -= 1
        if self.rng.random() < 0.1:
            self.bias[i] = self.rng.uniform(-0.3, 0.3)
        right, left = self.speed + self.bias[i], self.speed - self.bias[i]
        return np.array([min(max(right, -1.0), 1.0), min(max(left, -1.0), 1.0)], dtype=np.float32)

    def __call__(self, observations: dict) -> dict:
        """Actions for a PettingZoo parallel env's observation dict (agents robot_0, robot_1, ...)."""
        return {a: self.act(int(a.rsplit("_", 1)[1]), o) for a, o in observations.items()}
