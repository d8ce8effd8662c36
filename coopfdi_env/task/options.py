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
| ``probe`` | investigate, then probe: with no probe running or confirmed, drive as ``excite`` until layer 1 has alarmed for ``alarm_steps`` on a clear leader among H1..H5 (:meth:`OptionDriver.alarmed`), then ask for the wheel-reversal probe; drive ahead at ``probe_speed`` while it runs |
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
drives straight ahead through the reversal test); otherwise ``probe`` only with none confirmed and once it would ask for the probe at once
(:meth:`OptionDriver.alarmed`), and every other option. The envs give the masks as
``action_masks()`` and in each robot's info (``"action_mask"``).

Envs: :class:`TeamOptions` (PettingZoo parallel, ``Discrete(7)`` per robot) over the task's
parallel env; ``coopfdi_env/TeamOptions-v1`` (:class:`GymTeamOptions`, one centralised controller,
``MultiDiscrete([7, 7, 7])``, the robots' observations concatenated, the reward summed). For one
policy shared by the robots in SB3, ``agents.ppo.vec.ParallelVecEnv`` over
:class:`TeamOptions`. Policies of the task's parallel env (``coopfdi evaluate``) run the same
driver: :class:`OptionPolicy` (a chooser called every ``decision_steps``).
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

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
    option_names,
    option_obs_layout,
)
from .env import make_task_parallel_env
from .readings import TeamReadings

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
    "TeamOptions",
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


class TeamOptions(ParallelEnv):
    """The option layer over the task's parallel env (see the module docstring); PettingZoo parallel.

    ``step(actions)``: ``{agent: int option}`` for every live robot; runs ``decision_steps``
    control steps of the task (fewer at the episode's end) and returns the decision-level
    observations, each robot's reward summed over those steps, and the last step's
    terminations, truncations and infos (with ``info[agent]["options"] = {"steps": k,
    "option": name}``). ``records`` and ``episode_seed`` are the task's.
    """

    metadata = {"name": "coopfdi_team_options_v1", "is_parallelizable": True, "render_modes": ["rgb_array", "human"]}

    def __init__(self, task_env=None, params: OptionParams | None = None, **task_kwargs):
        if task_env is None:
            task_env = make_task_parallel_env(**task_kwargs)
        elif task_kwargs:
            raise TypeError(f"TeamOptions: give a task env or its keywords, not both (got {sorted(task_kwargs)})")
        self.task = task_env
        self.possible_agents = list(task_env.possible_agents)
        self.agents: list[str] = []
        self.render_mode = getattr(task_env, "render_mode", None)
        sim = task_env.unwrapped.sim
        self.driver = OptionDriver(
            len(self.possible_agents),
            params,
            memory_steps=task_env.memory_steps,
            max_cycles=sim.max_steps,
            camera_range_m=sim.robot.camera_range_m,
        )
        self._obs_space = self.decision_space(len(self.possible_agents))
        self._act_space = spaces.Discrete(len(self.driver.names))

    @staticmethod
    def decision_space(n_robots: int = 3) -> spaces.Box:
        """A robot's decision-level observation space (bounds per :func:`option_obs_layout`)."""
        lay = option_obs_layout(n_robots)
        dim = lay["all"].stop
        low = np.zeros(dim, np.float32)
        low[lay["log_p"]] = -1.0
        high = np.ones(dim, np.float32)
        high[lay["log_p"]] = 0.0
        return spaces.Box(low, high, dtype=np.float32)

    def observation_space(self, agent):
        return self._obs_space

    def action_space(self, agent):
        return self._act_space

    @property
    def unwrapped(self):
        return self

    @property
    def records(self):
        return self.task.records

    @property
    def fdi_env(self):
        """The task env this layer runs on (its FDI layers and its sim): how ``FlatInfo`` finds them."""
        return self.task

    @property
    def episode_seed(self):
        return self.task.episode_seed

    def _obs(self) -> dict:
        return dict(zip(self.possible_agents, self.driver.features()))

    def action_masks(self) -> dict[str, np.ndarray]:
        """Which options each robot may choose now: ``{agent: int8 (n_options,)}`` (module docstring)."""
        return dict(zip(self.possible_agents, self.driver.action_masks()))

    def _masks_into(self, infos: dict) -> None:
        for a, m in self.action_masks().items():
            if a in infos:
                infos[a]["action_mask"] = m

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.task.reset(seed=seed, options=options)
        self.driver.reset(self.task.episode_seed)
        self.driver.observe(TeamReadings.from_task_obs(obs))
        self.agents = list(self.possible_agents)
        self._masks_into(infos)
        return self._obs(), infos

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
        self.driver.choose([np.asarray(actions[a]).reshape(()) for a in self.possible_agents])
        total = dict.fromkeys(self.agents, 0.0)
        steps = 0
        for _ in range(self.driver.p.decision_steps):
            obs, rewards, terms, truncs, infos = self.task.step(self.driver.actions())
            steps += 1
            for a, r in rewards.items():
                total[a] += r
            if obs:
                self.driver.observe(TeamReadings.from_task_obs(obs))
            if not self.task.agents:
                break
        names = self.driver.names
        for i, a in enumerate(self.possible_agents):
            infos[a]["options"] = {"steps": steps, "option": names[int(self.driver.option[i])]}
        self._masks_into(infos)
        out = self._obs()
        self.agents = list(self.task.agents)
        return out, total, terms, truncs, infos

    def render(self):
        return self.task.render()

    def close(self):
        self.task.close()


