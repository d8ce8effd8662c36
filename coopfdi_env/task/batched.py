"""The active-diagnosis task and its option layer on the batched simulator: E teams in one array step.

``TaskEnv(E, **task_kwargs)`` is E teams of the task of ``make_task_parallel_env(**task_kwargs)``
(the same keywords; ``layers="continuous"``, with ``n_robots=1``: of
``coopfdi_env/SingleDiagnosis-v0``, layer 1 alone; ``episode_steps``: a truncation other than
``max_cycles``, the gym ids' TimeLimit) stepped together, and the task's scalar envs are views of
its batch of one (``coopfdi_env.task.scalar``); ``TeamOptions(E, params, **task_kwargs)`` is the
option layer of E teams: ``ParallelTeamOptions`` and ``coopfdi_env/TeamOptions-v1`` are views of its batch
of one (``coopfdi_env.task.options``), so the decision loop is this one. Their
parts are the scalar envs' own: the batched sim and FDI layers of ``coopfdi_env.wrappers.batched``;
per team the task's ``_TaskCore`` (fault sampling, episode seeds, the meeting-memory entries) and
the option layer's ``OptionDriver``; and one ``BatchScorer`` for the rewards and records of every
team (the scalar ``TaskScorer`` is its batch of one).

Seeds. ``reset(seed=s)`` starts team k as the scalar env reset with seed ``s + k`` (a sequence
gives each team its own; None: each team draws from its generator); each later episode of team
k is the one its scalar env would start at ``reset(seed=None)``, drawn from the same generator.
The sim runs in ``seed_mode="exact"`` (default): team k's episodes are then its scalar env's, bit
for bit (observations, rewards, infos, records), and a training run on the batch is the run on
the scalar envs (``agents.ppo.vec.RobotVecEnv`` over either). ``seed_mode="fast"`` draws the sensor
noise of the whole batch from one generator.

Shapes (E teams, n robots): ``TaskEnv.step`` takes actions ``(E, n, 3)`` (wheels, probe
request) and returns observations ``(E, n, 43)`` float32 (the scalar task's entries), rewards
``(E, n)``, terminations and truncations ``(E,)``, and the batched env's array infos (see
``coopfdi_env.wrappers.batched``) with ``infos["reward_terms"]`` ``(E, n, len(TERMS))``, each
reward's terms (``coopfdi_env.task.reward.TERMS``). ``records(k)`` is team k's ledger. ``TeamOptions.step`` takes option indices ``(E, n)``
and returns decision-level observations ``(E, n, d)``, each robot's reward summed over the
decision's control steps, and the last control step's ends and infos.

``TeamOptions`` adds ``infos["action_mask"]`` (E, n, n_options), ``infos["options_steps"]``
(E,) (control steps the decision ran; 0 after a reset) and ``infos["option"]`` (E, n) (the options
run). ``team_infos(infos, k)`` gives team k's infos in the scalar envs' nested per-agent layout.

A team that ends is reset in the same step: its last observation is ``infos["final_obs"]``
(where ``infos["_final_obs"]``), its last infos ``infos["final_info"]``, its episode's ledger
``infos["final_records"][k]`` (a list of ``RobotRecord``); its entries in ``infos`` are its new
episode's start (``reward_terms`` 0, as after a reset). With ``autoreset=False`` it is not: the
step returns its last observation and infos, ``records(k)`` stays its ledger, and the batch waits
for ``reset()`` (a ``step`` raises ``ValueError`` until then). Every team starts and ends its
episodes together (the task has no termination and all truncate after ``max_cycles``), so a
decision of the option layer never straddles two episodes.

``render_mode`` (``None``, ``"rgb_array"``, ``"human"``) renders team 0 as the scalar task env
renders (``render()``; ``"human"``: a frame after every reset and control step); any team's
frames: ``env.team_frames(k)`` of the batched env (``TaskEnv.env``).
"""

from __future__ import annotations

