"""A saved PPO model as a policy for the task's parallel env (``coopfdi evaluate --policy ppo-baseline``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from coopfdi_env.task import make_task_parallel_env
from coopfdi_env.task.options import OptionParams, OptionPolicy, ParallelTeamOptions

from .central import team_view
from .saved import load_model, read_info
from .vec import FrameStack, scale_obs

__all__ = ["PPOPolicy", "OptionPPOPolicy"]


class PPOPolicy:
    """A saved model as ``policy(observations) -> actions`` (deterministic) for the task's parallel env.

    A model trained on stacked observations (``frame_stack`` in the YAML) gets them here too: the
    stack depth follows from the model's input size, and ``reset`` empties it at each episode.
    """

    name = "ppo"

    def __init__(self, path: str | Path, observation_space=None):
        path = Path(path)
        model_file = path / "model.zip" if path.is_dir() else path
        if not model_file.is_file():
            raise ValueError(f"policy: expected a model .zip or a run folder holding model.zip, got {str(path)!r}")
        torch.set_num_threads(1)
        self.model, self.info = load_model(model_file)
        self.path = model_file
        if observation_space is None:
            env = make_task_parallel_env()
            observation_space = env.observation_space(env.possible_agents[0])
            env.close()
        self.low = observation_space.low.astype(np.float64)
        self.high = observation_space.high.astype(np.float64)
        dim, size = observation_space.shape[0], int(np.prod(self.model.observation_space.shape))
        if len(self.model.observation_space.shape) != 1 or size < dim or size % dim:
            raise ValueError(
                f"policy {str(model_file)!r}: trained on observations of shape "
                f"{self.model.observation_space.shape}, the task has {observation_space.shape}"
            )
        self.frame_stack = size // dim
        self.frames: FrameStack | None = None

    @classmethod
    def load(cls, path: str | Path, observation_space=None):
        """The policy of a saved model: a :class:`PPOPolicy`, or, for a model trained on the option
        layer (its :class:`~agents.ppo.saved.ModelInfo` names the option layer's settings), an
        :class:`OptionPPOPolicy`."""
        path = Path(path)
        model_file = path / "model.zip" if path.is_dir() else path
        if model_file.is_file() and read_info(model_file).option_params is not None:
            return OptionPPOPolicy(model_file)
        return cls(path, observation_space)

    def reset(self, seed: int | None = None) -> None:
        """A new episode: the frame stack starts empty (the policy itself is deterministic)."""
        self.frames = None

    def __call__(self, observations: dict) -> dict:
        agents = sorted(observations)
        obs = scale_obs(np.stack([observations[a] for a in agents]), self.low, self.high)
        if self.frames is None:
            self.frames = FrameStack(self.frame_stack, len(agents), obs.shape[1])
        actions, _ = self.model.predict(self.frames.push(obs), deterministic=True)
        actions = dict(zip(agents, actions))
        return {a: np.clip(act, -1.0, 1.0).astype(np.float32) for a, act in actions.items()}


class OptionPPOPolicy(OptionPolicy):
    """A model trained on the option layer (``coopfdi_env.task.options``) as a policy of the task's
    parallel env: every ``decision_steps`` the model chooses each robot's option (deterministic)
    from the decision-level observations, scaled as in training; the option driver does the rest.
    The option layer's settings and the algorithm (``PPO`` or ``MaskablePPO``, :attr:`masked`) are
    the model file's :class:`~agents.ppo.saved.ModelInfo`."""

    def __init__(self, path: str | Path):
        path = Path(path)
        model_file = path / "model.zip" if path.is_dir() else path
        torch.set_num_threads(1)
        self.model, self.info = load_model(model_file)
        self.masked = self.info.masked
        self.path = model_file
        params = OptionParams(**(self.info.option_params or {}))
        super().__init__(self._choose, n_agents=3, params=params)
        space = ParallelTeamOptions.decision_space(3)
        shape = self.model.observation_space.shape
        self.team = shape == (3 * space.shape[0],)  # a centralised critic's model sees the team (agents.ppo.central)
        if shape != space.shape and not self.team:
            raise ValueError(
                f"policy {str(model_file)!r}: trained on observations of shape {shape}, "
                f"the option layer has {space.shape} per robot"
            )
        self.low, self.high = space.low.astype(np.float64), space.high.astype(np.float64)
        self.name = "ppo-baseline"

    def _choose(self, features: np.ndarray, policy) -> np.ndarray:
        obs = scale_obs(features, self.low, self.high)
        if self.masked:  # trained with the option layer's masks (MaskablePPO): chooses among the allowed
            choices, _ = self.model.predict(obs, deterministic=True, action_masks=policy.driver.action_masks())
            return np.asarray(choices, dtype=np.int64)
        choices, _ = self.model.predict(team_view(obs) if self.team else obs, deterministic=True)
        return np.asarray(choices, dtype=np.int64)