class GymTeamOptions(gymnasium.Env):
    """``coopfdi_env/TeamOptions-v1``: :class:`TeamOptions` for one centralised controller.

    Action ``MultiDiscrete([7] * n)`` (robot i's option), observation the robots' decision-level
    observations concatenated ``(n * d,)``, reward their sum; truncated at the task's end
    (300 control steps, 30 decisions by default); ``info`` is the last control step's, per agent.
    """

    metadata = TeamOptions.metadata

    def __init__(self, params: OptionParams | None = None, render_mode: str | None = None, **task_kwargs):
        self.par = TeamOptions(params=params, render_mode=render_mode, **task_kwargs)
        self.render_mode = render_mode
        agents = self.par.possible_agents
        inner = self.par.observation_space(agents[0])
        n = len(agents)
        self.observation_space = spaces.Box(np.tile(inner.low, n), np.tile(inner.high, n), dtype=np.float32)
        self.action_space = spaces.MultiDiscrete([self.par.action_space(agents[0]).n] * n)

    @property
    def records(self):
        return self.par.records

    @property
    def fdi_env(self):
        """The task env the option layer runs on, as :attr:`TeamOptions.fdi_env`."""
        return self.par.task

    def action_masks(self) -> np.ndarray:
        """The robots' option masks concatenated, int8 ``(n * n_options,)`` (sb3-contrib's layout for
        ``MultiDiscrete``)."""
        return self.par.driver.action_masks().reshape(-1)

    def _flat(self, obs: dict) -> np.ndarray:
        return np.concatenate([obs[a] for a in self.par.possible_agents]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, infos = self.par.reset(seed=seed, options=options)
        return self._flat(obs), infos

    def step(self, action):
        a = np.asarray(action)
        n = len(self.par.possible_agents)
        if a.shape != (n,) or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(
                f"action: expected {n} option indices (MultiDiscrete {self.action_space.nvec.tolist()}), got {action!r}"
            )
        if not self.action_space.contains(a.astype(self.action_space.dtype)):
            raise ValueError(f"action: expected each index in [0, {self.action_space.nvec[0]}), got {a.tolist()}")
        obs, rewards, terms, truncs, infos = self.par.step({ag: int(v) for ag, v in zip(self.par.possible_agents, a)})
        agents = self.par.possible_agents
        return (
            self._flat(obs),
            float(sum(rewards.values())),
            any(terms[x] for x in agents),
            any(truncs[x] for x in agents),
            infos,
        )

    def render(self):
        return self.par.render()

    def close(self):
        self.par.close()


def make_options_parallel_env(params: OptionParams | None = None, **task_kwargs) -> TeamOptions:
    """The option layer as a PettingZoo parallel env; ``task_kwargs`` go to ``make_task_parallel_env``."""
    return TeamOptions(params=params, **task_kwargs)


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
    options running). The same driver as :class:`TeamOptions`, so an episode of the task run with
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
