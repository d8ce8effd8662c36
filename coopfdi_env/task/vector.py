"""Gymnasium vector envs for every coopfdi gym id: the batch, one team (or robot) per sub-env.

``gymnasium.make_vec(id, num_envs, **kwargs)`` on a ``coopfdi_env/*`` id gives a
:class:`TeamVectorEnv` (``vector_entry_point`` is registered for every id and is make_vec's
default mode for them; ``vectorization_mode="sync"`` still gives Gymnasium's ``SyncVectorEnv`` of
``gymnasium.make(id)``). ``kwargs`` are the scalar env's keywords (``max_cycles``, ``noise``,
``plant``, ...; ``max_steps`` on the core ids) plus these:

| keyword | meaning |
|---|---|
| ``autoreset_mode`` | ``gymnasium.vector.AutoresetMode.NEXT_STEP`` (default, as ``SyncVectorEnv``) or ``SAME_STEP`` (TorchRL's ``GymWrapper`` takes this one); a str ``"NextStep"``/``"SameStep"`` too |
| ``truth`` | put the ground truth in the infos (``truth_*`` keys); default False |
| ``seed_mode`` | the batch's seed mode: ``"exact"`` (default; each sub-env is the scalar env with its seed, bit for bit) or ``"fast"`` (one noise generator for the batch) |

Sub-env k is the scalar env of the id: the same observation and action spaces
(``single_observation_space``, ``single_action_space``), reward (the sum over the robots),
terminations (none) and truncations. ``reset(seed=s)`` starts sub-env k as ``gymnasium.make(id)``
reset with seed ``s + k`` (a list gives each its own; None: drawn); in exact seed mode every
observation, reward and info then equals ``make_vec(id, vectorization_mode="sync")``'s with
``FlatInfo`` on each sub-env. Later episodes continue each sub-env's own seed sequence, as the
scalar env's ``reset(seed=None)``.

**Infos** are those of :func:`coopfdi_env.FlatInfo` on the scalar env, batched: every key of its
table with the leading axes (num_envs, n_robots); numeric codes and ``<key>_valid`` masks, no NaN;
no ground truth unless ``truth=True``. On the option layer, ``info["action_mask"]`` is
(num_envs, n, n_options) and :meth:`TeamVectorEnv.action_masks` gives the same, flat per sub-env.

**Episode end.** No termination; truncation after the gym id's ``max_episode_steps`` (its
TimeLimit: 600 steps on the core ids, 300 on the task's; a make_vec keyword, as for
``gymnasium.make``), which may differ from the horizon the fault onsets are drawn within
(``max_steps`` / ``max_cycles``, as on the scalar envs); the option layer ends with its task
(``max_cycles`` control steps).

**Autoreset.** All sub-envs start at ``reset()`` and truncate at the same step count, so they
end together:

* ``NEXT_STEP``: that step returns each sub-env's last observation and infos; the next ``step``
  ignores its actions, starts every sub-env's next episode and returns its first observation,
  reward 0, no termination or truncation, and the reset's infos;
* ``SAME_STEP``: that step returns the next episode's first observation and the reset's infos,
  with ``info["final_obs"]`` (an object array of the last observations, one per sub-env),
  ``info["final_info"]`` (the last infos, each key with its ``_key`` mask) and the masks
  ``info["_final_obs"]``, ``info["_final_info"]``: Gymnasium's own layout.

The task's per-episode ledgers (the task and the option layer) stay out of the infos:
``env.records(k)`` is sub-env k's ledger of its current episode, and ``env.final_records[k]`` its
ledger of the episode that ended last (a list of ``RobotRecord``, set at the step that ends it).

Bad input (a wrong shape or dtype, NaN, an option index out of range, an unknown autoreset mode)
raises ``ValueError``/``TypeError`` before anything changes, and the env steps on.
"""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from coopfdi_env.sim.batched import SEED_LIMIT
from coopfdi_env.sim.envs import as_commands
from coopfdi_env.wrappers.batched import BatchedTeamEnv
from coopfdi_env.wrappers.flat_info import InfoFlattener

from .batched import TaskEnv, TeamOptions, per_team
from .env import MAX_CYCLES

__all__ = ["TeamVectorEnv", "vector_coop_robots", "vector_options", "vector_single_robot", "vector_task"]

_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)


def _autoreset_mode(mode) -> AutoresetMode:
    try:
        mode = AutoresetMode(mode)
    except ValueError:
        mode = None
    if mode not in _MODES:
        raise ValueError(f"autoreset_mode: expected AutoresetMode.NEXT_STEP or SAME_STEP, got {mode!r}")
    return mode


