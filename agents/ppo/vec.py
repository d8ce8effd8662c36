"""The SB3 side of the envs: the VecEnv with one sub-env per robot, and the training VecEnv built on it.

One policy drives every robot (parameter sharing): each robot of each team is one sub-env, so
SB3's PPO sees ``teams * n_robots`` independent-looking environments that share a network.
Sub-env ``k * n + a`` is robot ``a`` (in ``agents`` order) of team ``k``. The robots' observation
and action spaces must be identical (the coopfdi envs' are). One VecEnv, :class:`RobotVecEnv`,
over a batch of E teams stepped as one:

* the batched envs (``coopfdi_env.batched_env``, ``coopfdi_env.task.batched.TaskEnv``,
  ``TeamOptions``; the default backend);
* PettingZoo parallel envs, one per team, as a batch (:class:`~agents.ppo.parallel.ParallelBatch`:
  the scalar envs; ``coopfdi train --backend scalar``).

What SB3 expects of a VecEnv, and what it does (SuperSuit 3.11 does neither seeding nor
truncation info, hence a VecEnv of our own):

* ``seed(s)``: the next ``reset()`` starts team k from seed ``s + k`` (its robots share it); returns
  the per-sub-env list. ``reset()`` without a seed lets each team go on from its own generator
  (so the sequence of episodes is still a function of the seed); returns ``(num_envs, *obs_shape)``.
* ``step_wait()``: rewards per robot, ``dones = terminated or truncated``; every info carries
  ``TimeLimit.truncated`` (truncated and not terminated). When an episode ends (a coopfdi team
  ends together: all robots or none), each robot's info gets ``terminal_observation`` and the
  team is reset at once, so the returned observation is the new episode's first.
* ``env_method("action_masks")`` (for sb3-contrib's ``MaskablePPO``): each sub-env's robot's mask.

The training VecEnv (:func:`make_vec_env`) puts it under :class:`VecScaleObs`
(observations scaled to [-1, 1] by fixed bounds, :func:`scale_obs`), SB3's ``VecMonitor`` and, when
asked, ``VecFrameStack``; :class:`FrameStack` stacks the same way at evaluation.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnvWrapper, VecFrameStack, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from coopfdi_env.task import make_task_parallel_env
from coopfdi_env.task.batched import TaskEnv, TeamOptions
from coopfdi_env.task.options import OptionParams, ParallelTeamOptions
from coopfdi_env.task.workers import WorkerBatch

from .central import VecTeamObs
from .config import BACKENDS, training_seed
from .parallel import ParallelBatch, is_wrapped

__all__ = [
    "RobotVecEnv",
    "scale_obs",
    "FrameStack",
    "VecScaleObs",
    "training_batch",
    "make_vec_env",
]


# ------------------------------------------------------------------------------------------------
# One sub-env per robot
# ------------------------------------------------------------------------------------------------

_SPACES = spaces.Box | spaces.Discrete | spaces.MultiDiscrete | spaces.MultiBinary


class RobotVecEnv(VecEnv):
    """``RobotVecEnv(batch)``: a batch of E teams of n robots as E x n sub-envs, one per robot (module docstring).

    ``batch``: the core's batch (``coopfdi_env.batched_env``), the task's (``TaskEnv``), the option
    layer's (``TeamOptions``), a ``WorkerBatch`` of one of them, PettingZoo parallel envs as a batch
    (:class:`~agents.ppo.parallel.ParallelBatch`), or any object with their interface: ``num_envs``
    (E), ``n_robots``, ``agents``, ``single_observation_space`` and ``single_action_space`` per robot
    (fixed-shape spaces: Box, Discrete, MultiDiscrete, MultiBinary), ``reset(seed, options)`` ->
    ``(obs (E, n, ...), infos)``, ``step(actions (E, n, ...))`` -> observations, rewards ``(E, n)``,
    terminations and truncations ``(E,)`` per team or ``(E, n)`` per robot, and infos, a team that
    ends reset in the same step and its last observations in ``infos["final_obs"]``. Optional:
    ``action_masks()``, ``seed_states``/``set_seed_states``, ``envs``, ``infos["robot_infos"]``.

    Infos. With ``infos["robot_infos"]`` (per team, each robot's own info dict: ParallelBatch's, the
    PettingZoo env's) ``reset_infos`` hold them and each step's info is a copy of the robot's dict
    (for a team that ended, the last step's: ``infos["final_info"]["robot_infos"]``) with the keys
    of the contract added. Without (the batched envs: building the scalar env's nested dicts for
    every robot every step would cost more than the step) ``reset_infos`` hold each robot's
    ``episode_seed`` and the step's infos only the contract's keys. The batch's infos of the last
    reset or step are in ``last_infos`` (the batched envs' arrays: ``coopfdi_env.wrappers.batched``).

    ``set_options(options)``: one dict for every sub-env or one per sub-env; team k's next reset
    takes its first sub-env's (``options`` of the batch's reset, once; none set: no options).

    Attributes. A batch with ``envs`` (one env per team: ParallelBatch) answers per team: sub-envs
    ``k * n .. k * n + n - 1`` are ``envs[k]``. ``get_attr``, ``env_method`` give one answer per
    index in ``indices``, in order (as SB3's ``DummyVecEnv``); each team's env is read or called once
    per call and its answer given to each of its sub-envs there; ``set_attr`` sets it on each team's
    env once. ``env_is_wrapped(wrapper_class, indices)``: SB3's semantics (``DummyVecEnv`` asks
    ``env_util.is_wrapped`` per sub-env), through PettingZoo's wrapper chain
    (:func:`~agents.ppo.parallel.is_wrapped`): whether some wrapper around the sub-env's team env
    is a ``wrapper_class``. ``get_images`` renders each team once (``render_mode="rgb_array"``).
    A batch without ``envs`` is one object shared by every sub-env: ``get_attr`` reads the batch,
    ``set_attr`` and ``env_method`` raise ``AttributeError`` (set or call on ``.env``),
    ``env_is_wrapped`` is False and ``get_images`` is not there. Either way ``env_method("action_masks")``
    (for sb3-contrib's ``MaskablePPO``) of a batch with ``action_masks()`` gives each sub-env its
    robot's mask. ``wrapper_class`` must be a class: ``ContinuousFDI`` and ``CooperativeFDI`` are
    factories, the classes they build on a parallel env are ``ParallelContinuousFDI`` and
    ``ParallelCooperativeFDI``.

    ``snapshot()`` gives what the batch needs to go on exactly from here (the seeds of the current
    episodes, the teams' generators of the next seeds, the actions since the episodes began: the
    teams of a batch begin and end together), and ``restore(snapshot)`` on a new VecEnv over the
    same batch replays it and returns the observations; from there the two step alike, bit for bit
    (for ``coopfdi train --resume``). The batch needs ``seed_states``/``set_seed_states``
    (``resumable``).
    """

    def __init__(self, batch):
        missing = [a for a in ("num_envs", "n_robots", "agents", "single_observation_space", "single_action_space",
                               "step") if not hasattr(batch, a)]  # fmt: skip
        if missing:
            raise TypeError(
                f"batch: expected a batched env (coopfdi_env.batched_env, TaskEnv, TeamOptions, or PettingZoo "
                f"parallel envs as ParallelBatch(env_fns)), got {type(batch).__name__} (no {', '.join(missing)})"
            )
        self.env = batch
        obs_space, act_space = batch.single_observation_space, batch.single_action_space
        if not isinstance(obs_space, _SPACES) or not isinstance(act_space, _SPACES):
            raise TypeError(
                f"batch: expected Box, Discrete, MultiDiscrete or MultiBinary spaces, got {obs_space}, {act_space}"
            )
        if len(batch.agents) != batch.n_robots:
            raise ValueError(f"batch: expected {batch.n_robots} agents (n_robots), got {list(batch.agents)}")
        self.agents = list(batch.agents)
        self.n_agents = len(self.agents)
        self.n_teams = int(batch.num_envs)
        super().__init__(self.n_teams * self.n_agents, obs_space, act_space)
        self._seed: int | None = None  # team k's next reset starts from _seed + k; None: its own generator
        self.actions: np.ndarray | None = None
        self.last_infos: dict = {}
        self._begun: dict | None = None  # the current episodes' seeds and seed generators; actions since

    @property
    def resumable(self) -> bool:
        """Whether the batch keeps its seed generators (``seed_states``), which :meth:`snapshot` needs."""
        return hasattr(self.env, "seed_states")

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        if seed is None:
            seed = int(np.random.randint(0, 2**31 - 1))  # as SB3's VecEnv.seed does
        self._seed = int(seed)
        return [self._seed + k for k in range(self.n_teams) for _ in range(self.n_agents)]

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        super().set_options(options)
        if len(self._options) != self.num_envs:
            raise ValueError(f"options: expected a dict or one per sub-env ({self.num_envs}), got {len(self._options)}")

    def _obs(self, obs: np.ndarray) -> np.ndarray:
        return obs.reshape(self.num_envs, *self.observation_space.shape)

    def reset(self) -> VecEnvObs:
        team_options = [self._options[k * self.n_agents] for k in range(self.n_teams)]
        if any(team_options):
            obs, self.last_infos = self.env.reset(seed=self._seed, options=[o or None for o in team_options])
        else:
            obs, self.last_infos = self.env.reset(seed=self._seed)
        self._started()
        return self._obs(obs)

    def _started(self) -> None:
        """After the batch's reset: seed and options used, reset infos, the episodes' snapshot begun."""
        self._seed = None
        self._reset_seeds()
        self._reset_options()
        self._set_reset_infos(np.ones(self.n_teams, dtype=bool))
        self._began()

    def _began(self) -> None:
        if self.resumable:
            seeds = [int(s) for s in self.last_infos["episode_seed"]]
            self._begun = {"seeds": seeds, "seed_states": self.env.seed_states(), "actions": []}

    def snapshot(self) -> dict:
        """What :meth:`restore` needs to go on exactly from here (see the class docstring)."""
        if self._begun is None:
            raise RuntimeError("snapshot(): reset first (and the batch needs seed_states())")
        return {k: list(v) for k, v in self._begun.items()}

    def restore(self, snapshot: dict) -> VecEnvObs:
        """Replay :meth:`snapshot`'s episodes to where it was taken; returns the observations then."""
        if not isinstance(snapshot, dict) or set(snapshot) != {"seeds", "seed_states", "actions"}:
            raise ValueError(f"snapshot: expected what snapshot() returned, got {type(snapshot).__name__}")
        if not self.resumable:
            raise TypeError(f"restore(): the batch keeps no seed generators (seed_states), {type(self.env).__name__}")
        obs, self.last_infos = self.env.reset(seed=list(snapshot["seeds"]))
        self.env.set_seed_states(snapshot["seed_states"])
        self._started()
        out = self._obs(obs)
        for actions in snapshot["actions"]:
            self.step_async(actions)
            out, _, dones, _ = self.step_wait()
            if dones.any():
                raise ValueError("snapshot: its actions run past the end of its episodes")
        return out

    def _own_infos(self, infos: dict) -> list[dict] | None:
        """Each sub-env's robot's own info dict from a batch's ``infos["robot_infos"]``, or None."""
        rows = infos.get("robot_infos")
        return None if rows is None else [rows[k][a] for k in range(self.n_teams) for a in range(self.n_agents)]

    def _set_reset_infos(self, teams: np.ndarray) -> None:
        own = self._own_infos(self.last_infos)
        seeds = self.last_infos["episode_seed"] if own is None else None
        for k in np.flatnonzero(teams).tolist():
            for a in range(self.n_agents):
                idx = k * self.n_agents + a
                self.reset_infos[idx] = own[idx] if own is not None else {"episode_seed": int(seeds[k])}

    def _robots(self, flags: np.ndarray) -> np.ndarray:
        """Per-team (E,) or per-robot (E, n) flags as one per sub-env."""
        return np.repeat(flags, self.n_agents) if flags.ndim == 1 else flags.reshape(-1).copy()

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        if actions.shape[:1] != (self.num_envs,):
            raise ValueError(f"actions: expected {self.num_envs} rows (one per robot), got shape {actions.shape}")
        self.actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self.actions is None:
            raise RuntimeError("step_wait() without step_async(actions)")
        actions, self.actions = self.actions, None
        e, n = self.env, self.n_agents
        obs, rewards, terms, truncs, self.last_infos = e.step(actions.reshape(e.num_envs, n, *self.action_space.shape))
        if self._begun is not None:
            self._begun["actions"].append(np.array(actions, copy=True))
        ended = self._robots(terms | truncs)
        limit = self._robots(truncs & ~terms)
        own = self._own_infos(self.last_infos.get("final_info", self.last_infos))
        infos: list[dict] = [{**(own[i] if own else {}), "TimeLimit.truncated": bool(t)} for i, t in enumerate(limit)]
        if ended.any():
            teams = ended.reshape(self.n_teams, n).any(axis=1)
            final = self._obs(self.last_infos["final_obs"])
            for idx in np.flatnonzero(ended).tolist():
                infos[idx]["terminal_observation"] = final[idx].copy()
            self._set_reset_infos(teams)
            if teams.all():  # the teams of a batch end together: new episodes begin
                self._began()
        return self._obs(obs), rewards.reshape(-1).astype(np.float32), ended, infos

    def close(self) -> None:
        close = getattr(self.env, "close", None)  # a WorkerBatch ends its processes
        if close is not None:
            close()

    # ------------------------------------------------------------------ attributes
    def _per_team(self, answer: Callable[[Any], Any], indices: VecEnvIndices) -> list[Any]:
        """``answer(envs[k])`` of each sub-env's team k, once per team, one entry per index."""
        teams = [range(self.num_envs)[i] // self.n_agents for i in self._get_indices(indices)]
        answers: dict[int, Any] = {}
        for k in teams:
            if k not in answers:
                answers[k] = answer(self.env.envs[k])
        return [answers[k] for k in teams]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if hasattr(self.env, "envs"):
            return self._per_team(lambda env: getattr(env, attr_name), indices)
        if attr_name == "render_mode":  # a batch does not render: render one team with the scalar env and its seed
            return [getattr(self.env, attr_name, None) for _ in self._get_indices(indices)]
        return [getattr(self.env, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if not hasattr(self.env, "envs"):
            raise AttributeError("set_attr: the sub-envs of a batch share one env; set the attribute on .env")
        self._per_team(lambda env: setattr(env, attr_name, value), indices)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Each sub-env's team env's method (a batch with ``envs``); ``"action_masks"`` of a batch
        with ``action_masks()``: each sub-env's robot's mask (class docstring)."""
        if (
            method_name == "action_masks"
            and hasattr(self.env, "action_masks")
            and not method_args
            and not method_kwargs
        ):
            masks = np.asarray(self.env.action_masks()).reshape(self.num_envs, -1)
            return [masks[i] for i in self._get_indices(indices)]
        if hasattr(self.env, "envs"):
            return self._per_team(lambda env: getattr(env, method_name)(*method_args, **method_kwargs), indices)
        raise AttributeError(
            f"env_method({method_name!r}): the sub-envs of a batch share one env; call the method on .env "
            "(action_masks() is answered per sub-env, for a batch of the option layer)"
        )

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """Per sub-env in ``indices``: whether its team env is wrapped in ``wrapper_class`` (class docstring)."""
        if not isinstance(wrapper_class, type):
            name = getattr(wrapper_class, "__name__", None)
            hint = (
                f"; {name} is a factory, pass the class it returns (Parallel{name})"
                if name in ("ContinuousFDI", "CooperativeFDI")
                else ""
            )
            raise TypeError(f"wrapper_class: expected a class, got {wrapper_class!r}{hint}")
        if hasattr(self.env, "envs"):
            return self._per_team(lambda env: is_wrapped(env, wrapper_class), indices)
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        if not hasattr(self.env, "envs"):
            return super().get_images()
        return self._per_team(lambda env: env.render() if self.render_mode == "rgb_array" else None, None)


# ------------------------------------------------------------------------------------------------
# The training VecEnv
# ------------------------------------------------------------------------------------------------


def scale_obs(obs: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Affine map of the observation space's box onto [-1, 1] (float32)."""
    return ((2.0 * (obs - low) / (high - low)) - 1.0).astype(np.float32)


class FrameStack:
    """The last ``k`` scaled observations of each robot, oldest first, zeros before the episode's first.

    The same layout as SB3's ``VecFrameStack`` over the training VecEnv (which pads with zeros at a
    reset), so a policy trained there sees the same input here: in the warm start's data and at
    evaluation.
    """

    def __init__(self, k: int, n_robots: int, dim: int):
        self.k, self.n, self.dim = int(k), int(n_robots), int(dim)
        self.reset()

    def reset(self) -> None:
        self.frames = np.zeros((self.n, self.k, self.dim), np.float32)

    def push(self, scaled: np.ndarray) -> np.ndarray:
        """Add one (n_robots, dim) observation; the stacked (n_robots, k * dim) input."""
        self.frames[:, :-1] = self.frames[:, 1:]
        self.frames[:, -1] = scaled
        return self.frames.reshape(self.n, -1).copy()


class VecScaleObs(VecEnvWrapper):
    """Observations scaled to [-1, 1] by the wrapped VecEnv's observation bounds."""

    def __init__(self, venv):
        space = venv.observation_space
        self.low, self.high = space.low.astype(np.float64), space.high.astype(np.float64)
        super().__init__(venv, observation_space=spaces.Box(-1.0, 1.0, space.shape, np.float32))

    def reset(self):
        return scale_obs(self.venv.reset(), self.low, self.high)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = scale_obs(info["terminal_observation"], self.low, self.high)
        return scale_obs(obs, self.low, self.high), rewards, dones, infos


def training_batch(num_envs: int, options: dict | None, env_kwargs: dict):
    """The batch of ``num_envs`` training teams: the option layer, or the plain task (module-level,
    so that worker processes can build it)."""
    if options is not None:
        return TeamOptions(num_envs, OptionParams(**options), **env_kwargs)
    return TaskEnv(num_envs, **env_kwargs)


def make_vec_env(
    n_envs: int,
    seed: int | None,
    env_kwargs: dict | None = None,
    frame_stack: int = 1,
    options: dict | None = None,
    team_obs: bool = False,
    backend: str = "batched",
    workers: int = 1,
):
    """The training VecEnv: ``n_envs`` task envs, one sub-env per robot, scaled, monitored, and
    the last ``frame_stack`` observations stacked (SB3's ``VecFrameStack``) when that is > 1.
    ``options`` (``OptionParams``
    keywords): each task env under the option layer (``coopfdi_env.task.options.ParallelTeamOptions``).
    ``team_obs``: each robot sees its team's observations too (``agents.ppo.central.VecTeamObs``,
    for a centralised critic).

    ``backend``: ``"batched"`` (default) steps the ``n_envs`` teams as one batch
    (``coopfdi_env.task.batched``, exact seed mode); ``"scalar"`` one scalar env per team
    (``ParallelBatch``); either under ``RobotVecEnv``. The two give the same episodes bit for bit, so the
    same training run. ``workers`` > 1 (batched only) splits the batch over that many processes
    (``coopfdi_env.task.workers.WorkerBatch``): again the same episodes."""
    kw = dict(env_kwargs or {})
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")

    def make():
        if options is not None:
            return ParallelTeamOptions(params=OptionParams(**options), **kw)
        return make_task_parallel_env(**kw)

    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= int(n_envs):
        raise ValueError(f"workers: expected an int in [1, n_envs = {n_envs}], got {workers!r}")
    if workers > 1 and backend == "scalar":
        raise ValueError("workers: more than 1 needs backend='batched' (the scalar envs run in this process)")
    if backend == "scalar":
        venv = RobotVecEnv(ParallelBatch([make for _ in range(int(n_envs))]))
    else:
        build = functools.partial(training_batch, options=options, env_kwargs=kw)
        venv = RobotVecEnv(build(int(n_envs)) if workers == 1 else WorkerBatch(build, int(n_envs), workers))
    if seed is not None:
        venv.seed(training_seed(seed))
    venv = VecScaleObs(venv)
    if team_obs:
        venv = VecTeamObs(venv, len(venv.venv.agents))
    venv = VecMonitor(venv)
    return VecFrameStack(venv, int(frame_stack)) if int(frame_stack) > 1 else venv
