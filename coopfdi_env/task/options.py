"""The task's option layer: each robot chooses among closed-loop behaviours, not wheel speeds.

The decisions of active diagnosis (when to excite a wheel, when to probe, whom to meet next) are
few and slow; at 10 Hz over 300 steps they are buried under wheel-speed control. Here a robot
chooses every ``decision_steps`` control steps (default 5: 0.5 s, 60 decisions per 30 s
episode) one of ``OPTIONS``, and :class:`OptionDriver` turns that choice into wheel commands
and probe requests step by step, closed loop, from the robot's own task observation:

| option | behaviour (per control step) |
|---|---|
| ``hold`` | stand still |
| ``explore`` | wander: ahead, away from what the sonar sees (``coopfdi_env.control.WanderPolicy``) |
| ``excite`` | both wheels at ``excite_speed`` straight ahead (back when the sonar reads under ``clear_m``): layer 1 sees a slip or a stuck wheel only in what the wheels should have done and did not |
| ``rock`` | rock in place, back and ahead (``HuddlePolicy.rock``): excites the wheels without leaving a partner |
| ``probe`` | investigate, then probe: with no probe running or confirmed, drive as ``excite`` until layer 1 has alarmed for ``alarm_steps`` on a clear leader among H1..H5 (:meth:`OptionDriver.alarmed`), then ask for the wheel-reversal probe; drive ahead at ``probe_speed`` while it runs |
| ``meet_1``, ``meet_2`` | meet peer k (cyclic order: robot (i + k) mod n): look for it, approach it by the camera's range, face it, hold still until layer 2's check completes (``HuddlePolicy.toward``, with the huddle's defaults: scripted-huddle's meeting) |

In every option but ``probe`` (and while no probe runs) a robot whose layer 1 gives one stuck
wheel turns with the other alone (``coopfdi_env.control.steering.one_wheel``), as scripted-huddle
does. (Since 2026-12-17; the models trained before it met with the older meeting, CHANGELOG.)

Choosing the option a robot already runs continues it (its state, e.g. the approach, is kept);
another starts afresh. A completed meeting ends nothing by itself: a robot that keeps choosing
``meet_k`` keeps facing its partner, and the next decision, at most 0.5 s later, moves on. So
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
for ``MaskablePPO`` (sb3-contrib) and any masked policy: while a probe runs, ``probe`` alone (any
other option's wheel commands would spoil the reversal test, and layer 1 would confirm the wrong
wheel); otherwise ``probe`` only with none confirmed and once it would ask for the probe at once
(:meth:`OptionDriver.alarmed`), and every other option. The envs give the masks as
``action_masks()`` and in each robot's info (``"action_mask"``).

Envs: :class:`TeamOptions` (PettingZoo parallel, ``Discrete(7)`` per robot) over the task's
parallel env; ``coopfdi_env/TeamOptions-v0`` (:class:`GymTeamOptions`, one centralised controller,
``MultiDiscrete([7, 7, 7])``, the robots' observations concatenated, the reward summed). For one
policy shared by the robots in SB3, ``coopfdi_env.task.vec.ParallelVecEnv`` over
:class:`TeamOptions`. Policies of the task's parallel env (``coopfdi evaluate``) run the same
driver: :class:`OptionPolicy` (a chooser called every ``decision_steps``).
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from coopfdi_env._checks import positive_fields
from coopfdi_env.control.huddle import HuddlePolicy
from coopfdi_env.control.steering import one_wheel

from .env import MAX_CYCLES, capability, make_task_parallel_env, obs_layout, slices_of

__all__ = [
    "OPTIONS",
    "OptionParams",
    "OptionDriver",
    "OptionPolicy",
    "TeamOptions",
    "GymTeamOptions",
    "option_obs_layout",
    "make_options_parallel_env",
    "make_options_gym_env",
    "register_option_envs",
    "OPTIONS_ID",
]

OPTIONS_ID = "coopfdi_env/TeamOptions-v0"
HOLD, EXPLORE, EXCITE, ROCK, PROBE = range(5)  # then MEET + k - 1 for peer k = 1 .. n - 1
MEET = 5
STATUS_SUSPECT = 2  # index in a status one-hot (unknown, ok, suspect, faulty)


def option_names(n_robots: int = 3) -> tuple[str, ...]:
    """The options of a robot in a team of ``n_robots``: the five behaviours, then ``meet_k`` per peer."""
    return ("hold", "explore", "excite", "rock", "probe") + tuple(f"meet_{k}" for k in range(1, n_robots))


OPTIONS = option_names(3)


@dataclass(frozen=True)
class OptionParams:
    """The option layer's settings (steps are control steps of 0.1 s)."""

    decision_steps: int = 5
    """Control steps per decision."""
    excite_speed: float = 1.0
    """Wheel command of ``excite`` (the scripted policy's investigation speed)."""
    clear_m: float = 0.6
    """``excite`` drives back instead of ahead when the sonar reads less than this."""
    probe_speed: float = 0.5
    """Wheel command ahead while a probe runs (the scripted policy's)."""
    alarm_p: float = 0.01
    """``probe`` asks for the probe (none running or confirmed) once P(H0) has been below this
    (layer 1's detection threshold P_DT) for ``alarm_steps`` control steps in a row, with a fault
    the probe tests (H1..H5) the most probable, at least ``lead_p`` (:meth:`OptionDriver.alarmed`);
    the action mask allows ``probe`` then only."""
    alarm_steps: int = 3
    """See ``alarm_p`` (the scripted policy's probe rule counts the same three steps)."""
    lead_p: float = 0.9
    """``probe`` asks for the probe only once the most probable fault has at least this probability."""

    def __post_init__(self) -> None:
        positive_fields(self)
        for name in ("excite_speed", "probe_speed"):
            if getattr(self, name) > 1:
                raise ValueError(f"OptionParams.{name}: expected a wheel command <= 1, got {getattr(self, name)!r}")
        for name in ("alarm_p", "lead_p"):
            if getattr(self, name) >= 1:
                raise ValueError(f"OptionParams.{name}: expected a probability < 1, got {getattr(self, name)!r}")


