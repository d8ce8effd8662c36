"""The task's scalar envs: views of team 0 of its batch of one (the manual: :mod:`coopfdi_env.task.env`).

``make_task_parallel_env(**kw)`` (:class:`ParallelTaskEnv`, PettingZoo parallel) and
``make_task_gym_env(n_robots=3|1)`` (:class:`GymTaskEnv`: the gym ids ``coopfdi_env/TeamDiagnosis-v0``
and, layer 1 alone, ``coopfdi_env/SingleDiagnosis-v0``) run a
``TaskEnv(1, autoreset=False)`` (:mod:`coopfdi_env.task.batched`): the reset's arguments,
the fault sampling, the scoring, the task's entries and the episode seeds are the batch's. The
views turn their API's actions into the batch's ``(1, n, 3)`` and its arrays back into the scalar
layout (per-agent dicts, nested infos: ``TaskEnv.team_infos``).

What reaches into the stack finds its parts on the view: ``env.unwrapped.sim`` is team 0 of the
batch's sim (a ``TeamView``; ``teleport`` goes through the batch, so that a copy replays it);
``fdi_layers`` are the batch's FDI layers, outermost first as the task stacks them (layer 1, then
layer 2), which ``coopfdi_env.wrappers.find_layer`` and ``find_diagnoser`` find; ``flat_layers``
and ``batch_infos`` (the batch's array infos of the last reset or step) are what ``FlatInfo``
encodes. They pickle and deep-copy as the batch does (a replay of the episode since its reset).
"""

from __future__ import annotations

from collections.abc import Mapping

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from coopfdi_env.sim.core import TeamView
from coopfdi_env.sim.envs import CoopFDIParallelEnv, CoopRobotsEnv, as_commands, stack_commands

from .batched import TaskEnv
from .env import MAX_CYCLES, SINGLE_ID, TEAM_ID
from .faults import TaskFaults
from .records import RobotRecord
from .reward import RewardParams

__all__ = [
    "ParallelTaskEnv",
    "GymTaskEnv",
    "ParallelView",
    "make_task_parallel_env",
    "make_task_gym_env",
    "register_task_envs",
]

_NEVER = 2**62  # the gym envs' batch never truncates: the gym id's TimeLimit does


class _TeamOfTask(TeamView):
    """Team 0 of a task batch's sim, as the scalar stack's ``TeamSim`` is read (``teleport`` included)."""

    def __init__(self, task: TaskEnv):
        super().__init__(task.env.sim, 0)
        self._task = task

    def teleport(self, poses: Mapping) -> None:
        """Move robots to ``poses`` in the running episode (``TaskEnv.teleport``)."""
        if self.layout is None:
            raise ValueError("teleport: call reset() first")
        self._task.teleport(0, poses)


