"""A stable-baselines3 ``VecEnv`` over PettingZoo parallel envs: one sub-env per robot, for parameter sharing.

One policy drives every robot: each robot of each parallel env is one sub-env of the VecEnv, so
SB3's PPO sees ``len(envs) * n_agents`` independent-looking environments that share a network.
Sub-env ``k * n_agents + a`` is agent ``a`` (in ``possible_agents`` order) of parallel env ``k``.
The agents' observation and action spaces must be identical (the coopfdi envs' are).

What SB3 expects of a VecEnv, and what this adapter does (SuperSuit 3.11 does neither seeding nor
truncation info, hence an adapter of our own):

* ``reset()`` resets every parallel env, with the seeds given by ``seed()`` for the first reset
  after it, then without (each env's own generator goes on, so the sequence of episodes is still
  a function of the seed); returns ``(num_envs, *obs_shape)``.
* ``seed(s)``: parallel env k is reset with seed ``s + k`` (so its robots share it); returns the
  per-sub-env list. ``set_options`` likewise, one options dict per parallel env (taken from the
  env's first sub-env).
* ``step_wait()``: rewards per robot, ``dones = terminated or truncated``; every info carries
  ``TimeLimit.truncated`` (truncated and not terminated). When an episode ends (a coopfdi team
  ends together: all robots or none), each robot's info gets ``terminal_observation`` and the
  env is reset at once, so the returned observation is the new episode's first.
* ``get_attr``, ``set_attr``, ``env_method`` reach the parallel env behind a sub-env;
  ``get_images`` renders each parallel env once per robot.
* ``env_is_wrapped(wrapper_class, indices)``: SB3's semantics (``DummyVecEnv`` asks
  ``stable_baselines3.common.env_util.is_wrapped``, which walks the ``gymnasium.Wrapper`` chain
  by ``.env``): for each sub-env, whether some wrapper around its parallel env is an instance of
  ``wrapper_class``. The chain is PettingZoo's: ``BaseParallelWrapper.env`` (the coopfdi
  wrappers, ``TaskReward``, SuperSuit's parallel wrappers), the AEC ``BaseWrapper.env``, and the
  conversions ``aec_to_parallel_wrapper.aec_env`` / ``parallel_to_aec_wrapper.env``; the base env
  itself is not a wrapper. The robots of one parallel env share its answer. ``wrapper_class``
  must be a class: ``ContinuousFDI`` and ``CooperativeFDI`` are factories, the classes they build
  on a parallel env are ``ParallelContinuousFDI`` and ``ParallelCooperativeFDI``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np
from pettingzoo.utils.conversions import aec_to_parallel_wrapper, parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import BaseParallelWrapper, BaseWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

__all__ = ["ParallelVecEnv"]


class ParallelVecEnv(VecEnv):
    """``ParallelVecEnv([make_env, make_env, ...])``: see the module docstring."""

    def __init__(self, env_fns: Sequence[Callable[[], Any]]):
        if not env_fns:
            raise ValueError("env_fns: expected at least one function that builds a PettingZoo parallel env")
        self.envs = [fn() for fn in env_fns]
        if len({id(e) for e in self.envs}) != len(self.envs):
            raise ValueError("env_fns: each function must build a new env, got the same instance twice")
        first = self.envs[0]
        if not hasattr(first, "possible_agents"):
            raise TypeError(f"env_fns: expected functions that build PettingZoo parallel envs, got {first!r}")
        self.agents = list(first.possible_agents)
        self.n_agents = len(self.agents)
        obs_space, act_space = first.observation_space(self.agents[0]), first.action_space(self.agents[0])
        for e in self.envs:
            if list(e.possible_agents) != self.agents:
                raise ValueError(f"every env must have the agents {self.agents}, got {list(e.possible_agents)}")
            for a in self.agents:
                if e.observation_space(a) != obs_space or e.action_space(a) != act_space:
                    raise ValueError(
                        f"agent {a!r}: expected the spaces of {self.agents[0]!r} (parameter sharing "
                        f"needs identical spaces), got {e.observation_space(a)}, {e.action_space(a)}"
                    )
        self._env_seeds: list[int | None] = [None] * len(self.envs)
        self._env_options: list[dict] = [{} for _ in self.envs]
        super().__init__(len(self.envs) * self.n_agents, obs_space, act_space)
        self.buf_obs = np.zeros((self.num_envs, *obs_space.shape), dtype=obs_space.dtype)
        self.actions: np.ndarray | None = None

    # ------------------------------------------------------------------ seeding and options
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        if seed is None:
            seed = int(np.random.randint(0, 2**31 - 1))  # as SB3's VecEnv.seed does
        self._env_seeds = [int(seed) + k for k in range(len(self.envs))]
        return [s for s in self._env_seeds for _ in range(self.n_agents)]

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        super().set_options(options)  # validates, per sub-env
        self._env_options = [dict(self._options[k * self.n_agents]) for k in range(len(self.envs))]

    # ------------------------------------------------------------------ the loop
    def _obs_into(self, k: int, obs: dict) -> None:
        missing = [a for a in self.agents if a not in obs]
        if missing:
            raise ValueError(f"env {k}: reset returned no observation for {missing}")
        for a, agent in enumerate(self.agents):
            self.buf_obs[k * self.n_agents + a] = obs[agent]

    def reset(self) -> VecEnvObs:
        for k, env in enumerate(self.envs):
            options = self._env_options[k] or None
            obs, infos = env.reset(seed=self._env_seeds[k], options=options)
            self._obs_into(k, obs)
            for a, agent in enumerate(self.agents):
                self.reset_infos[k * self.n_agents + a] = infos.get(agent, {})
        self._env_seeds = [None] * len(self.envs)
        self._env_options = [{} for _ in self.envs]
        self._reset_seeds()
        self._reset_options()
        return self.buf_obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        if actions.shape[0] != self.num_envs:
            raise ValueError(f"actions: expected {self.num_envs} rows (one per robot), got shape {actions.shape}")
        self.actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self.actions is None:
            raise RuntimeError("step_wait() without step_async(actions)")
        n = self.n_agents
        rewards = np.zeros(self.num_envs, dtype=np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        for k, env in enumerate(self.envs):
            acts = {agent: self.actions[k * n + a] for a, agent in enumerate(self.agents)}
            obs, rew, terms, truncs, step_infos = env.step(acts)
            ended = [bool(terms[agent] or truncs[agent]) for agent in self.agents]
            if any(ended) and not all(ended):
                raise RuntimeError(
                    f"env {k}: some agents ended and others did not ({dict(zip(self.agents, ended))}); "
                    "this adapter needs agents that end together"
                )
            for a, agent in enumerate(self.agents):
                idx = k * n + a
                rewards[idx] = rew[agent]
                dones[idx] = ended[a]
                info = dict(step_infos.get(agent, {}))
                info["TimeLimit.truncated"] = bool(truncs[agent] and not terms[agent])
                if ended[a]:
                    info["terminal_observation"] = np.array(obs[agent], dtype=self.buf_obs.dtype)
                infos[idx] = info
            if all(ended):
                obs, reset_infos = env.reset()
                for a, agent in enumerate(self.agents):
                    self.reset_infos[k * n + a] = reset_infos.get(agent, {})
            self._obs_into(k, obs)
        self.actions = None
        return self.buf_obs.copy(), rewards, dones, infos

    def close(self) -> None:
        for env in self.envs:
            env.close()

    # ------------------------------------------------------------------ attributes
    def _env_indices(self, indices: VecEnvIndices) -> list[int]:
        return [i // self.n_agents for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.envs[k], attr_name) for k in self._env_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for k in sorted(set(self._env_indices(indices))):
            setattr(self.envs[k], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Each sub-env's team env's method; ``"action_masks"`` (for sb3-contrib's ``MaskablePPO``)
        gives each sub-env its robot's mask from the team's ``{agent: mask}``."""
        if method_name == "action_masks" and not method_args and not method_kwargs:
            out = []
            for i in self._get_indices(indices):
                masks = self.envs[i // self.n_agents].action_masks()
                out.append(np.asarray(masks[self.agents[i % self.n_agents]]))
            return out
        return [getattr(self.envs[k], method_name)(*method_args, **method_kwargs) for k in self._env_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """Per sub-env in ``indices``: whether its parallel env is wrapped in ``wrapper_class`` (module docstring)."""
        if not isinstance(wrapper_class, type):
            name = getattr(wrapper_class, "__name__", None)
            hint = (
                f"; {name} is a factory, pass the class it returns (Parallel{name})"
                if name in ("ContinuousFDI", "CooperativeFDI")
                else ""
            )
            raise TypeError(f"wrapper_class: expected a class, got {wrapper_class!r}{hint}")
        return [_is_wrapped(self.envs[k], wrapper_class) for k in self._env_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = [env.render() if self.render_mode == "rgb_array" else None for env in self.envs]
        return [frames[k] for k in range(len(self.envs)) for _ in range(self.n_agents)]


def _inner(env: Any) -> Any:
    """The env that ``env`` wraps, or None when ``env`` is not a wrapper (a base env)."""
    if isinstance(env, (BaseParallelWrapper, BaseWrapper, parallel_to_aec_wrapper, gymnasium.Wrapper)):
        return env.env
    if isinstance(env, aec_to_parallel_wrapper):
        return env.aec_env
    return None


def _is_wrapped(env: Any, wrapper_class: type) -> bool:
    """``stable_baselines3.common.env_util.is_wrapped`` through PettingZoo's wrappers too (module docstring)."""
    seen: set[int] = set()
    while id(env) not in seen:
        inner = _inner(env)
        if inner is None:  # the base env: not a wrapper
            return False
        if isinstance(env, wrapper_class):
            return True
        seen.add(id(env))
        env = inner
    return False
