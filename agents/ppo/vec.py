"""The SB3 side of the envs: VecEnvs with one sub-env per robot, and the training VecEnv built on them.

One policy drives every robot (parameter sharing): each robot of each team is one sub-env, so
SB3's PPO sees ``teams * n_robots`` independent-looking environments that share a network.
Sub-env ``k * n + a`` is robot ``a`` (in ``agents`` order) of team ``k``. The robots' observation
and action spaces must be identical (the coopfdi envs' are). Two adapters, one contract
(:class:`RobotVecEnv`):

* :class:`ParallelVecEnv` over PettingZoo parallel envs, one per team (the scalar envs;
  ``coopfdi train --backend scalar``);
* :class:`BatchedSB3VecEnv` over a batch of E teams stepped as one (``coopfdi_env.batched_env``,
  ``coopfdi_env.task.batched.TaskEnv``, ``TeamOptions``; the default backend).

What SB3 expects of a VecEnv, and what both do (SuperSuit 3.11 does neither seeding nor
truncation info, hence adapters of our own):

* ``seed(s)``: the next ``reset()`` starts team k from seed ``s + k`` (its robots share it); returns
  the per-sub-env list. ``reset()`` without a seed lets each team go on from its own generator
  (so the sequence of episodes is still a function of the seed); returns ``(num_envs, *obs_shape)``.
* ``step_wait()``: rewards per robot, ``dones = terminated or truncated``; every info carries
  ``TimeLimit.truncated`` (truncated and not terminated). When an episode ends (a coopfdi team
  ends together: all robots or none), each robot's info gets ``terminal_observation`` and the
  team is reset at once, so the returned observation is the new episode's first.
* ``env_method("action_masks")`` (for sb3-contrib's ``MaskablePPO``): each sub-env's robot's mask.

The training VecEnv (:func:`make_vec_env`) puts one of them under :class:`VecScaleObs`
(observations scaled to [-1, 1] by fixed bounds, :func:`scale_obs`), SB3's ``VecMonitor`` and, when
asked, ``VecFrameStack``; :class:`FrameStack` stacks the same way at evaluation.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo.utils.conversions import aec_to_parallel_wrapper, parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import BaseParallelWrapper, BaseWrapper
from stable_baselines3.common.vec_env import VecEnvWrapper, VecFrameStack, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from coopfdi_env.task import make_task_parallel_env
from coopfdi_env.task.batched import TaskEnv, TeamOptions
from coopfdi_env.task.options import OptionParams, ParallelTeamOptions
from coopfdi_env.task.workers import WorkerBatch

from .central import VecTeamObs
from .config import BACKENDS, training_seed

__all__ = [
    "RobotVecEnv",
    "ParallelVecEnv",
    "BatchedSB3VecEnv",
    "scale_obs",
    "FrameStack",
    "VecScaleObs",
    "training_batch",
    "make_vec_env",
]


# ------------------------------------------------------------------------------------------------
# One sub-env per robot
# ------------------------------------------------------------------------------------------------


class RobotVecEnv(VecEnv):
    """What both adapters share: the sub-env of each robot, the seeds of the next reset, the actions."""

    def __init__(self, n_teams: int, agents: Sequence[str], observation_space, action_space):
        self.agents = list(agents)
        self.n_agents = len(self.agents)
        self.n_teams = int(n_teams)
        super().__init__(self.n_teams * self.n_agents, observation_space, action_space)
        self._seed: int | None = None  # team k's next reset starts from _seed + k; None: its own generator
        self.actions: np.ndarray | None = None

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        if seed is None:
            seed = int(np.random.randint(0, 2**31 - 1))  # as SB3's VecEnv.seed does
        self._seed = int(seed)
        return [self._seed + k for k in range(self.n_teams) for _ in range(self.n_agents)]

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        if actions.shape[:1] != (self.num_envs,):
            raise ValueError(f"actions: expected {self.num_envs} rows (one per robot), got shape {actions.shape}")
        self.actions = actions

    def _take_actions(self) -> np.ndarray:
        """The actions of ``step_async``, once."""
        if self.actions is None:
            raise RuntimeError("step_wait() without step_async(actions)")
        actions, self.actions = self.actions, None
        return actions


class ParallelVecEnv(RobotVecEnv):
    """``ParallelVecEnv([make_env, make_env, ...])``: one PettingZoo parallel env per team (module docstring).

    ``set_options``: one options dict per parallel env (taken from the env's first sub-env), for
    the next reset. ``get_attr``, ``set_attr``, ``env_method`` reach the parallel env behind a
    sub-env; ``get_images`` renders each parallel env once per robot.

    ``env_is_wrapped(wrapper_class, indices)``: SB3's semantics (``DummyVecEnv`` asks
    ``stable_baselines3.common.env_util.is_wrapped``, which walks the ``gymnasium.Wrapper`` chain
    by ``.env``): for each sub-env, whether some wrapper around its parallel env is an instance of
    ``wrapper_class``. The chain is PettingZoo's: ``BaseParallelWrapper.env`` (the coopfdi
    wrappers, ``FlatInfo``, SuperSuit's parallel wrappers), the AEC ``BaseWrapper.env``, and the
    conversions ``aec_to_parallel_wrapper.aec_env`` / ``parallel_to_aec_wrapper.env``; the base env
    itself is not a wrapper. The robots of one parallel env share its answer. ``wrapper_class``
    must be a class: ``ContinuousFDI`` and ``CooperativeFDI`` are factories, the classes they build
    on a parallel env are ``ParallelContinuousFDI`` and ``ParallelCooperativeFDI``.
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
        super().__init__(len(self.envs), agents, obs_space, act_space)
        self._env_options: list[dict] = [{} for _ in self.envs]
        self.buf_obs = np.zeros((self.num_envs, *obs_space.shape), dtype=obs_space.dtype)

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
            obs, infos = env.reset(seed=None if self._seed is None else self._seed + k, options=options)
            self._obs_into(k, obs)
            for a, agent in enumerate(self.agents):
                self.reset_infos[k * self.n_agents + a] = infos.get(agent, {})
        self._seed = None
        self._env_options = [{} for _ in self.envs]
        self._reset_seeds()
        self._reset_options()
        return self.buf_obs.copy()

    def step_wait(self) -> VecEnvStepReturn:
        actions = self._take_actions()
        n = self.n_agents
        rewards = np.zeros(self.num_envs, dtype=np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        for k, env in enumerate(self.envs):
            acts = {agent: actions[k * n + a] for a, agent in enumerate(self.agents)}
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
        """Per sub-env in ``indices``: whether its parallel env is wrapped in ``wrapper_class`` (class docstring)."""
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
    """``stable_baselines3.common.env_util.is_wrapped`` through PettingZoo's wrappers too (ParallelVecEnv)."""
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


class BatchedSB3VecEnv(RobotVecEnv):
    """``BatchedSB3VecEnv(env)``: a batch of E teams of n robots as E x n sub-envs (module docstring).

    ``env``: the core's batch (``coopfdi_env.batched_env``), the task's (``TaskEnv``), the
    option layer's (``TeamOptions``), or any object with their interface (``num_envs``,
    ``n_robots``, ``single_observation_space`` and ``single_action_space`` per robot,
    ``reset(seed)``, ``step(actions)`` with the same-step reset and ``infos["final_obs"]``).
    ``reset_infos`` hold each robot's ``episode_seed``. The per-robot info dicts carry only the
    keys of the contract (building the scalar env's nested dicts for every robot every step would
    cost more than the step); the batched infos of the last step are in ``last_infos`` (arrays, see
    ``coopfdi_env.wrappers.batched``).

    ``snapshot()`` gives what the batch needs to go on exactly from here (the seeds of the current
    episodes, the teams' generators of the next seeds, the actions since the episodes began: the
    teams of a batch begin and end together), and ``restore(snapshot)`` on a new VecEnv over the
    same batch replays it and returns the observations; from there the two step alike, bit for bit
    (for ``coopfdi train --resume``). The batch needs ``seed_states``/``set_seed_states``.
    """

    def __init__(self, env):
        missing = [a for a in ("num_envs", "n_robots", "single_observation_space", "single_action_space", "step")
                   if not hasattr(env, a)]  # fmt: skip
        if missing:
            raise TypeError(
                f"env: expected a batched env (coopfdi_env.batched_env, TaskEnv, TeamOptions), "
                f"got {type(env).__name__} (no {', '.join(missing)})"
            )
        self.env = env
        obs_space, act_space = env.single_observation_space, env.single_action_space
        if not isinstance(obs_space, spaces.Box) or not isinstance(act_space, spaces.Box | spaces.Discrete):
            raise TypeError(f"env: expected Box observations and Box or Discrete actions, got {obs_space}, {act_space}")
        if len(env.agents) != env.n_robots:
            raise ValueError(f"env: expected {env.n_robots} agents (n_robots), got {list(env.agents)}")
        super().__init__(env.num_envs, env.agents, obs_space, act_space)
        self.last_infos: dict = {}
        self._begun: dict | None = None  # the current episodes' seeds and seed generators; actions since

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
        """What :meth:`restore` needs to go on exactly from here (see the class docstring)."""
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

    def step_wait(self) -> VecEnvStepReturn:
        actions = self._take_actions()
        e, n = self.env, self.n_agents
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
    (``coopfdi_env.task.batched``, exact seed mode, under ``BatchedSB3VecEnv``); ``"scalar"`` one
    scalar env per team (``ParallelVecEnv``). The two give the same episodes bit for bit, so the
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
        venv = ParallelVecEnv([make for _ in range(int(n_envs))])
    else:
        build = functools.partial(training_batch, options=options, env_kwargs=kw)
        venv = BatchedSB3VecEnv(build(int(n_envs)) if workers == 1 else WorkerBatch(build, int(n_envs), workers))
    if seed is not None:
        venv.seed(training_seed(seed))
    venv = VecScaleObs(venv)
    if team_obs:
        venv = VecTeamObs(venv, len(venv.venv.agents))
    venv = VecMonitor(venv)
    return VecFrameStack(venv, int(frame_stack)) if int(frame_stack) > 1 else venv