def option_obs_layout(n_robots: int = 3) -> dict[str, slice]:
    """Where each part of a robot's decision-level observation lies (see the module docstring)."""
    if isinstance(n_robots, bool) or not isinstance(n_robots, numbers.Integral) or n_robots < 2:
        raise ValueError(f"n_robots: expected an int >= 2 (a team), got {n_robots!r}")
    n, peers = int(n_robots), int(n_robots) - 1
    pairs = n * (n - 1) // 2
    sizes = [
        ("log_p", 8),
        ("probe", 4),
        ("statuses", 8 * n),
        ("since_met", pairs),
        ("met_since_suspect", pairs),
        ("peers", 2 * peers),
        ("time_left", 1),
        ("agent", n),
        ("option", 5 + peers),
        ("option_age", 1),
        ("peer_options", 4 * peers),
        ("capability", 3 * n),
        ("sizing", n),
        ("located", 2 * peers),
    ]
    return slices_of(sizes)


class OptionDriver:
    """A team's options, step by step: ``observe(task_obs)``, ``features()``, ``choose(c)``, ``actions()``.

    ``observe`` takes the task's observation dict of each control step (after ``reset`` and after
    every ``step``), ``features`` gives the decision-level observations ``(n, d)`` from the last
    one, ``choose`` sets each robot's option (ints in ``range(len(options))``), ``actions`` gives the
    task's action dict for the last observation. Deterministic given ``reset(seed)``.
    """

    def __init__(
        self,
        n_agents: int = 3,
        params: OptionParams | None = None,
        *,
        memory_steps: int = 300,
        max_cycles: int = MAX_CYCLES,
        camera_range_m: float = 3.0,
        seed: int = 0,
    ):
        params = OptionParams() if params is None else params
        if not isinstance(params, OptionParams):
            raise TypeError(f"params: expected an OptionParams or None, got {type(params).__name__}")
        self.p, self.n = params, int(n_agents)
        self.names = option_names(self.n)
        self.layout, self.task_layout = option_obs_layout(self.n), obs_layout(self.n)
        self.memory_steps, self.max_cycles, self.camera_range_m = int(memory_steps), int(max_cycles), camera_range_m
        self.motion = HuddlePolicy(self.n, seed=seed)  # approach, face, rock; its WanderPolicy explores
        # the pairs in each robot's relative order: (self, peer 1), (self, peer 2), ..., (peer 1, peer 2), ...
        n = self.n
        rel = [[(i + k) % n for k in range(n)] for i in range(n)]
        self.peer_order = [r[1:] for r in rel]
        self.pair_rows = [[(r[a], r[b]) for a in range(n) for b in range(a + 1, n)] for r in rel]
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        """A new episode (every robot on ``hold``); an int ``seed`` restarts the generators."""
        self.motion.reset(seed)
        n = self.n
        self.option = np.full(n, HOLD, dtype=np.int64)
        self.age = np.zeros(n, dtype=np.int64)
        self.step = -1  # control steps observed so far, minus one
        self.met_step = np.full((n, n), -(10**9), dtype=np.int64)  # last completed meeting of each pair
        self.suspect_step = -(10**9)  # the latest step a status turned suspect
        self.suspects = (False,) * (2 * n)  # per robot (sonar, compass): its layer-2 status is suspect
        self.low_steps = [0] * n  # per robot: control steps in a row with P(H0) below alarm_p
        self.obs: list[np.ndarray] | None = None
        self._sent: np.ndarray | None = None  # the last action rows, for the team's odometry

    # ---------------------------------------------------------------- per control step
    def observe(self, observations: Mapping[str, np.ndarray]) -> None:
        """Take the task observations of a control step (all robots)."""
        if len(observations) != self.n:
            raise ValueError(f"observations: expected one for each of the {self.n} robots, got {len(observations)}")
        self.observe_rows(np.stack([observations[a] for a in sorted(observations)]))

    def observe_rows(self, rows: np.ndarray) -> None:
        """:meth:`observe` from the observations as rows ``(n, 43)``, robot i in row i."""
        lay = self.task_layout
        rows = np.asarray(rows, dtype=np.float64)
        self.obs = list(rows)
        self.step += 1
        # the per-robot logic reads Python numbers: single entries of an array cost more
        values = rows.tolist()
        status = lay["coop_status"].start
        suspects = tuple(r[status + 4 * s + STATUS_SUSPECT] > 0.5 for r in values for s in (0, 1))
        if any(now and not before for now, before in zip(suspects, self.suspects)):  # a status newly suspect
            self.suspect_step = self.step
        self.suspects = suspects
        self._core = [r[lay["core"]] for r in values]
        self._capability = [capability(r, lay) for r in values]
        self.motion.observe_team(self._core, self._capability, self._sent)
        since = lay["since_met"]
        for i, r in enumerate(values):
            for k, v in enumerate(r[since]):
                if v == 0.0:  # a meeting of i and its peer k completed now
                    j = self.peer_order[i][k]
                    self.met_step[i, j] = self.met_step[j, i] = self.step
                    self.motion.completed(i, j, self._core[i])
        self._probe = [[v > 0.5 for v in r[lay["probe"]]] for r in values]
        self._probabilities = [r[lay["probabilities"]] for r in values]
        self.low_steps = [k + 1 if p[0] < self.p.alarm_p else 0 for k, p in zip(self.low_steps, self._probabilities)]
        self.peers = [self.motion.observe(i, core) for i, core in enumerate(self._core)]

    def features(self) -> np.ndarray:
        """The decision-level observations ``(n, d)`` float32 of the last observed step."""
        if self.obs is None:
            raise RuntimeError("features() before observe(): reset the env first")
        lay, tl, n = self.layout, self.task_layout, self.n
        motion = self.motion
        located_steps = motion.p.located_steps
        out = np.zeros((n, lay["all"].stop), dtype=np.float32)
        status = [o[tl["coop_status"]] for o in self.obs]
        any_suspect = any(self.suspects)
        for i, o in enumerate(self.obs):
            row = out[i]
            p = o[tl["probabilities"]]
            row[lay["log_p"]] = np.maximum(np.log10(np.maximum(p, 1e-300)) / 10.0, -1.0)
            row[lay["probe"]] = o[tl["probe"]]
            row[lay["statuses"]] = np.concatenate([status[j] for j in [i, *self.peer_order[i]]])
            pairs = self.pair_rows[i]
            since = [(self.step - self.met_step[a, b]) / self.memory_steps for a, b in pairs]
            row[lay["since_met"]] = np.clip(since, 0.0, 1.0)
            row[lay["met_since_suspect"]] = [
                1.0 if any_suspect and self.met_step[a, b] >= self.suspect_step else 0.0 for a, b in pairs
            ]
            core = o[tl["core"]]
            seen = [(core[5 + 3 * k] > 0.5, core[7 + 3 * k]) for k in range(n - 1)]
            row[lay["peers"]] = np.ravel(
                [(1.0, min(1.0, r / self.camera_range_m)) if s else (0.0, 0.0) for s, r in seen]
            )
            row[lay["time_left"]] = max(0.0, 1.0 - self.step / self.max_cycles)
            row[lay["agent"].start + i] = 1.0
            row[lay["option"].start + int(self.option[i])] = 1.0
            row[lay["option_age"]] = min(1.0, self.age[i] / self.memory_steps)
            order = [i, *self.peer_order[i]]
            po = lay["peer_options"].start
            for k, j in enumerate(self.peer_order[i]):
                row[po + 4 * k + self._relation(j, i)] = 1.0
            cap = lay["capability"].start
            for k, j in enumerate(order):
                c = self._capability[j]
                row[cap + 3 * k : cap + 3 * k + 3] = (c.sonar, c.drives, c.turns)
            row[lay["sizing"]] = [1.0 if motion.sizing_left[j] > 0 else 0.0 for j in order]
            loc = lay["located"].start
            for k, j in enumerate(self.peer_order[i]):
                where = motion.picture.locate(i, j, located_steps)
                if where is None:
                    row[loc + 2 * k : loc + 2 * k + 2] = (0.0, 1.0)
                else:
                    row[loc + 2 * k : loc + 2 * k + 2] = (1.0, min(1.0, where[1] / self.camera_range_m))
        return out

    def _relation(self, j: int, i: int) -> int:
        """What robot j runs, seen from robot i: 0 meets i, 1 meets another, 2 works a wheel, 3 holds or explores."""
        opt = int(self.option[j])
        if opt >= MEET:
            return 0 if self.peer_order[j][opt - MEET] == i else 1
        return 2 if opt in (EXCITE, ROCK, PROBE) else 3

    def alarmed(self, i: int) -> bool:
        """Robot i's layer 1 has alarmed for ``alarm_steps`` control steps on a fault the probe
        tests, and names it clearly: P(H0) < ``alarm_p`` all that time, the most probable fault
        one of H1..H5 and at least ``lead_p`` (a robot that spun in place leaves H1 and H2 near
        equal, and a probe then reverses a wheel at random)."""
        p = self._probabilities[i]
        lead = max(range(1, 8), key=lambda h: p[h])  # the first of equals, as argmax
        return self.low_steps[i] >= self.p.alarm_steps and lead <= 5 and p[lead] >= self.p.lead_p

    def action_masks(self) -> np.ndarray:
        """Which options each robot may choose now, ``(n, n_options)`` int8 (see the module docstring)."""
        if self.obs is None:
            raise RuntimeError("action_masks() before observe(): reset the env first")
        out = np.ones((self.n, len(self.names)), dtype=np.int8)
        for i in range(self.n):
            _, running, _, confirmed = self._probe[i]
            if running:
                out[i] = 0
                out[i, PROBE] = 1
            else:
                out[i, PROBE] = not confirmed and self.alarmed(i)
        return out

    def choose(self, choices) -> None:
        """Set each robot's option: ``choices`` a sequence of ``n`` ints in ``range(len(self.names))``."""
        c = self.check(choices)
        self.age = np.where(c == self.option, self.age, 0)
        self.option = c

    def check(self, choices) -> np.ndarray:
        """``choices`` as validated option indices (int64), or a ``ValueError`` naming what was expected."""
        c = np.asarray(choices)
        if c.shape != (self.n,) or not np.issubdtype(c.dtype, np.integer):
            if c.shape == (self.n,) and np.issubdtype(c.dtype, np.floating) and np.all(c == np.round(c)):
                c = c.astype(np.int64)  # whole floats, as some vector wrappers hand Discrete actions back
            else:
                raise ValueError(
                    f"choices: expected {self.n} ints in [0, {len(self.names)}) (one option per robot), got {choices!r}"
                )
        if np.any((c < 0) | (c >= len(self.names))):
            raise ValueError(
                f"choices: expected ints in [0, {len(self.names)}) ({', '.join(self.names)}), got {c.tolist()}"
            )
        return c.astype(np.int64)

    def actions(self) -> dict[str, np.ndarray]:
        """The task's actions (wheels, probe request) for the last observed step, per robot."""
        return {f"robot_{i}": row for i, row in enumerate(self.action_rows())}

    def action_rows(self) -> np.ndarray:
        """:meth:`actions` as rows ``(n, 3)`` float32, robot i in row i."""
        if self.obs is None:
            raise RuntimeError("actions() before observe(): reset the env first")
        p = self.p
        out = []
        for i, (opt, core, flags) in enumerate(zip(self.option.tolist(), self._core, self._probe)):
            probe = -1.0
            if opt == HOLD:
                wheels = np.zeros(2)
            elif opt == EXPLORE:
                wheels = self.motion.wander.act(i, core, self.motion.sonar_ok(i))
            elif opt == EXCITE:
                v = p.excite_speed if core[4] > p.clear_m else -p.excite_speed
                wheels = np.array([v, v])
            elif opt == ROCK:
                wheels = self.motion.rock(i)
            elif opt == PROBE:
                idle, running, _, confirmed = flags
                if running or confirmed:
                    wheels = np.array([p.probe_speed, p.probe_speed])
                elif self.alarmed(i):
                    probe = 1.0
                    wheels = np.array([p.probe_speed, p.probe_speed])
                else:  # investigate: straight and hard, so that the alarm names the wheel
                    v = p.excite_speed if core[4] > p.clear_m else -p.excite_speed
                    wheels = np.array([v, v])
            else:
                j = self.peer_order[i][opt - MEET]
                wheels = self.motion.toward(i, j, self.peers[i], core)
            if opt != PROBE and not flags[1]:  # no probe running: a stuck wheel steers with the other
                wheels = one_wheel(wheels, self._probabilities[i])
            out.append((wheels[0], wheels[1], probe))
        self.age += 1
        self._sent = np.array(out, dtype=np.float32)
        return self._sent.copy()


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

    metadata = {"name": "coopfdi_team_options_v0", "is_parallelizable": True, "render_modes": ["rgb_array", "human"]}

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
        self.driver.observe(obs)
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
                self.driver.observe(obs)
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
    """``coopfdi_env/TeamOptions-v0``: :class:`TeamOptions` for one centralised controller.

    Action ``MultiDiscrete([7] * n)`` (robot i's option), observation the robots' decision-level
    observations concatenated ``(n * d,)``, reward their sum; truncated at the task's end
    (300 control steps, 60 decisions); ``info`` is the last control step's, per agent.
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
    """Register ``coopfdi_env/TeamOptions-v0`` (idempotent)."""
    from gymnasium.envs.registration import register, registry

    if OPTIONS_ID not in registry:
        register(id=OPTIONS_ID, entry_point="coopfdi_env.task.options:make_options_gym_env")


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
        self.driver.observe(observations)
        if self.t % self.driver.p.decision_steps == 0:
            self.driver.choose(self.chooser(self.driver.features(), self))
        self.t += 1
        return self.driver.actions()