class _TaskOfBatch:
    """What both envs share: team 0 of a :class:`~coopfdi_env.task.batched.TaskEnv` of one team
    with no autoreset (``batch``), see the module docstring."""

    _BATCH_ONLY = ("episode_steps", "bank_params", "meeting", "trust_layer2", "seed_mode", "layers", "autoreset")

    def _init_batch(self, layers: str, episode_steps: int | None, task_kwargs: dict) -> None:
        extra = sorted(set(task_kwargs) & set(self._BATCH_ONLY))
        if extra:
            raise TypeError(f"{type(self).__name__}: expected the task's keywords, got the batch's own {extra}")
        self.batch = TaskEnv(
            1, autoreset=False, seed_mode="exact", layers=layers, episode_steps=episode_steps, **task_kwargs
        )
        self.render_mode = task_kwargs.get("render_mode")
        self.batch_infos: dict | None = None
        self.sim = _TeamOfTask(self.batch)

    def __getstate__(self):
        state = dict(self.__dict__)
        del state["sim"]  # a view of the batch: rebuilt on the copy's
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.sim = _TeamOfTask(self.batch)

    @property
    def records(self) -> list[RobotRecord]:
        """The current episode's ledger, one :class:`RobotRecord` per robot."""
        return self.batch.records(0)

    @property
    def episode_seed(self) -> int | None:
        """The seed the current episode was built from (None before the first reset)."""
        return self.batch.cores[0].episode_seed

    @property
    def memory_steps(self) -> int:
        """The scale of the "steps since the last meeting" entries (``memory_steps`` of the factory)."""
        return self.batch.memory_steps

    @property
    def fdi_layers(self) -> tuple:
        """The batch's FDI layers, outermost first as the task stacks them: layer 1, then layer 2's of the team."""
        env = self.batch.env
        return (env.continuous, *env.cooperative[:1])

    @property
    def flat_layers(self) -> tuple[bool, bool]:
        """Whether layer 1 and layer 2 run: what ``FlatInfo`` encodes."""
        env = self.batch.env
        return env.continuous is not None, bool(env.cooperative)

    def _reset(self, seed, options) -> tuple[np.ndarray, dict]:
        """The batch reset with ``seed`` and ``options``: the team's (n, d) observations and nested infos."""
        if options is not None and not isinstance(options, Mapping):
            raise TypeError(f"options: expected a dict or None, got {type(options).__name__}")
        obs, infos = self.batch.reset(seed=[seed], options=[options])
        self.batch_infos = infos
        return obs[0], self.batch.team_infos(infos, 0)

    def _step(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool, bool, dict]:
        """One control step of the validated (n, 3) actions: (n, d) observations, (n,) rewards,
        terminated, truncated, nested infos."""
        obs, rewards, terms, truncs, infos = self.batch.step(rows[None])
        self.batch.env.idle_layer2(0)  # the diagnoser as the scalar wrapper's after every step
        self.batch_infos = infos
        return obs[0], rewards[0], bool(terms[0]), bool(truncs[0]), self.batch.team_infos(infos, 0)

    def render(self):
        return self.batch.render()

    def close(self):
        self.batch.close()


class ParallelView(ParallelEnv):
    """What the PettingZoo views of a batch of one share (:class:`ParallelTaskEnv`, the option layer's
    ``ParallelTeamOptions``): one observation and one action space for every robot (``_obs_space``,
    ``_act_space``), no wrapper inside (``unwrapped`` is the view), ``reset`` through ``_reset``, and
    the step's per-agent dicts (:meth:`_per_agent`). The team lives and ends together."""

    def observation_space(self, agent):
        return self._obs_space

    def action_space(self, agent):
        return self._act_space

    @property
    def unwrapped(self):
        return self

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self._reset(seed, options)
        self.agents = list(self.possible_agents)
        return dict(zip(self.possible_agents, obs)), infos

    def _per_agent(self, obs, rewards: list, terminated: bool, truncated: bool, infos: dict) -> tuple:
        """A step's outputs as PettingZoo's dicts; ``agents`` emptied at the episode's end."""
        agents = self.possible_agents
        if terminated or truncated:
            self.agents = []
        return (
            dict(zip(agents, obs)),
            dict(zip(agents, rewards)),
            dict.fromkeys(agents, terminated),
            dict.fromkeys(agents, truncated),
            infos,
        )


class ParallelTaskEnv(_TaskOfBatch, ParallelView):
    """The task as a PettingZoo parallel env (manual: :mod:`coopfdi_env.task.env`); a view of team 0 of
    ``TaskEnv(1, autoreset=False)``. After the episode's end ``agents`` is empty and ``step``
    raises ``ValueError`` until ``reset()``."""

    metadata = CoopFDIParallelEnv.metadata

    def __init__(self, **task_kwargs):
        self._init_batch("both", None, task_kwargs)
        self.possible_agents = list(self.batch.agents)
        self.agents: list[str] = []
        self._obs_space = self.batch.single_observation_space
        self._act_space = self.batch.single_action_space
        self.max_cycles = self.batch.max_cycles  # the episode's length in control steps (read only: the batch's)

    def step(self, actions: dict):
        if not isinstance(actions, dict):
            raise TypeError(f"actions: expected a dict {{agent: action}}, got {type(actions).__name__}")
        live = list(self.agents)  # all robots or none: the team lives and ends together
        unknown = [a for a in actions if a not in live]
        missing = [a for a in live if a not in actions]
        if unknown or missing:
            raise ValueError(f"actions: expected one action for each of {live}; unknown {unknown}, missing {missing}")
        if not live:
            raise ValueError("step() after the episode ended; call reset()")
        rows = stack_commands(actions, live, self._act_space.shape[0])
        obs, rewards, terminated, truncated, infos = self._step(rows)
        return self._per_agent(obs, rewards.tolist(), terminated, truncated, infos)


