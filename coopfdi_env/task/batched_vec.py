"""A stable-baselines3 ``VecEnv`` over a batched env: one sub-env per robot, for parameter sharing.

``BatchedSB3VecEnv(env)`` takes a batch of E teams of n robots: the core's
(``coopfdi_env.batched_env``), the task's (``coopfdi_env.task.batched.BatchedTaskEnv``), the
option layer's (``BatchedTeamOptions``), or any object with their interface (``num_envs``,
``n_robots``, ``single_observation_space`` and ``single_action_space`` per robot,
``reset(seed)``, ``step(actions)`` with the same-step reset and ``infos["final_obs"]``). It has
``E x n`` sub-envs; sub-env ``k * n + a`` is robot a of team k, as in
:class:`~coopfdi_env.task.vec.ParallelVecEnv`, whose contract it follows: ``seed(s)`` makes the
next ``reset()`` start team k from seed ``s + k`` (``reset()`` without a seed lets the batch draw
its own); ``step_wait`` returns rewards per robot, ``dones`` = terminated or truncated,
``TimeLimit.truncated`` in every info, and for a team that ended, each robot's
``terminal_observation`` (the batch resets the team in the same step, so the returned
observation is the next episode's first). ``reset_infos`` hold each robot's ``episode_seed``.
The per-robot info dicts carry only those keys (building the scalar env's nested dicts for every
robot every step would cost more than the step); the batched infos of the last step are in
``last_infos`` (arrays, see ``coopfdi_env.wrappers.batched``).

``snapshot()`` gives what the batch needs to go on exactly from here (the seeds of the current
episodes, the teams' generators of the next seeds, the actions since the episodes began: the
teams of a batch begin and end together), and ``restore(snapshot)`` on a new VecEnv over the same
batch replays it and returns the observations; from there the two step alike, bit for bit (for
``coopfdi train --resume``). The batch needs ``seed_states``/``set_seed_states``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

__all__ = ["BatchedSB3VecEnv"]


class BatchedSB3VecEnv(VecEnv):
    """See the module docstring."""

    def __init__(self, env):
        missing = [a for a in ("num_envs", "n_robots", "single_observation_space", "single_action_space", "step")
                   if not hasattr(env, a)]  # fmt: skip
        if missing:
            raise TypeError(
                f"env: expected a batched env (coopfdi_env.batched_env, BatchedTaskEnv, BatchedTeamOptions), "
                f"got {type(env).__name__} (no {', '.join(missing)})"
            )
        self.env = env
        self.n_agents = env.n_robots
        self.agents = list(env.agents)
        obs_space, act_space = env.single_observation_space, env.single_action_space
        if not isinstance(obs_space, spaces.Box) or not isinstance(act_space, spaces.Box | spaces.Discrete):
            raise TypeError(f"env: expected Box observations and Box or Discrete actions, got {obs_space}, {act_space}")
        super().__init__(env.num_envs * env.n_robots, obs_space, act_space)
        self._seed: int | None = None
        self.actions: np.ndarray | None = None
        self.last_infos: dict = {}
        self._begun: dict | None = None  # the current episodes' seeds and seed generators; actions since

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        if seed is None:
            seed = int(np.random.randint(0, 2**31 - 1))  # as SB3's VecEnv.seed does
        self._seed = int(seed)
        return [self._seed + k for k in range(self.env.num_envs) for _ in range(self.n_agents)]

    def reset(self) -> VecEnvObs:
        obs, self.last_infos = self.env.reset(seed=self._seed)
        self._started()
        return obs.reshape(self.num_envs, -1)

    def _started(self) -> None:
        """After the batch's reset: seeds used, reset infos, the episodes' snapshot begun."""
        self._seed = None
        self._reset_seeds()
        self._seed_infos(np.ones(self.env.num_envs, dtype=bool))
        self._began()

    def _began(self) -> None:
        if hasattr(self.env, "seed_states"):
            seeds = [int(s) for s in self.last_infos["episode_seed"]]
            self._begun = {"seeds": seeds, "seed_states": self.env.seed_states(), "actions": []}

    def snapshot(self) -> dict:
        """What :meth:`restore` needs to go on exactly from here (see the module docstring)."""
        if self._begun is None:
            raise RuntimeError("snapshot(): reset first (and the batch needs seed_states())")
        return {k: list(v) for k, v in self._begun.items()}

    def restore(self, snapshot: dict) -> VecEnvObs:
        """Replay :meth:`snapshot`'s episodes to where it was taken; returns the observations then."""
        if not isinstance(snapshot, dict) or set(snapshot) != {"seeds", "seed_states", "actions"}:
            raise ValueError(f"snapshot: expected what snapshot() returned, got {type(snapshot).__name__}")
        obs, self.last_infos = self.env.reset(seed=list(snapshot["seeds"]))
        self.env.set_seed_states(snapshot["seed_states"])
        self._started()
        out = obs.reshape(self.num_envs, -1)
        for actions in snapshot["actions"]:
            self.step_async(actions)
            out, _, dones, _ = self.step_wait()
            if dones.any():
                raise ValueError("snapshot: its actions run past the end of its episodes")
        return out

    def _seed_infos(self, teams: np.ndarray) -> None:
        seeds = self.last_infos["episode_seed"]
        for k in np.flatnonzero(teams).tolist():
            for a in range(self.n_agents):
                self.reset_infos[k * self.n_agents + a] = {"episode_seed": int(seeds[k])}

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
        obs, rewards, terms, truncs, self.last_infos = e.step(actions.reshape(e.num_envs, n, *self.action_space.shape))
        if self._begun is not None:
            self._begun["actions"].append(np.array(actions, copy=True))
        ended = np.repeat(terms | truncs, n)
        limit = np.repeat(truncs & ~terms, n)
        infos: list[dict] = [{"TimeLimit.truncated": bool(t)} for t in limit]
        if ended.any():
            final = self.last_infos["final_obs"].reshape(self.num_envs, -1)
            for idx in np.flatnonzero(ended).tolist():
                infos[idx]["terminal_observation"] = final[idx].copy()
            self._seed_infos(terms | truncs)
            if (terms | truncs).all():  # the teams of a batch end together: new episodes begin
                self._began()
        return obs.reshape(self.num_envs, -1), rewards.reshape(-1).astype(np.float32), ended, infos

    def close(self) -> None:
        close = getattr(self.env, "close", None)  # a WorkerBatch ends its processes
        if close is not None:
            close()

    # ------------------------------------------------------------------ attributes
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name == "render_mode":  # a batch does not render: render one team with the scalar env and its seed
            return [getattr(self.env, attr_name, None) for _ in self._get_indices(indices)]
        return [getattr(self.env, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError("set_attr: the sub-envs of a batch share one env; set the attribute on .env")

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Only ``"action_masks"`` (for sb3-contrib's ``MaskablePPO``), of a batch that has it: each
        sub-env's robot's mask. The sub-envs share one env: call other methods on ``.env``."""
        if (
            method_name == "action_masks"
            and hasattr(self.env, "action_masks")
            and not method_args
            and not method_kwargs
        ):
            masks = np.asarray(self.env.action_masks()).reshape(self.num_envs, -1)
            return [masks[i] for i in self._get_indices(indices)]
        raise AttributeError(
            f"env_method({method_name!r}): the sub-envs of a batch share one env; call the method on .env "
            "(action_masks() is answered per sub-env, for a batch of the option layer)"
        )

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
