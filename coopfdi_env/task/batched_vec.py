"""A stable-baselines3 ``VecEnv`` over the batched env: one sub-env per robot, for parameter sharing.

``BatchedSB3VecEnv(coopfdi_env.batched_env(E, ...))`` has ``E x n`` sub-envs; sub-env
``k * n + a`` is robot a of team k, as in :class:`~coopfdi_env.task.vec.ParallelVecEnv`, whose
contract it follows: ``seed(s)`` makes the next ``reset()`` start team k from seed ``s + k``
(``reset()`` without a seed draws fresh entropy); ``step_wait`` returns rewards per robot,
``dones`` = terminated or truncated, ``TimeLimit.truncated`` in every info, and for a team that
ended, each robot's ``terminal_observation`` (the batch resets the team in the same step, so the
returned observation is the next episode's first). The per-robot info dicts carry only those
keys (building the scalar env's nested dicts for every robot every step would cost more than
the step); the batched infos of the last step are in ``last_infos`` (arrays, see
``coopfdi_env.wrappers.batched``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from coopfdi_env.wrappers.batched import BatchedTeamEnv

__all__ = ["BatchedSB3VecEnv"]


class BatchedSB3VecEnv(VecEnv):
    """See the module docstring."""

    def __init__(self, env: BatchedTeamEnv):
        if not isinstance(env, BatchedTeamEnv):
            raise TypeError(f"env: expected a BatchedTeamEnv (coopfdi_env.batched_env), got {type(env).__name__}")
        self.env = env
        self.n_agents = env.n_robots
        obs_space = spaces.Box(env.obs_low, env.obs_high, dtype=np.float32)
        act_space = spaces.Box(-1.0, 1.0, (env.act_dim,), dtype=np.float32)
        super().__init__(env.num_envs * env.n_robots, obs_space, act_space)
        self._seed: int | None = None
        self.actions: np.ndarray | None = None
        self.last_infos: dict = {}

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        if seed is None:
            seed = int(np.random.randint(0, 2**31 - 1))  # as SB3's VecEnv.seed does
        self._seed = int(seed)
        return [self._seed + k for k in range(self.env.num_envs) for _ in range(self.n_agents)]

    def reset(self) -> VecEnvObs:
        obs, self.last_infos = self.env.reset(seed=self._seed)
        self._seed = None
        self._reset_seeds()
        return obs.reshape(self.num_envs, -1)

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        if actions.shape[:1] != (self.num_envs,):
            raise ValueError(f"actions: expected {self.num_envs} rows (one per robot), got shape {actions.shape}")
        self.actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self.actions is None:
            raise RuntimeError("step_wait() without step_async(actions)")
        e, n = self.env, self.n_agents
        actions, self.actions = self.actions, None
        obs, rewards, terms, truncs, self.last_infos = e.step(actions.reshape(e.num_envs, n, e.act_dim))
        ended = np.repeat(terms | truncs, n)
        limit = np.repeat(truncs & ~terms, n)
        infos: list[dict] = [{"TimeLimit.truncated": bool(t)} for t in limit]
        if ended.any():
            final = self.last_infos["final_obs"].reshape(self.num_envs, -1)
            for idx in np.flatnonzero(ended).tolist():
                infos[idx]["terminal_observation"] = final[idx].copy()
        return obs.reshape(self.num_envs, -1), rewards.reshape(-1).astype(np.float32), ended, infos

    def close(self) -> None:
        pass

    # ------------------------------------------------------------------ attributes
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.env, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError("set_attr: the sub-envs of a batch share one env; set the attribute on .env")

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        raise AttributeError("env_method: the sub-envs of a batch share one env; call the method on .env")

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
