"""A centralised critic for the shared policy (MAPPO-style): the actor sees its robot, the critic the team.

With one sub-env per robot (:class:`~agents.ppo.vec.RobotVecEnv`), :class:`VecTeamObs`
gives each robot the observations of its whole team, its own first, then its peers' in cyclic
order; :class:`CentralCriticPolicy` (an SB3 ``ActorCriticPolicy`` with separate feature
extractors) lets the critic read all of it and the actor only the robot's own part (the rest is
zeroed before the actor's network), so the policy that acts is decentralised and the value it is
trained against knows what every robot measures. The section's ``central_critic: true`` in
``agents/hyperparams/ppo.yml`` turns it on.
"""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import VecEnvWrapper

__all__ = ["CentralCriticPolicy", "LocalFeatures", "VecTeamObs", "team_view"]


def team_view(obs: np.ndarray) -> np.ndarray:
    """``(n, d)`` robots' observations -> ``(n, n * d)``: each robot's own, then its peers' (robot i's peer k is i + k mod n)."""
    n = len(obs)
    return np.stack([np.concatenate([obs[(i + k) % n] for k in range(n)]) for i in range(n)])


class VecTeamObs(VecEnvWrapper):
    """Each robot's observation followed by its team's (:func:`team_view`); sub-envs ``k * n .. k * n + n - 1`` are team k."""

    def __init__(self, venv, n_robots: int):
        self.n = int(n_robots)
        if venv.num_envs % self.n:
            raise ValueError(f"VecTeamObs: expected a multiple of {self.n} sub-envs, got {venv.num_envs}")
        space = venv.observation_space
        box = spaces.Box(np.tile(space.low, self.n), np.tile(space.high, self.n), dtype=np.float32)
        super().__init__(venv, observation_space=box)

    def _team(self, obs: np.ndarray) -> np.ndarray:
        d = obs.shape[-1]
        return np.concatenate([team_view(t) for t in obs.reshape(-1, self.n, d)]).astype(np.float32)

    def reset(self):
        return self._team(self.venv.reset())

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for k in range(0, len(infos), self.n):  # a team ends together: every robot's info has its terminal observation
            if "terminal_observation" in infos[k]:
                team = self._team(np.stack([infos[k + a]["terminal_observation"] for a in range(self.n)]))
                for a in range(self.n):
                    infos[k + a]["terminal_observation"] = team[a]
        return self._team(obs), rewards, dones, infos


class LocalFeatures(BaseFeaturesExtractor):
    """The observation flattened, with every entry past ``local_dim`` (the peers' part) set to zero."""

    def __init__(self, observation_space: spaces.Box, local_dim: int):
        super().__init__(observation_space, int(np.prod(observation_space.shape)))
        self.local_dim = int(local_dim)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = torch.flatten(obs, start_dim=1)
        return torch.cat([x[:, : self.local_dim], torch.zeros_like(x[:, self.local_dim :])], dim=1)


class CentralCriticPolicy(ActorCriticPolicy):
    """``ActorCriticPolicy`` whose actor reads the first ``local_dim`` entries only and whose critic reads all."""

    def __init__(self, *args, local_dim: int, **kwargs):
        kwargs["share_features_extractor"] = False
        self.local_dim = int(local_dim)
        super().__init__(*args, **kwargs)
        # the extractors are parameter-free, so the optimizer built above is unaffected
        self.pi_features_extractor = LocalFeatures(self.observation_space, self.local_dim)

    def _get_constructor_parameters(self) -> dict:
        data = super()._get_constructor_parameters()
        data["local_dim"] = self.local_dim
        return data