import copy
import dataclasses
import numbers
from collections.abc import Mapping, Sequence

import numpy as np
from gymnasium import spaces

from coopfdi_env.fdi.cooperative import CoopParams
from coopfdi_env.sim.core import TeamView
from coopfdi_env.wrappers.batched import BatchedTeamEnv, team_info

from .driver import OptionDriver, OptionParams, decision_space
from .env import MAX_CYCLES, _TaskCore, task_features
from .faults import TaskFaults
from .readings import TeamReadings
from .records import RobotRecord
from .reward import TERMS, BatchScorer, RewardParams

__all__ = ["TaskEnv", "TeamOptions"]


def per_team(seed, options, num_envs: int) -> tuple[list, list]:
    """``reset``'s ``seed`` and ``options`` as one entry per team: an int s gives team k s + k, None
    None (drawn), a sequence its own; one options dict (or None) serves every team. Checked here."""
    E = num_envs
    if seed is None or (isinstance(seed, numbers.Integral) and not isinstance(seed, bool)):
        seeds = [None if seed is None else int(seed) + k for k in range(E)]
    elif isinstance(seed, Sequence | np.ndarray) and not isinstance(seed, (str, bytes)) and len(seed) == E:
        seeds = list(seed)
    else:
        raise ValueError(f"seed: expected None, an int >= 0 or a sequence of {E} of them, got {seed!r}")
    if options is None or isinstance(options, Mapping):
        options = [options] * E
    elif isinstance(options, (str, bytes)) or not isinstance(options, Sequence) or len(options) != E:
        raise TypeError(f"options: expected None, a dict for every team or a sequence of {E} dicts, got {options!r}")
    return seeds, list(options)


def _replay(env, layers: BatchedTeamEnv, episode: tuple, events: Sequence) -> None:
    """Replay an episode on a fresh ``env`` (a :class:`TaskEnv` or :class:`TeamOptions`,
    whose sim and layers are ``layers``): ``episode`` = (the seeds' generators' states, the reset's
    seed and options), then each event, ``env.step(event)`` or ``("teleport", k, poses)``. The replay
    draws no ``"human"`` frames."""
    mode, layers.render_mode = layers.render_mode, None
    try:
        states, seed, options = episode
        env.set_seed_states(states)
        env.reset(seed, options)
        for event in events:
            if isinstance(event, tuple):
                env.teleport(*event[1:])
            else:
                env.step(event)
    finally:
        layers.render_mode = mode