class TeamVectorEnv(gymnasium.vector.VectorEnv):
    """A ``gymnasium.vector.VectorEnv`` over one coopfdi batch; see the module docstring.

    ``batch``: a ``BatchedTeamEnv`` (layers "none": the core envs), a ``TaskEnv`` or a
    ``TeamOptions``; each of its teams is one sub-env, a centralised controller of its
    robots (observations and Box actions concatenated robot by robot; option indices as
    ``MultiDiscrete``).
    """

    def __init__(self, batch, *, autoreset_mode=AutoresetMode.NEXT_STEP, truth: bool = False):
        if not isinstance(batch, (BatchedTeamEnv, TaskEnv, TeamOptions)):
            raise TypeError(f"batch: expected a BatchedTeamEnv, TaskEnv or TeamOptions, got {type(batch).__name__}")
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.metadata = {"autoreset_mode": self.autoreset_mode, "render_modes": []}
        self.batch = batch
        self.num_envs, n = batch.num_envs, batch.n_robots
        self._n = n
        robot_obs, robot_act = batch.single_observation_space, batch.single_action_space
        self.single_observation_space = spaces.Box(
            np.tile(robot_obs.low, n), np.tile(robot_obs.high, n), dtype=np.float32
        )
        self._options = isinstance(robot_act, spaces.Discrete)
        if self._options:
            self.single_action_space = spaces.MultiDiscrete([int(robot_act.n)] * n)
        else:
            self.single_action_space = spaces.Box(-1.0, 1.0, (n * robot_act.shape[0],), dtype=np.float32)
        self._robot_act = robot_act
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        layers = batch.task.env if isinstance(batch, TeamOptions) else getattr(batch, "env", batch)
        self.flatten = InfoFlattener(
            continuous=layers.continuous is not None,
            cooperative=bool(layers.cooperative),
            n_options=int(robot_act.n) if self._options else None,
            truth=truth,
        )
        self._pending: tuple[np.ndarray, dict] | None = None  # NEXT_STEP: the next episodes' start
        self._core = isinstance(batch, BatchedTeamEnv)
        if self._core and batch.autoreset:
            raise ValueError(
                "batch: expected a BatchedTeamEnv with autoreset=False (this env restarts its teams), got autoreset=True"
            )
        self._rngs: list[np.random.Generator] = []
        self.final_records: dict[int, list] = {}  # sub-env k: the ledger of its last ended episode

    def reset(self, *, seed=None, options=None):
        """Start every sub-env (sub-env k from ``seed + k``, or ``seed[k]``); ``options``: the scalar
        env's reset options, one dict for all or a sequence of one per sub-env. Returns ``(obs, infos)``."""
        if self._core:  # episode seeds drawn as the gym env draws them, from a generator per sub-env
            seeds, _ = per_team(seed, None, self.num_envs)
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
            seed = [int(g.integers(0, SEED_LIMIT)) if s is None else s for g, s in zip(self._rngs, seeds)]
        obs, infos = self.batch.reset(seed=seed, options=options)
        self._pending = None
        return self._flat_obs(obs), self._infos(infos)

    def step(self, actions):
        """One step of every sub-env; returns ``(obs, rewards, terminations, truncations, infos)``."""
        acts = self._actions(actions)  # checked before anything changes, even when ignored below
        E = self.num_envs
        if self._pending is not None:  # NEXT_STEP: the step after the end starts the next episodes
            obs, infos = self._pending
            self._pending = None
            no = np.zeros(E, dtype=bool)
            return obs, np.zeros(E), no, no.copy(), infos
        obs, rewards, terms, truncs, infos = self.batch.step(acts)
        reward = rewards.sum(axis=1).astype(np.float64)
        ended = terms | truncs
        if not ended.any():
            return self._flat_obs(obs), reward, terms, truncs, self._infos(infos)
        if not ended.all():  # lockstep: all start at reset() and truncate after max_cycles
            raise RuntimeError(f"sub-envs {np.flatnonzero(ended).tolist()} ended alone; they must end together")
        self.final_records = dict(infos.get("final_records", {}))
        if self._core:  # the batch waits (autoreset=False): the next episodes' seeds are drawn here
            last_obs, last_info = self._flat_obs(obs), self._infos(infos)
            obs, infos = self.batch.restart(ended, [int(g.integers(0, SEED_LIMIT)) for g in self._rngs])
        else:
            last_obs, last_info = self._flat_obs(infos["final_obs"]), self._infos(infos["final_info"])
        first_obs, first_info = self._flat_obs(obs), self._infos(infos)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._pending = (first_obs, first_info)
            return last_obs, reward, terms, truncs, last_info
        final_obs = np.empty(E, dtype=object)
        final_obs[:] = list(last_obs)
        first_info["final_obs"], first_info["_final_obs"] = final_obs, ended.copy()
        first_info["final_info"], first_info["_final_info"] = last_info, ended.copy()
        return first_obs, reward, terms, truncs, first_info

    def action_masks(self) -> np.ndarray:
        """The option layer's masks, int8 ``(num_envs, n * n_options)``: row k is sub-env k's
        ``GymTeamOptions.action_masks()`` (sb3-contrib's flat layout)."""
        if not self._options:
            raise AttributeError("action_masks(): only the option layer (coopfdi_env/TeamOptions-v1) has masks")
        return self.batch.action_masks().reshape(self.num_envs, -1)

    def records(self, k: int):
        """Sub-env k's ledger of its current episode (the task and the option layer)."""
        if isinstance(self.batch, BatchedTeamEnv):
            raise AttributeError("records(): only the task and the option layer keep ledgers")
        return self.batch.records(k)

    def _infos(self, infos: dict) -> dict:
        """The batch's infos as the flat keys, each with its ``_key`` mask (every sub-env has it)."""
        flat = self.flatten.arrays(infos)
        for key in list(flat):
            flat[f"_{key}"] = np.ones(self.num_envs, dtype=bool)
        return flat

    def _flat_obs(self, obs: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(obs, dtype=np.float32).reshape(self.num_envs, -1)

    def _actions(self, actions) -> np.ndarray:
        E, n = self.num_envs, self._n
        if not self._options:
            rows = as_commands(actions, self.action_space.shape, "actions")
            return rows.reshape(E, n, -1)
        a = np.asarray(actions)
        if a.shape != (E, n) or not (np.issubdtype(a.dtype, np.integer) or _whole(a)):
            raise ValueError(
                f"actions: expected ({E}, {n}) option indices (MultiDiscrete {self.single_action_space.nvec.tolist()} "
                f"per sub-env), got {actions!r}"
            )
        a = a.astype(np.int64)
        if np.any((a < 0) | (a >= self._robot_act.n)):
            raise ValueError(f"actions: expected each option index in [0, {self._robot_act.n}), got {a.tolist()}")
        return a


def _whole(a: np.ndarray) -> bool:
    return np.issubdtype(a.dtype, np.floating) and bool(np.all(np.isfinite(a) & (a == np.round(a))))


def vector_single_robot(num_envs: int, **kwargs) -> TeamVectorEnv:
    """``coopfdi_env/SingleRobot-v0`` as a vector env (:func:`_vector_core` with one robot)."""
    return _vector_core(num_envs, n_robots=1, **kwargs)


def vector_coop_robots(num_envs: int, **kwargs) -> TeamVectorEnv:
    """``coopfdi_env/CoopRobots-v0`` as a vector env (:func:`_vector_core` with three robots)."""
    return _vector_core(num_envs, n_robots=3, **kwargs)


def _vector_core(
    num_envs: int,
    *,
    n_robots: int,
    max_steps: int = 600,
    max_episode_steps: int | None = None,
    autoreset_mode=AutoresetMode.NEXT_STEP,
    truth: bool = False,
    seed_mode: str = "exact",
    **config,
) -> TeamVectorEnv:
    """The core env of ``n_robots`` as a vector env; ``config``: the core env's keywords."""
    batch = BatchedTeamEnv(
        num_envs,
        layers="none",
        autoreset=False,
        seed_mode=seed_mode,
        max_cycles=max_steps,
        episode_steps=max_episode_steps,
        n_robots=n_robots,
        **config,
    )
    return TeamVectorEnv(batch, autoreset_mode=autoreset_mode, truth=truth)


def vector_task(
    num_envs: int,
    *,
    n_robots: int = 3,
    max_cycles: int = MAX_CYCLES,
    max_episode_steps: int | None = None,
    autoreset_mode=AutoresetMode.NEXT_STEP,
    truth: bool = False,
    seed_mode: str = "exact",
    **task_kwargs,
) -> TeamVectorEnv:
    """``coopfdi_env/TeamDiagnosis-v0`` (``n_robots=3``, both layers) and ``SingleDiagnosis-v0``
    (1, layer 1 alone) as a vector env; ``task_kwargs``: ``make_task_gym_env``'s keywords."""
    if n_robots not in (1, 3):
        raise ValueError(f"n_robots: expected 3 (the team, centralised) or 1 (a robot alone), got {n_robots!r}")
    batch = TaskEnv(
        num_envs,
        max_cycles=max_cycles,
        episode_steps=max_episode_steps,
        seed_mode=seed_mode,
        layers="both" if n_robots == 3 else "continuous",
        n_robots=n_robots,
        **task_kwargs,
    )
    return TeamVectorEnv(batch, autoreset_mode=autoreset_mode, truth=truth)


def vector_options(
    num_envs: int,
    *,
    params=None,
    max_episode_steps: int | None = None,
    autoreset_mode=AutoresetMode.NEXT_STEP,
    truth: bool = False,
    seed_mode: str = "exact",
    **task_kwargs,
) -> TeamVectorEnv:
    """``coopfdi_env/TeamOptions-v1`` as a vector env; ``params`` an ``OptionParams``,
    ``task_kwargs``: the task's keywords."""
    if max_episode_steps is not None:
        raise ValueError("max_episode_steps: the option layer's episodes end with the task's (set max_cycles)")
    batch = TeamOptions(num_envs, params, seed_mode=seed_mode, **task_kwargs)
    return TeamVectorEnv(batch, autoreset_mode=autoreset_mode, truth=truth)
