"""PettingZoo parallel envs, one per team, as a batch of teams: what :class:`~agents.ppo.vec.RobotVecEnv` drives.

:class:`ParallelBatch` gives a list of parallel envs the batch interface of ``TaskEnv``
(``coopfdi_env.task.batched``): E teams of n robots, reset and stepped as one, with the same-step
reset of a team that ends; so the one VecEnv with one sub-env per robot runs on the scalar envs
(``coopfdi train --backend scalar``) as on the batched ones. :func:`is_wrapped` is
``stable_baselines3.common.env_util.is_wrapped`` through PettingZoo's wrapper chain.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np
from pettingzoo.utils.conversions import aec_to_parallel_wrapper, parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import BaseParallelWrapper, BaseWrapper

from coopfdi_env.task.batched import per_team

__all__ = ["ParallelBatch", "is_wrapped"]


class ParallelBatch:
    """``ParallelBatch([make_env, make_env, ...])``: one PettingZoo parallel env per team, as a batch.

    ``env_fns``: functions that each build a new parallel env; every env must have the first's
    ``possible_agents`` (``agents``, ``n_robots`` of them) and every agent the first agent's spaces
    (``single_observation_space``, ``single_action_space``: parameter sharing needs identical spaces).
    ``num_envs`` is the number of envs (teams), ``envs`` the envs themselves.

    ``reset(seed=None, options=None)`` -> ``(obs, infos)``: env k is reset with seed ``seed + k``
    (an int; a sequence gives each env its own; None: each env goes on from its own generator) and
    its options (one dict, or None, for every env; or one per env). ``step(actions)``, actions of
    shape ``(E, n, *action_shape)`` (robot a of team k in ``[k, a]``, ``agents`` order) -> ``(obs,
    rewards, terminations, truncations, infos)``: observations ``(E, n, *obs_shape)`` in the
    observation space's dtype, rewards ``(E, n)`` float32, terminations and truncations ``(E, n)``
    bool, per robot. The robots of a team must end together (``RuntimeError`` else); a team that
    ends is reset in the same step (no seed, no options): its observations are its new episode's
    first, its last are in ``infos["final_obs"]`` (``(E, n, *obs_shape)``, where
    ``infos["_final_obs"]`` (E,)).

    ``infos["robot_infos"][k][a]``: robot a's info dict of env k (its env's ``infos[agent]``, ``{}``
    when missing), of the reset or the step; for a team reset in the step, its reset's, and the
    step's are in ``infos["final_info"]["robot_infos"]`` (as the batches keep a team's last infos).
    ``action_masks()``: ``(E, n, n_actions)``, each env's ``action_masks()`` (``{agent: mask}``) in
    ``agents`` order. ``close()`` closes every env.
    """

    def __init__(self, env_fns: Sequence[Callable[[], Any]]):
        if not env_fns:
            raise ValueError("env_fns: expected at least one function that builds a PettingZoo parallel env")
        self.envs = [fn() for fn in env_fns]
        if len({id(e) for e in self.envs}) != len(self.envs):
            raise ValueError("env_fns: each function must build a new env, got the same instance twice")
        first = self.envs[0]
        if not hasattr(first, "possible_agents"):
            raise TypeError(f"env_fns: expected functions that build PettingZoo parallel envs, got {first!r}")
        agents = list(first.possible_agents)
        obs_space, act_space = first.observation_space(agents[0]), first.action_space(agents[0])
        for e in self.envs:
            if list(e.possible_agents) != agents:
                raise ValueError(f"every env must have the agents {agents}, got {list(e.possible_agents)}")
            for a in agents:
                if e.observation_space(a) != obs_space or e.action_space(a) != act_space:
                    raise ValueError(
                        f"agent {a!r}: expected the spaces of {agents[0]!r} (parameter sharing "
                        f"needs identical spaces), got {e.observation_space(a)}, {e.action_space(a)}"
                    )
        self.agents = agents
        self.num_envs, self.n_robots = len(self.envs), len(agents)
        self.single_observation_space, self.single_action_space = obs_space, act_space

    def _obs_into(self, out: np.ndarray, k: int, obs: dict, call: str) -> None:
        missing = [a for a in self.agents if a not in obs]
        if missing:
            raise ValueError(f"env {k}: {call} returned no observation for {missing}")
        for a, agent in enumerate(self.agents):
            out[k, a] = obs[agent]

    def _robot_infos(self, infos: dict) -> list[dict]:
        return [infos.get(agent, {}) for agent in self.agents]

    def _buffer(self) -> np.ndarray:
        space = self.single_observation_space
        return np.zeros((self.num_envs, self.n_robots, *space.shape), dtype=space.dtype)

    def reset(self, seed=None, options=None):
        seeds, per = per_team(seed, options, self.num_envs)
        out, robot_infos = self._buffer(), []
        for k, (env, s, o) in enumerate(zip(self.envs, seeds, per)):
            obs, infos = env.reset(seed=s, options=o)
            self._obs_into(out, k, obs, "reset")
            robot_infos.append(self._robot_infos(infos))
        return out, {"robot_infos": robot_infos}

    def step(self, actions):
        E, n, agents = self.num_envs, self.n_robots, self.agents
        actions = np.asarray(actions)
        shape = (E, n, *self.single_action_space.shape)
        if actions.shape != shape:
            raise ValueError(f"actions: expected shape {shape} (teams, robots, ...), got {actions.shape}")
        out, final = self._buffer(), self._buffer()
        rewards = np.zeros((E, n), dtype=np.float32)
        terms, truncs = np.zeros((E, n), dtype=bool), np.zeros((E, n), dtype=bool)
        robot_infos, step_infos = [], []
        for k, env in enumerate(self.envs):
            obs, rew, term, trunc, infos = env.step({agent: actions[k, a] for a, agent in enumerate(agents)})
            ended = [bool(term[agent] or trunc[agent]) for agent in agents]
            if any(ended) and not all(ended):
                raise RuntimeError(
                    f"env {k}: some agents ended and others did not ({dict(zip(agents, ended))}); "
                    "this adapter needs agents that end together"
                )
            for a, agent in enumerate(agents):
                rewards[k, a], terms[k, a], truncs[k, a] = rew[agent], term[agent], trunc[agent]
            step_infos.append(self._robot_infos(infos))
            if all(ended):
                self._obs_into(final, k, obs, "step")
                obs, infos = env.reset()
                robot_infos.append(self._robot_infos(infos))
            else:
                robot_infos.append(step_infos[-1])
            self._obs_into(out, k, obs, "reset" if all(ended) else "step")
        infos = {"robot_infos": robot_infos}
        done = (terms | truncs).any(axis=1)
        if done.any():
            infos.update(final_obs=final, _final_obs=done, final_info={"robot_infos": step_infos})
        return out, rewards, terms, truncs, infos

    def action_masks(self) -> np.ndarray:
        masks = [env.action_masks() for env in self.envs]
        return np.stack([np.stack([np.asarray(m[agent]) for agent in self.agents]) for m in masks])

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _inner(env: Any) -> Any:
    """The env that ``env`` wraps, or None when ``env`` is not a wrapper (a base env)."""
    if isinstance(env, (BaseParallelWrapper, BaseWrapper, parallel_to_aec_wrapper, gymnasium.Wrapper)):
        return env.env
    if isinstance(env, aec_to_parallel_wrapper):
        return env.aec_env
    return None


def is_wrapped(env: Any, wrapper_class: type) -> bool:
    """Whether some wrapper around ``env`` is an instance of ``wrapper_class``: SB3's
    ``stable_baselines3.common.env_util.is_wrapped``, whose chain is ``gymnasium.Wrapper.env``,
    through PettingZoo's too (``BaseParallelWrapper.env``, the AEC ``BaseWrapper.env``, the
    conversions ``aec_to_parallel_wrapper.aec_env`` and ``parallel_to_aec_wrapper.env``). The base
    env itself is not a wrapper."""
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
