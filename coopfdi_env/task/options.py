"""The task's option layer: each robot chooses among closed-loop behaviours, not wheel speeds.

The decisions of active diagnosis (when to excite a wheel, when to probe, whom to meet next)
are taken here, not per control step (why: docs/options.md, "What it is"). A robot
chooses every ``decision_steps`` control steps (default 10: 1 s, 30 decisions per 30 s
episode, as the shipped model; :class:`OptionParams`' defaults are its configuration) one of ``OPTIONS``, and :class:`OptionDriver` turns that choice into wheel commands
and probe requests step by step, closed loop, from the robot's own task observation (read by
name: :class:`~coopfdi_env.task.readings.TeamReadings`):

| option | behaviour (per control step) |
|---|---|
| ``hold`` | stand still |
| ``explore`` | wander: ahead, away from what the sonar sees (``coopfdi_env.control.WanderPolicy``) |
| ``excite`` | both wheels at ``excite_speed`` straight ahead (back from a sonar reading under ``clear_m``, each direction kept at least ``excite_hold_steps``: :meth:`OptionDriver._excite`): layer 1 sees a slip or a stuck wheel only in what the wheels should have done and did not |
| ``rock`` | rock in place, back and ahead (``HuddlePolicy.rock``): excites the wheels without leaving a partner |
| ``probe`` | investigate, then probe: with no probe running or confirmed, drive as ``excite`` until layer 1 has alarmed for ``alarm_steps`` on a clear leader among H1..H5 (:meth:`OptionDriver.alarmed`) and, for a slip, the sonar reads no obstacle within ``clear_m / 2`` (a robot pressed against a pillar reads like a slip), then ask for the wheel-reversal probe; drive ahead at ``probe_speed`` while it runs |
| ``meet_1``, ``meet_2`` | meet peer k (cyclic order: robot (i + k) mod n): look for it, approach it by the camera's range, face it, hold still until layer 2's check completes (``HuddlePolicy.toward``, with the huddle's defaults: scripted-huddle's meeting) |

In every option but ``probe`` (and while no probe runs) a robot whose layer 1 gives one stuck
wheel turns with the other alone (``coopfdi_env.control.steering.one_wheel``), as scripted-huddle
does.

Choosing the option a robot already runs continues it (its state, e.g. the approach, is kept);
another starts afresh. A completed meeting ends nothing by itself: a robot that keeps choosing
``meet_k`` keeps facing its partner, and the next decision, at most 1 s later, moves on. So
every decision lasts the same time and SB3's PPO, which discounts per step with one ``gamma``,
discounts and charges time per decision uniformly; the reward of a decision is the sum of the
task's rewards over its control steps (``coopfdi_env.task.env``: ground truth, as for the
task).

Decision-level observation per robot (:func:`option_obs_layout`; ``Box``, float32):

| entries | meaning | bounds |
|---|---|---|
| ``log_p`` (8) | layer 1: log10 P(H0) .. P(H7) / 10, floored at -1 | [-1, 0] |
| ``probe`` (4) | layer 1: probe state one-hot (idle, running, collision, confirmed) | [0, 1] |
| ``statuses`` (24) | layer 2, team knowledge (the coordination ledger): per robot (this one, then its peers in cyclic order), sonar and compass status one-hot (unknown, ok, suspect, faulty) | [0, 1] |
| ``since_met`` (3) | per pair (this robot and peer 1, this robot and peer 2, peer 1 and peer 2): time since the pair's last completed meeting / ``memory_steps`` (1: never, or long ago) | [0, 1] |
| ``met_since_suspect`` (3) | per pair (same order): 1 if the pair completed a meeting since the latest status turned ``suspect``, while some status is ``suspect`` | [0, 1] |
| ``peers`` (4) | per peer: in the camera's view (0/1), the camera's range / ``camera_range_m`` (0 when not in view) | [0, 1] |
| ``time_left`` (1) | 1 - step / max_cycles | [0, 1] |
| ``agent`` (n) | this robot's index, one-hot (one policy shared by the robots) | [0, 1] |
| ``option`` (7) | the option it runs, one-hot | [0, 1] |
| ``option_age`` (1) | steps it has run it / ``memory_steps`` | [0, 1] |
| ``peer_options`` (4 per peer) | per peer, what it runs, one-hot: meets this robot, meets another, works a wheel (``excite``, ``rock``, ``probe``), ``hold`` or ``explore`` | [0, 1] |
| ``capability`` (3 per robot) | per robot (this one, then its peers): trusts its sonar, drives straight, turns (``coopfdi_env.task.env.capability``: layer 2's statuses, layer 1's stuck wheels) | [0, 1] |
| ``sizing`` (1 per robot) | per robot (same order): its sonar, clipped at the close gap, still asks for meetings at the sizing gap | [0, 1] |
| ``located`` (2 per peer) | per peer: the team's picture places it (0/1; odometry and the camera, ``coopfdi_env.control.team.TeamPicture``), its distance / ``camera_range_m`` (capped at 1; 1 when not placed) | [0, 1] |

No ground truth: everything here is what the robot measures or what the team's FDI layers
report (layer-2 statuses, layer-1 isolations, meetings and the options chosen are shared by the
team's messages).

Action masks (:meth:`OptionDriver.action_masks`, ``(n, n_options)`` int8, 1: may be chosen, the
dtype of Gymnasium's ``sample(mask=...)`` and PettingZoo's ``action_mask``),
for ``MaskablePPO`` (sb3-contrib) and any masked policy: while a probe runs, ``probe`` alone (it
drives straight ahead through the reversal test); otherwise ``probe`` only with none confirmed and once layer 1 has alarmed (:meth:`OptionDriver.alarmed`; it may back off an obstacle before it asks)
(:meth:`OptionDriver.alarmed`), and every other option. The envs give the masks as
``action_masks()`` and in each robot's info (``"action_mask"``).

Envs: :class:`ParallelTeamOptions` (PettingZoo parallel, ``Discrete(7)`` per robot) and
``coopfdi_env/TeamOptions-v1`` (:class:`GymTeamOptions`, one centralised controller,
``MultiDiscrete([7, 7, 7])``, the robots' observations concatenated, the reward summed), both
views of the batch of one team (``coopfdi_env.task.batched.TeamOptions(1)``, no autoreset):
the decision loop is the batch's, an episode is the task's (``make_task_parallel_env``, the same
keywords) driven by the same choices, bit for bit. For one policy shared by the robots in SB3,
``agents.ppo.vec.RobotVecEnv`` over ``TeamOptions`` or over :class:`ParallelTeamOptions` envs
(``agents.ppo.parallel.ParallelBatch``). Policies of the task's parallel env (``coopfdi evaluate``) run the same
driver: :class:`OptionPolicy` (a chooser called every ``decision_steps``).
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping

import gymnasium
import numpy as np
from gymnasium import spaces

from .batched import TeamOptions
from .driver import (
    EXCITE,
    EXPLORE,
    HOLD,
    MEET,
    OPTIONS,
    PROBE,
    ROCK,
    OptionDriver,
    OptionParams,
    decision_space,
    option_names,
    option_obs_layout,
)
from .readings import TeamReadings
from .scalar import ParallelView

__all__ = [  # the driver's names (coopfdi_env.task.driver) are part of this module's API
    "OPTIONS",
    "HOLD",
    "EXPLORE",
    "EXCITE",
    "ROCK",
    "PROBE",
    "MEET",
    "option_names",
    "OptionParams",
    "OptionDriver",
    "TeamReadings",
    "OptionPolicy",
    "ParallelTeamOptions",
    "GymTeamOptions",
    "option_obs_layout",
    "make_options_parallel_env",
    "make_options_gym_env",
    "register_option_envs",
    "OPTIONS_ID",
]


OPTIONS_ID = "coopfdi_env/TeamOptions-v1"


# ------------------------------------------------------------------------------------------------
# Envs
# ------------------------------------------------------------------------------------------------


class _TeamOfBatch:
    """What both envs share: team 0 of a :class:`~coopfdi_env.task.batched.TeamOptions` of one
    team with no autoreset (``batch``), whose decision loop they run. ``batch_infos``: the batch's
    array infos of the last ``reset`` or ``step`` (what ``FlatInfo`` encodes). They pickle and
    deep-copy as the batch does (a replay of the episode)."""

    _BATCH_ONLY = ("episode_steps", "bank_params", "meeting", "trust_layer2")  # the batch's keywords, not the task's

    def _init_batch(self, params: OptionParams | None, render_mode: str | None, task_kwargs: dict) -> None:
        extra = sorted(set(task_kwargs) & set(self._BATCH_ONLY))
        if extra:
            raise TypeError(
                f"{type(self).__name__}: expected make_task_parallel_env's keywords, got the batch's own {extra}"
            )
        self.batch = TeamOptions(
            1, params, autoreset=False, seed_mode="exact", layers="both", render_mode=render_mode, **task_kwargs
        )
        self.render_mode = render_mode
        self.batch_infos: dict | None = None

    @property
    def driver(self) -> OptionDriver:
        """The team's options, their state and the last readings (the batch's driver of team 0)."""
        return self.batch.drivers[0]

    @property
    def records(self):
        """The current episode's ledger (the task's, one ``RobotRecord`` per robot)."""
        return self.batch.records(0)

    @property
    def episode_seed(self) -> int | None:
        """The seed of the current episode (the task's), None before the first reset."""
        return None if self.batch_infos is None else int(self.batch.episode_seed[0])

    @property
    def flat_layers(self) -> tuple[bool, bool]:
        """Whether layer 1 and layer 2 run (both, on the task): what ``FlatInfo`` encodes."""
        layers = self.batch.task.env
        return layers.continuous is not None, bool(layers.cooperative)

    def _reset(self, seed, options) -> tuple[np.ndarray, dict]:
        """The batch reset as the task env with ``seed`` and ``options``: the team's (n, d)
        observations and nested infos."""
        obs, infos = self.batch.reset(seed=[seed], options=[options])
        self.batch_infos = infos
        return obs[0], self.batch.team_infos(infos, 0)

    def _step(self, choices) -> tuple[np.ndarray, list[float], bool, bool, dict]:
        """One decision of the team: (n, d) observations, each robot's reward, terminated, truncated, nested infos."""
        obs, rewards, terms, truncs, infos = self.batch.step(choices)
        self.batch_infos = infos
        return obs[0], rewards[0].tolist(), bool(terms[0]), bool(truncs[0]), self.batch.team_infos(infos, 0)

    def render(self):
        return self.batch.render()

    def close(self):
        self.batch.close()


class ParallelTeamOptions(_TeamOfBatch, ParallelView):
    """The option layer for the robots of one team (see the module docstring); PettingZoo parallel.

    ``step(actions)``: ``{agent: int option}`` for every live robot; runs ``decision_steps``
    control steps of the task (fewer at the episode's end) and returns the decision-level
    observations, each robot's reward summed over those steps, and the last step's
    terminations, truncations and infos (with ``info[agent]["options"] = {"steps": k,
    "option": name}``). ``records`` and ``episode_seed`` are the task's. ``task_kwargs``: those of
    ``make_task_parallel_env``. A view of team 0 of a ``TeamOptions`` of one team, with no
    autoreset: after the episode's end ``agents`` is empty and ``step`` raises until ``reset()``.
    """

    metadata = {"name": "coopfdi_team_options_v1", "is_parallelizable": True, "render_modes": ["rgb_array", "human"]}
    decision_space = staticmethod(decision_space)

    def __init__(self, params: OptionParams | None = None, *, render_mode: str | None = None, **task_kwargs):
        self._init_batch(params, render_mode, task_kwargs)
        self.possible_agents = list(self.batch.agents)
        self.agents: list[str] = []
        self._obs_space = decision_space(len(self.possible_agents))
        self._act_space = spaces.Discrete(len(self.driver.names))

    def action_masks(self) -> dict[str, np.ndarray]:
        """Which options each robot may choose now: ``{agent: int8 (n_options,)}`` (module docstring)."""
        return dict(zip(self.possible_agents, self.driver.action_masks()))

    def step(self, actions: Mapping):
        if not isinstance(actions, Mapping):
            raise TypeError(f"actions: expected a dict {{agent: option index}}, got {type(actions).__name__}")
        if not self.agents:
            raise ValueError("step() after the episode ended; call reset()")
        if set(actions) != set(self.agents):
            raise ValueError(f"actions: expected one option for each of {self.agents}, got {sorted(actions)}")
        for a, v in actions.items():
            if isinstance(v, bool) or not (
                isinstance(v, numbers.Integral) or (isinstance(v, np.ndarray) and v.shape in ((), (1,)))
            ):
                raise TypeError(f"actions[{a!r}]: expected an int option index, got {type(v).__name__} {v!r}")
        choices = np.array([[np.asarray(actions[a]).reshape(()) for a in self.possible_agents]])
        obs, rewards, terminated, truncated, infos = self._step(choices)
        return self._per_agent(obs, rewards, terminated, truncated, infos)


class GymTeamOptions(_TeamOfBatch, gymnasium.Env):
    """``coopfdi_env/TeamOptions-v1``: the option layer for one centralised controller of the team.

    Action ``MultiDiscrete([7] * n)`` (robot i's option), observation the robots' decision-level
    observations concatenated ``(n * d,)``, reward their sum; truncated at the task's end
    (300 control steps, 30 decisions by default); ``info`` is the last control step's, per agent
    (as :class:`ParallelTeamOptions`'). A view of team 0 of a ``TeamOptions`` of one team, as
    :class:`ParallelTeamOptions`.
    """

    metadata = ParallelTeamOptions.metadata

    def __init__(self, params: OptionParams | None = None, render_mode: str | None = None, **task_kwargs):
        self._init_batch(params, render_mode, task_kwargs)
        n = self.batch.n_robots
        inner = decision_space(n)
        self.observation_space = spaces.Box(np.tile(inner.low, n), np.tile(inner.high, n), dtype=np.float32)
        self.action_space = spaces.MultiDiscrete([len(self.driver.names)] * n)
        self._running = False

    def action_masks(self) -> np.ndarray:
        """The robots' option masks concatenated, int8 ``(n * n_options,)`` (sb3-contrib's layout for
        ``MultiDiscrete``)."""
        return self.driver.action_masks().reshape(-1)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, infos = self._reset(seed, options)
        self._running = True
        return obs.reshape(-1).astype(np.float32), infos

    def step(self, action):
        a = np.asarray(action)
        n = self.batch.n_robots
        if a.shape != (n,) or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(
                f"action: expected {n} option indices (MultiDiscrete {self.action_space.nvec.tolist()}), got {action!r}"
            )
        if not self.action_space.contains(a.astype(self.action_space.dtype)):
            raise ValueError(f"action: expected each index in [0, {self.action_space.nvec[0]}), got {a.tolist()}")
        if not self._running:
            raise ValueError("step() after the episode ended; call reset()")
        obs, rewards, terminated, truncated, infos = self._step(a[None])
        self._running = not (terminated or truncated)
        return obs.reshape(-1).astype(np.float32), float(sum(rewards)), terminated, truncated, infos


def make_options_parallel_env(params: OptionParams | None = None, **task_kwargs) -> ParallelTeamOptions:
    """The option layer as a PettingZoo parallel env; ``task_kwargs`` go to ``make_task_parallel_env``."""
    return ParallelTeamOptions(params=params, **task_kwargs)


def make_options_gym_env(params: OptionParams | None = None, **task_kwargs) -> GymTeamOptions:
    """The option layer for a centralised controller (``gymnasium.make(OPTIONS_ID)``)."""
    return GymTeamOptions(params=params, **task_kwargs)


def register_option_envs() -> None:
    """Register ``coopfdi_env/TeamOptions-v1`` (idempotent)."""
    from gymnasium.envs.registration import register, registry

    if OPTIONS_ID not in registry:
        register(
            id=OPTIONS_ID,
            entry_point="coopfdi_env.task.options:make_options_gym_env",
            vector_entry_point="coopfdi_env.task.vector:vector_options",
        )


# ------------------------------------------------------------------------------------------------
# A policy of the task's parallel env that chooses options
# ------------------------------------------------------------------------------------------------


class OptionPolicy:
    """``policy(task_observations) -> task actions`` through the option layer.

    ``chooser(features, policy) -> choices``: called every ``decision_steps`` control steps with the
    decision-level observations ``(n, d)``; ``policy`` is this object (its ``driver`` holds the
    options running). The same driver as :class:`ParallelTeamOptions`, so an episode of the task run with
    this policy is the episode of the option env with the same choices.
    """

    name = "options"

    def __init__(
        self,
        chooser: Callable[[np.ndarray, OptionPolicy], np.ndarray],
        n_agents: int = 3,
        params: OptionParams | None = None,
        seed: int = 0,
    ):
        if not callable(chooser):
            raise TypeError(f"chooser: expected a callable chooser(features, policy) -> choices, got {chooser!r}")
        self.chooser = chooser
        self.driver = OptionDriver(n_agents, params, seed=seed)
        self.t = 0

    def reset(self, seed: int | None = None) -> None:
        self.driver.reset(seed)
        self.t = 0
        reset = getattr(self.chooser, "reset", None)
        if reset is not None:
            reset(seed)

    def __call__(self, observations: dict) -> dict:
        self.driver.observe(TeamReadings.from_task_obs(observations))
        if self.t % self.driver.p.decision_steps == 0:
            self.driver.choose(self.chooser(self.driver.features(), self))
        self.t += 1
        return self.driver.actions()