class TaskEnv:
    """E teams of the active-diagnosis task; see the module docstring.

    With ``autoreset=False`` it pickles and deep-copies, and the copy goes on exactly: it replays the
    episode since the last ``reset`` (the seeds' generators, the reset's arguments, the actions and
    teleports), as ``TeamSim`` replays its own; before any reset, the copy keeps the seeds'
    generators. With ``autoreset=True`` (no such record kept) pickling raises ``TypeError``."""

    def __init__(
        self,
        num_envs: int,
        *,
        max_cycles: int = MAX_CYCLES,
        rewards: RewardParams | None = None,
        faults: TaskFaults | None = None,
        memory_steps: int = 300,
        sample_count: str | int = "eq14",
        seed_mode: str = "exact",
        layers: str = "both",
        autoreset: bool = True,
        **env_config,
    ):
        if not isinstance(layers, str) or layers not in ("both", "continuous"):
            raise ValueError(f"layers: expected 'both' (the team) or 'continuous' (layer 1 alone), got {layers!r}")
        if not isinstance(autoreset, bool):
            raise TypeError(f"autoreset: expected a bool, got {autoreset!r}")
        self.autoreset = autoreset
        self._args = (num_envs, copy.deepcopy(dict(
            max_cycles=max_cycles, rewards=rewards, faults=faults, memory_steps=memory_steps,
            sample_count=sample_count, seed_mode=seed_mode, layers=layers, autoreset=autoreset, **env_config,
        )))  # fmt: skip
        self._episode: tuple | None = None  # autoreset=False: (seed states, seed, options) of the last reset
        self._events: list = []  # ... and the actions and teleports since
        env_config.setdefault("plant", "pymunk")  # the task's default plant
        coop = dataclasses.replace(CoopParams(), sample_count=sample_count)
        self.env = env = BatchedTeamEnv(
            num_envs,
            layers=layers,
            seed_mode=seed_mode,
            probe="policy",
            coop_params=coop,
            observe=True,
            max_cycles=max_cycles,
            autoreset=False,
            **env_config,
        )
        sim = env.sim
        self.num_envs, self.n_robots, self.agents = env.num_envs, env.n_robots, list(env.agents)
        self.cooperative = bool(env.cooperative)
        self.cores = [
            _TaskCore(
                TeamView(sim, k),
                env.cooperative[k].diagnoser if self.cooperative else None,
                rewards,
                faults,
                memory_steps,
            )
            for k in range(self.num_envs)
        ]
        core = self.cores[0]
        self.scorer = BatchScorer(self.num_envs, self.n_robots, core.rewards, cooperative=self.cooperative)
        self.memory_steps, self.max_cycles = core.memory_steps, env.max_cycles
        n = self.n_robots
        self._last_met = np.full((self.num_envs, n, n), -(10**9), dtype=np.int64)  # the cores' meeting memory,
        self._last_partner = np.zeros((self.num_envs, n, n), dtype=np.float32)  # as views into the batch's
        for k, c in enumerate(self.cores):
            c.last_met, c.last_partner = self._last_met[k], self._last_partner[k]
        # the scalar task's order: the core's entries, layer 2's, layer 1's, then the task's
        d0 = sim.obs_dim
        d1 = env.continuous.feature_bounds()[0].size
        self._order = np.r_[0:d0, d0 + d1 : env.obs_dim, d0 : d0 + d1] if self.cooperative else np.arange(env.obs_dim)
        low = np.concatenate([env.obs_low[self._order], core.feat_low]).astype(np.float32)
        high = np.concatenate([env.obs_high[self._order], core.feat_high]).astype(np.float32)
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = env.single_action_space
        self._dt = sim.dt_s

    # ------------------------------------------------------------------ API
    def records(self, k: int) -> list[RobotRecord]:
        """Team k's ledger of the current episode."""
        return self.scorer.records(k)

    @property
    def episode_seed(self) -> np.ndarray:
        """(E,) the seed of each team's current episode (the scalar task reset with it replays it)."""
        return np.array([c.episode_seed for c in self.cores], dtype=np.int64)

    def seed_states(self) -> list[dict]:
        """Each team's generator of the next episodes' seeds, as numpy bit-generator states: with the
        current episodes' seeds and the actions since, all a batch needs to go on exactly
        (``agents.ppo.vec.RobotVecEnv.snapshot``)."""
        return [c.seed_rng.bit_generator.state for c in self.cores]

    def set_seed_states(self, states: Sequence[dict]) -> None:
        """Set what :meth:`seed_states` gave (after a ``reset`` to the episodes it was taken in)."""
        if len(states) != self.num_envs:
            raise ValueError(f"states: expected one per team ({self.num_envs}), got {len(states)}")
        for c, state in zip(self.cores, states):
            c.seed_rng.bit_generator.state = state

    def reset(self, seed=None, options=None):
        """Start every team: team k as the scalar task reset with ``seed + k`` (or ``seed[k]``; None:
        drawn) and ``options`` (one dict for all teams or one per team). Returns ``(obs, infos)``."""
        E = self.num_envs
        seeds, per = per_team(seed, options, E)
        states = None if self.autoreset else self.seed_states()
        args = [c.reset_args(s, o) for c, s, o in zip(self.cores, seeds, per)]
        obs, infos = self.env.reset(seed=[a[0] for a in args], options=[a[1] for a in args])
        if not self.autoreset:
            self._episode, self._events = (states, copy.deepcopy(seed), copy.deepcopy(options)), []
        self._start(range(E), [a[0] for a in args], infos)
        return self._obs(obs), infos

    def teleport(self, k: int, poses: Mapping) -> None:
        """Move team k's robots to ``poses`` in the running episode (``BatchSim.teleport``; replayed
        by a copy, with ``autoreset=False``)."""
        self.env.sim.teleport(k, poses)
        if not self.autoreset:
            self._events.append(("teleport", k, copy.deepcopy(dict(poses))))

    def __getstate__(self):
        if self.autoreset:
            raise TypeError(
                "TaskEnv: expected autoreset=False to pickle or copy (the episode since reset() is "
                "replayed), got autoreset=True"
            )
        states = self.seed_states() if self._episode is None else None
        return {"args": self._args, "episode": self._episode, "events": self._events, "seed_states": states}

    def __setstate__(self, state):
        num_envs, kwargs = state["args"]
        self.__init__(num_envs, **copy.deepcopy(kwargs))
        if state["episode"] is None:
            self.set_seed_states(state["seed_states"])
        else:
            _replay(self, self.env, state["episode"], state["events"])

    def check_running(self) -> None:
        """A ``ValueError`` if some team's episode has ended and waits for ``reset()`` (``autoreset=False``)."""
        if self.autoreset:
            return
        ended = np.flatnonzero(self.env.sim.step_count >= self.env.episode_steps).tolist()
        if ended:
            raise ValueError(f"step(): teams {ended} have ended; call reset() first (autoreset=False)")

    def team_infos(self, infos: dict, k: int) -> dict:
        """Team k's infos in the scalar task env's layout (``make_task_parallel_env``), from the batch's
        arrays of a reset or a step: per agent ``truth``, ``fdi`` (layer 2's report, then layer 1's, as
        the task stacks the layers) and ``task`` (``terms``, ``episode_seed``)."""
        out = team_info(infos, k, self.agents)
        terms = infos.get("reward_terms")
        seed = int(infos["episode_seed"][k])
        for i, info in enumerate(out.values()):
            fdi = info["fdi"]
            if "cooperative" in fdi:
                info["fdi"] = {"cooperative": fdi["cooperative"], "continuous": fdi["continuous"]}
            row = dict.fromkeys(TERMS, 0.0) if terms is None else dict(zip(TERMS, terms[k, i].tolist()))
            info["task"] = {"terms": row, "episode_seed": seed}
        return out

    def render(self):
        """Team 0's frame (``BatchedTeamEnv.render``)."""
        return self.env.render()

    def close(self) -> None:
        self.env.close()

    def step(self, actions):
        """One control step of every team; see the module docstring for shapes and the reset of ended teams."""
        self.check_running()
        obs, _, terms, truncs, infos = self.env.step(actions)
        if not self.autoreset:
            self._events.append(np.array(actions, dtype=np.float64))  # validated by the step
        for k, i, j in self.env.last_meetings:
            self.cores[k].note_meeting(i, j)
        after = self.env.sim.time_s
        rewards, infos["reward_terms"] = self.scorer.step(infos, after - self._dt, after, self.env.last_meetings)
        obs = self._obs(obs)
        ended = terms | truncs
        if ended.any() and self.autoreset:
            teams = np.flatnonzero(ended).tolist()
            infos["final_obs"], infos["_final_obs"] = obs, ended.copy()
            infos["final_info"] = dict(infos)
            infos["final_records"] = {k: self.scorer.records(k) for k in teams}
            args = [self.cores[k].reset_args(None, None) for k in teams]
            new_obs, new_infos = self.env.restart(ended, [a[0] for a in args], [a[1] for a in args])
            self._start(teams, [a[0] for a in args], new_infos)
            for key, value in new_infos.items():
                infos[key] = value
            infos["reward_terms"] = infos["reward_terms"].copy()
            infos["reward_terms"][teams] = 0.0  # the new episodes' start, as a reset's (no terms yet)
            obs = obs.copy()
            obs[teams] = self._obs(new_obs)[teams]
        return obs, rewards, terms, truncs, infos

    # ------------------------------------------------------------------ parts
    def _start(self, teams, episode_seeds: Sequence[int], infos: dict) -> None:
        for k, s in zip(teams, episode_seeds):
            self.cores[k].begin(s)
        self.scorer.reset(list(teams), infos)

    def _obs(self, obs: np.ndarray) -> np.ndarray:
        sim = self.env.sim
        if not self.cooperative:  # the progress entry alone, as the scalar task without layer 2
            progress = np.minimum(1.0, sim.step_count / sim.max_steps).astype(np.float32)
            task = np.broadcast_to(progress[:, None, None], (*obs.shape[:2], 1))
            return np.concatenate([obs[..., self._order], task], axis=2).astype(np.float32)
        busy = np.zeros((self.num_envs, self.n_robots), dtype=bool)
        for k in np.flatnonzero(self.env.meeting_teams).tolist():  # layer-2 meetings run in few teams
            busy[k] = self.cores[k].busy()
        task = task_features(
            sim.step_count, self._last_met, self._last_partner, busy, sim.peer_order, self.memory_steps, sim.max_steps
        )
        return np.concatenate([obs[..., self._order], task], axis=2).astype(np.float32)