class GymTaskEnv(_TaskOfBatch, gymnasium.Env):
    """The task for one centralised controller (``n_robots`` 3: the team, both layers; 1: a robot
    alone, layer 1 only); the robots' actions and observations concatenated, the reward summed. A
    view of team 0 of ``TaskEnv(1, autoreset=False)`` that never ends by itself: the gym
    ids' TimeLimit truncates it."""

    metadata = CoopRobotsEnv.metadata

    def __init__(self, *, n_robots: int = 3, **task_kwargs):
        if isinstance(n_robots, bool) or n_robots not in (3, 1):
            raise ValueError(f"n_robots: expected 3 (the team, centralised) or 1 (a robot alone), got {n_robots!r}")
        if n_robots == 1:
            task_kwargs["n_robots"] = 1
        self._init_batch("both" if n_robots == 3 else "continuous", _NEVER, task_kwargs)
        self.n_robots = n = self.batch.n_robots
        one = self.batch.single_observation_space
        self.observation_space = spaces.Box(np.tile(one.low, n), np.tile(one.high, n), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (n * self.batch.single_action_space.shape[0],), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, infos = self._reset(seed, options)
        super().reset(seed=self.episode_seed)  # np_random from the episode's seed, as the core env seeds it
        return obs.reshape(-1), infos

    def step(self, action):
        rows = as_commands(action, self.action_space.shape).reshape(self.batch.n_robots, -1)
        obs, rewards, terminated, truncated, infos = self._step(rows)
        return obs.reshape(-1), float(rewards.sum()), terminated, truncated, infos


def make_task_parallel_env(
    *,
    max_cycles: int = MAX_CYCLES,
    rewards: RewardParams | None = None,
    faults: TaskFaults | None = None,
    memory_steps: int = 300,
    sample_count: str | int = "eq14",
    render_mode: str | None = None,
    **env_config,
) -> ParallelTaskEnv:
    """The task as a PettingZoo parallel env (see :mod:`coopfdi_env.task.env` for the manual).

    ``env_config``: the core env's keywords (``plant``, ``noise``, ``robot``, ``arena``,
    ``dt_s``, ``physics_substeps``); any other is rejected. Its ``faults`` keyword is replaced by
    the task's own (:class:`TaskFaults`).
    """
    return ParallelTaskEnv(
        max_cycles=max_cycles, rewards=rewards, faults=faults, memory_steps=memory_steps,
        sample_count=sample_count, render_mode=render_mode, **env_config,
    )  # fmt: skip


def make_task_gym_env(
    *,
    n_robots: int = 3,
    max_cycles: int = MAX_CYCLES,
    rewards: RewardParams | None = None,
    faults: TaskFaults | None = None,
    memory_steps: int = 300,
    sample_count: str | int = "eq14",
    render_mode: str | None = None,
    **env_config,
) -> GymTaskEnv:
    """The task as a gym env: the centralised team (``n_robots=3``) or one robot alone (1, layer 1 only).

    ``max_cycles`` sets the progress entry's scale and the longest valid onset; the episode ends
    at the TimeLimit of the gym id (300 steps). Build through
    ``gymnasium.make(TEAM_ID)`` or ``gymnasium.make(SINGLE_ID)``.
    """
    return GymTaskEnv(
        n_robots=n_robots, max_cycles=max_cycles, rewards=rewards, faults=faults, memory_steps=memory_steps,
        sample_count=sample_count, render_mode=render_mode, **env_config,
    )  # fmt: skip


def register_task_envs() -> None:
    """Register ``coopfdi_env/TeamDiagnosis-v0`` and ``coopfdi_env/SingleDiagnosis-v0`` (idempotent)."""
    from gymnasium.envs.registration import register, registry

    for env_id, n in ((TEAM_ID, 3), (SINGLE_ID, 1)):
        if env_id not in registry:
            register(
                id=env_id,
                entry_point="coopfdi_env.task:make_task_gym_env",
                vector_entry_point="coopfdi_env.task.vector:vector_task",
                max_episode_steps=MAX_CYCLES,
                kwargs={"n_robots": n},
            )