class TeamOptions:
    """E teams of the option layer over a :class:`TaskEnv`; see the module docstring
    (``autoreset``: as the task's; ``task_kwargs``: ``TaskEnv``'s).

    With ``autoreset=False`` it pickles and deep-copies, and the copy goes on exactly: it replays the
    episode since the last ``reset`` (the seeds' generators, the reset's arguments, the choices), as
    ``TeamSim`` replays its own (a pymunk space pickles without its solver's warm start). With
    ``autoreset=True`` (no such record kept) pickling raises ``TypeError``."""

    def __init__(self, num_envs: int, params: OptionParams | None = None, *, autoreset: bool = True, **task_kwargs):
        self._args = (num_envs, params, autoreset, copy.deepcopy(task_kwargs))
        self._episode: tuple | None = None  # autoreset=False: (seed states, seed, options) of the last reset
        self._choices: list[np.ndarray] = []  # ... and the choices since
        self.task = task = TaskEnv(num_envs, autoreset=autoreset, **task_kwargs)
        self.num_envs, self.n_robots, self.agents = task.num_envs, task.n_robots, task.agents
        self.autoreset = task.autoreset
        spec = task.env.sim.spec
        self.drivers = [
            OptionDriver(
                self.n_robots,
                params,
                memory_steps=task.memory_steps,
                max_cycles=spec.max_steps,
                camera_range_m=spec.robot.camera_range_m,
            )
            for _ in range(self.num_envs)
        ]
        self.names = self.drivers[0].names
        self.decision_steps = self.drivers[0].p.decision_steps
        self.single_observation_space = decision_space(self.n_robots)
        self.single_action_space = spaces.Discrete(len(self.names))

    def records(self, k: int) -> list[RobotRecord]:
        return self.task.records(k)

    def __getstate__(self):
        if self.autoreset:
            raise TypeError(
                "TeamOptions: expected autoreset=False to pickle or copy (the episode since reset() is "
                "replayed), got autoreset=True"
            )
        return {"args": self._args, "episode": self._episode, "choices": self._choices}

    def __setstate__(self, state):
        num_envs, params, autoreset, task_kwargs = state["args"]
        self.__init__(num_envs, params, autoreset=autoreset, **task_kwargs)
        if state["episode"] is not None:
            _replay(self, self.task.env, state["episode"], state["choices"])

    @property
    def episode_seed(self) -> np.ndarray:
        """(E,) the seed of each team's current episode (``TaskEnv.episode_seed``)."""
        return self.task.episode_seed

    def seed_states(self) -> list[dict]:
        return self.task.seed_states()

    def set_seed_states(self, states: Sequence[dict]) -> None:
        self.task.set_seed_states(states)

    def render(self):
        """Team 0's frame (``BatchedTeamEnv.render``)."""
        return self.task.render()

    def close(self) -> None:
        self.task.close()

    def team_infos(self, infos: dict, k: int) -> dict:
        """Team k's infos in the scalar option layer's nested layout (``ParallelTeamOptions``), from the arrays
        of a reset or a step: the task's (:meth:`TaskEnv.team_infos`), then per agent
        ``"options": {"steps": k, "option": name}`` (after a step) and ``"action_mask"``."""
        out = self.task.team_infos(infos, k)
        steps, masks = int(infos["options_steps"][k]), infos["action_mask"][k]
        for i, info in enumerate(out.values()):
            if steps:
                info["options"] = {"steps": steps, "option": self.names[int(infos["option"][k, i])]}
            info["action_mask"] = masks[i]
        return out

    def _observe(self, teams, obs: np.ndarray) -> None:
        readings = TeamReadings.from_task_obs(obs)  # every team's, at once
        for k in teams:
            self.drivers[k].observe(readings.team(k))

    def _features(self) -> np.ndarray:
        return np.stack([d.features() for d in self.drivers])

    def action_masks(self) -> np.ndarray:
        """Which options each robot of each team may choose now, int8 ``(E, n, n_options)``
        (``OptionDriver.action_masks``)."""
        return np.stack([d.action_masks() for d in self.drivers])

    def _decided(self, infos: dict, steps: int) -> None:
        """The option layer's infos (module docstring) after a decision of ``steps`` control steps (0: a reset)."""
        infos["action_mask"] = self.action_masks()
        infos["options_steps"] = np.full(self.num_envs, steps, dtype=np.int64)
        infos["option"] = np.stack([d.option for d in self.drivers])

    def reset(self, seed=None, options=None):
        states = None if self.autoreset else self.seed_states()
        obs, infos = self.task.reset(seed=seed, options=options)
        if not self.autoreset:
            self._episode, self._choices = (states, copy.deepcopy(seed), copy.deepcopy(options)), []
        for d, s in zip(self.drivers, self.task.episode_seed.tolist()):
            d.reset(s)
        self._observe(range(self.num_envs), obs)
        self._decided(infos, 0)
        return self._features(), infos

    def step(self, choices):
        """One decision of every team: ``choices`` (E, n) option indices."""
        c = np.asarray(choices)
        E, n = self.num_envs, self.n_robots
        if c.shape != (E, n):
            raise ValueError(f"choices: expected ({E}, {n}) option indices (one per robot), got shape {c.shape}")
        for k in range(E):  # validates every row before any driver changes
            self.drivers[k].check(c[k])
        self.task.check_running()
        if not self.autoreset:
            self._choices.append(c.copy())
        for k in range(E):
            self.drivers[k].choose(c[k])
        total = np.zeros((E, n))
        everyone = range(E)
        for steps in range(1, self.decision_steps + 1):
            actions = np.stack([d.action_rows() for d in self.drivers])
            obs, rewards, terms, truncs, infos = self.task.step(actions)
            total += rewards
            ended = terms | truncs
            if ended.any() and not ended.all():  # every team starts at reset() and truncates after max_cycles
                raise RuntimeError(f"teams {np.flatnonzero(ended).tolist()} ended alone; the batch must end together")
            if ended.any() and self.autoreset:
                self._observe(everyone, infos["final_obs"])
                infos["final_obs"] = self._features()
                self._decided(infos["final_info"], steps)
                for d, s in zip(self.drivers, infos["episode_seed"].tolist()):
                    d.reset(s)
                self._observe(everyone, obs)
                self._decided(infos, 0)
                return self._features(), total, terms, truncs, infos
            self._observe(everyone, obs)
            if ended.any():  # autoreset=False: the last observation, and the batch waits for reset()
                break
        self._decided(infos, steps)
        return self._features(), total, terms, truncs, infos
