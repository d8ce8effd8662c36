"""The envs: a PettingZoo parallel env and two Gymnasium envs, thin adapters over ``TeamSim``.

Description
===========
Three small differential-drive robots (``robot_0``, ``robot_1``, ``robot_2``) in a walled
4 m x 4 m arena with a few pillars, top down. Each has two driven wheels with encoders, a digital
compass, a frontal sonar and a camera that recognises its peers by the red ball on top. Faults
(wheel slip, stuck wheels, encoders that read zero, sonar and compass offsets and stuck sensors)
are drawn per episode or given at reset, each with an onset time. The envs give each robot its
own sensor readings; ground truth is in the info dicts, for scoring. The fault detection layers
are wrappers (``coopfdi_env.wrappers``).

Action space
============
Per robot ``Box(-1, 1, (2,), float32)``:

| index | meaning                          | unit            | bounds   |
|-------|----------------------------------|-----------------|----------|
| 0     | right wheel speed command        | x max_wheel_speed_rad_s | [-1, 1] |
| 1     | left wheel speed command         | x max_wheel_speed_rad_s | [-1, 1] |

Finite values outside [-1, 1] are clipped; float64 (or any real dtype) is accepted. A wrong
shape, a non-numeric action, or NaN/inf raises ``ValueError``/``TypeError`` and changes nothing.
``CoopRobots-v0`` takes the three robots' commands concatenated, ``Box(-1, 1, (6,))``:
``[r0_right, r0_left, r1_right, r1_left, r2_right, r2_left]``.

Observation space
=================
Per robot ``Box(low, high, (5 + 3 * (n_robots - 1),), float32)``, the robot's own readings:

| index | meaning                                              | unit  | bounds                 |
|-------|------------------------------------------------------|-------|------------------------|
| 0     | right encoder (w1)                                   | rad/s | +-2 x max wheel speed  |
| 1     | left encoder (w2)                                    | rad/s | +-2 x max wheel speed  |
| 2     | turn rate phi_dot, from successive compass readings  | rad/s | +-4 x max turn rate    |
| 3     | compass heading                                      | deg   | [0, 360]               |
| 4     | sonar: distance ahead (sonar_range_m if nothing)     | m     | [0, sonar_range_m]     |
| 5+3k  | peer k in view of the camera (1) or not (0)          |       | [0, 1]                 |
| 6+3k  | bearing of peer k, counter-clockwise from heading; 0 if not in view | deg | +-camera_half_fov_deg |
| 7+3k  | range to peer k's centre, from its ball's apparent size; 0 if not in view | m | [0, 2 x (camera_range_m + body_radius_m)] |

The camera's range has a relative error growing with the range (``NoiseParams.camera_range_per_m``,
sigma = 0.03 d^2 by default: 1.2 cm at 0.64 m), drawn from a noise stream of its own.

Peers are ordered cyclically: robot i's peer k is robot (i + 1 + k) mod n. ``SingleRobot-v0``
has one robot and so 5 entries; ``CoopRobots-v0`` concatenates the three robots' observations.

Rewards
=======
0 every step: a documented placeholder. This env is the simulation core; the active-diagnosis
task and its reward are a wrapper of their own.

Starting state
==============
Pillars drawn from the reset seed (or fixed by ``ArenaParams``), robots at random collision-free
poses with random headings, at rest. ``reset(options=...)`` takes:

* ``"faults"``: a list of ``{"agent": "robot_1", "fault": "right_wheel_stuck", "onset_s": 2.0,
  "magnitude": ...}`` (magnitude where the fault has one, see ``coopfdi_env.sim.faults``); ``[]``
  means a healthy team; absent or ``None``: faults drawn from the env's ``FaultDistribution``.
  Optional per entry (docs/faults.md): ``"profile"``: ``"abrupt"`` (default), ``"incipient"``
  (with ``"ramp_s"``: the magnitude grows linearly from the onset over ramp_s seconds; slips and
  offsets only) or ``"intermittent"`` (with ``"on_s"``, ``"off_s"``: on and off periods from the
  onset). A robot may have two faults, on different components (a wheel, an encoder, the sonar,
  the compass). A bad value is a ``ValueError`` naming what is valid.
* ``"poses"``: ``{"robot_0": (x_m, y_m, heading_deg), ...}`` for some or all robots; the others
  are placed at random. A pose that overlaps a wall, pillar or robot is a ``ValueError``.
* ``"scenario"``: the path of a YAML scenario file holding ``faults`` and ``poses``
  (``coopfdi_env.sim.scenario``, docs/faults.md); a key given both there and here is a ``ValueError``.

Episode end
===========
No termination. Truncation after ``max_cycles`` steps (parallel env, default 600 = 60 s) or
``max_episode_steps`` (the gym ids are registered with 600).

Info
====
``infos[agent]["truth"] = {"fault", "onset_s", "magnitude", "in_collision"}`` for each agent, the
same keys every step (``fault`` is the episode's scheduled fault, active from ``onset_s``). The
gym envs use the same per-agent layout: ``info["robot_0"]["truth"]``. A robot with an incipient
or intermittent fault, or two faults, also has ``"profile"`` (its first fault's) and ``"faults"``
(every fault with its profile, times and level now; docs/faults.md); the four keys are then its
first fault's.

Arguments
=========
All envs take, as keywords: ``plant`` (``"pymunk"``, default, or ``"kinematic"``), ``noise`` (a
preset name ``"paper_layer1"`` (default), ``"paper_layer2"``, ``"experiment"``, or a
``NoiseParams``), ``robot`` (``RobotParams``), ``arena`` (``ArenaParams``), ``faults``
(``FaultDistribution``), ``dt_s`` (0.1), ``physics_substeps`` (4), ``render_mode`` (``None``,
``"human"``, ``"rgb_array"``). The parallel env also takes ``n_robots`` (3) and ``max_cycles``.

Rendering
=========
``render_mode=None`` (default): nothing is drawn and pygame is never imported. ``"rgb_array"``:
``render()`` returns the current frame, ``(H, W, 3)`` uint8, and nothing is drawn otherwise.
``"human"``: a window shows a frame at the end of every ``reset`` and ``step``, held to
``metadata["render_fps"]`` (10, real time); ``render()`` draws one more and returns ``None``.
Wrapped in the FDI layers (``coopfdi_env.wrappers``) or the task (``coopfdi_env.task``), the
frame of a step is drawn once the outermost of them returns, so it shows their state after that
same step; and it gains a panel per robot with the truth beside what each layer believes (see
``coopfdi_env.sim.render``). Rendering changes neither the simulation nor the FDI layers.
An env pickles and deep-copies in any render mode, also after ``render()``; the copy opens its
own window (or surface) at its first frame. ``close()`` shuts the window; safe to call twice.

Version history
===============
* v0: initial release. Amended before any release (CHANGELOG): the camera also gives each peer's
  range (entry 7 + 3k), for the close-range layer-2 meeting; the other entries moved up.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from .core import TeamSim, TeamView
from .render import RENDER_MODES, OverlayView, Renderer, RobotView, SceneView

__all__ = [
    "CoopFDIParallelEnv",
    "SingleRobotEnv",
    "CoopRobotsEnv",
    "TeamFrames",
    "parallel_env",
    "as_commands",
    "human_core",
    "draws_human_frame",
]

_METADATA = {"render_modes": list(RENDER_MODES), "render_fps": 10}


def as_commands(action, shape: tuple[int, ...], what: str = "action") -> np.ndarray:
    """Validate an action: a real array of ``shape``, finite; returns it clipped to [-1, 1], float64."""
    if isinstance(action, (str, bytes, Mapping)) or action is None:
        raise TypeError(f"{what}: expected a numeric array of shape {shape}, got {type(action).__name__}")
    try:
        raw = np.asarray(action)
    except (TypeError, ValueError):
        raise TypeError(f"{what}: expected a numeric array of shape {shape}, got {action!r}") from None
    if raw.dtype.kind not in "iuf":
        raise TypeError(f"{what}: expected a real numeric array of shape {shape}, got dtype {raw.dtype}")
    if raw.shape != shape:
        raise ValueError(f"{what}: expected shape {shape}, got {raw.shape}")
    arr = raw.astype(np.float64)
    if not np.isfinite(arr).all():
        raise ValueError(f"{what}: expected finite values in [-1, 1], got {arr.tolist()}")
    return np.minimum(np.maximum(arr, -1.0, out=arr), 1.0, out=arr)


def stack_commands(actions: Mapping, agents: list[str], width: int = 2) -> np.ndarray:
    """The agents' actions as one validated, clipped (n, width) array (one vectorised check for all)."""
    rows = []
    shape = (width,)
    for a in agents:
        act = actions[a]
        if not (type(act) is np.ndarray and act.shape == shape and act.dtype.kind in "iuf"):
            act = as_commands(act, shape, f"actions[{a!r}]")  # the slow road, with its error messages
        rows.append(act)
    arr = np.array(rows, dtype=np.float64)
    if not np.isfinite(arr).all():
        bad = agents[int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])]
        as_commands(actions[bad], shape, f"actions[{bad!r}]")  # raises, naming the agent
    return np.minimum(np.maximum(arr, -1.0, out=arr), 1.0, out=arr)


def _episode_seed(np_random: np.random.Generator, seed: int | None) -> int:
    """The episode's seed: the reset seed itself, or a fresh draw from the env's generator."""
    if seed is not None:
        return seed
    return int(np_random.integers(0, 2**63))


def _check_render_mode(render_mode) -> None:
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode: expected None or one of {', '.join(RENDER_MODES)}, got {render_mode!r}")


def human_core(env) -> _Rendering | None:
    """The coopfdi env at the bottom of ``env``'s wrapper stack if its render mode is ``"human"``, else None.

    A wrapper keeps it as ``self._human_core`` for :func:`draws_human_frame`.
    """
    core = env.unwrapped
    return core if isinstance(core, _Rendering) and core.render_mode == "human" else None


def draws_human_frame(method):
    """Decorate ``reset`` and ``step`` of a coopfdi env, or of a wrapper on one, for ``"human"`` rendering.

    The Gymnasium/PettingZoo convention: in ``"human"`` mode the env draws a frame at the end of
    every ``reset`` and ``step``. A wrapper that updates its own state after the inner env's
    step (the FDI layers) must be in that frame, so the frame is drawn by the outermost decorated
    call of the stack, once it returns: each decorated call counts itself in and out on the core
    env, and the count back at zero draws. So exactly one frame per reset or step, after every
    decorated wrapper has done its part, in any stacking order; none if the call raised. The
    instance needs ``_human_core`` (:func:`human_core`); with ``None`` (no ``"human"`` mode) the
    call goes straight through.
    """

    @functools.wraps(method)
    def call(self, *args, **kwargs):
        core = self._human_core
        if core is None:
            return method(self, *args, **kwargs)
        core._frame_depth += 1
        try:
            out = method(self, *args, **kwargs)
        finally:
            core._frame_depth -= 1
        if core._frame_depth == 0:
            core.render()
        return out

    return call


class _Rendering:
    """Scene snapshots of a TeamView (a TeamSim) for the renderer, FDI overlays, human frames; shared by all envs."""

    sim: TeamView
    render_mode: str | None
    _renderer: Renderer | None = None
    _overlay_sources: tuple = ()
    _frame_depth = 0  # decorated reset/step calls in progress (draws_human_frame)
    _human_core: _Rendering | None = None

    def _init_rendering(self, render_mode: str | None) -> None:
        self.render_mode = render_mode
        self._human_core = self if render_mode == "human" else None

    def add_overlay_source(self, source) -> None:
        """Draw what ``source.overlay()`` returns (an ``OverlayView``, or None) in every frame.

        The FDI wrappers register their layers here (``coopfdi_env.wrappers.base``); this module
        knows nothing of them but that method. Sources are asked in the order registered, at
        render time only.
        """
        if not callable(getattr(source, "overlay", None)):
            raise TypeError(f"source: expected an object with an overlay() method, got {type(source).__name__}")
        self._overlay_sources = (*self._overlay_sources, source)

    def _overlays(self) -> tuple[OverlayView, ...]:
        out = []
        for source in self._overlay_sources:
            overlay = source.overlay()
            if overlay is not None:
                if not isinstance(overlay, OverlayView):
                    raise TypeError(
                        f"{type(source).__name__}.overlay(): expected an OverlayView or None, got {type(overlay).__name__}"
                    )
                out.append(overlay)
        return tuple(out)

    def _scene(self) -> SceneView:
        sim, m = self.sim, self.sim.last
        robots = []
        for i, name in enumerate(sim.agents):
            x, y, phi = sim.plant.pose[i]
            spec = next((s for s in sim.faults if s.robot == i), None)
            active = sim.active_fault(i)
            robots.append(
                RobotView(
                    label=name,
                    x_m=float(x),
                    y_m=float(y),
                    heading_rad=float(phi),
                    body_radius_m=sim.robot.body_radius_m,
                    sonar_m=float(m.sonar_m[i]),
                    sonar_half_angle_rad=math.radians(sim.robot.sonar_half_angle_deg),
                    camera_half_fov_rad=math.radians(sim.robot.camera_half_fov_deg),
                    camera_range_m=sim.robot.camera_range_m,
                    fault=active,
                    pending_fault=spec is not None and active is None,
                    visible_peers=tuple(int(j) for j in np.flatnonzero(m.visible[i])),
                    in_collision=bool(sim.plant.in_collision[i]),
                    scheduled_fault=None if spec is None else spec.fault,
                    onset_s=None if spec is None else spec.onset_s,
                    magnitude=None if spec is None else spec.magnitude,
                )
            )
        return SceneView(
            sim.arena.width_m, sim.arena.height_m, sim.layout.obstacles, tuple(robots), sim.time_s, self._overlays()
        )

    def render(self):
        """The current frame: an ``(H, W, 3)`` uint8 array (``"rgb_array"``), or ``None`` (``"human"``: drawn in the window).

        Called by hand in either mode; in ``"human"`` mode ``reset`` and ``step`` also call it,
        once each (see :func:`draws_human_frame`). Rendering reads the simulation and the FDI
        layers and changes neither.
        """
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode= at construction")
            return None
        if self.sim.last is None:
            raise RuntimeError("call reset() before render()")
        if self._renderer is None:
            self._renderer = Renderer(self.render_mode, fps=self.metadata["render_fps"])
        return self._renderer.render(self._scene())

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class TeamFrames(_Rendering):
    """The frames of one team of a batch, as an env of that team draws them (see *Rendering*):
    ``sim`` a :class:`~coopfdi_env.sim.core.TeamView`, ``sources`` the overlay sources (objects
    with an ``overlay()`` method, in the order their panels are drawn). ``render()`` and ``close()``
    as the envs'; whoever steps the batch draws a ``"human"`` frame by calling ``render()``."""

    metadata = dict(_METADATA)

    def __init__(self, sim: TeamView, render_mode: str | None, sources=()):
        _check_render_mode(render_mode)
        if not isinstance(sim, TeamView):
            raise TypeError(f"sim: expected a TeamView (a team of a BatchSim), got {type(sim).__name__}")
        self.sim = sim
        self._init_rendering(render_mode)
        for source in sources:
            self.add_overlay_source(source)


class CoopFDIParallelEnv(_Rendering, ParallelEnv):
    __doc__ = __doc__
    metadata = {**_METADATA, "name": "coopfdi_v0", "is_parallelizable": True}

    def __init__(self, *, n_robots: int = 3, max_cycles: int = 600, render_mode: str | None = None, **config):
        _check_render_mode(render_mode)
        self.sim = TeamSim(n_robots=n_robots, max_steps=max_cycles, **config)
        self._init_rendering(render_mode)
        self.max_cycles = self.sim.max_steps
        self.possible_agents = list(self.sim.agents)
        self.agents: list[str] = []
        box_obs = spaces.Box(self.sim.obs_low, self.sim.obs_high, dtype=np.float32)
        self.observation_spaces = {a: box_obs for a in self.possible_agents}
        self.action_spaces = {a: spaces.Box(-1.0, 1.0, (2,), dtype=np.float32) for a in self.possible_agents}
        self.np_random, _ = seeding.np_random(None)

    def observation_space(self, agent):
        return self.observation_spaces[agent]

    def action_space(self, agent):
        return self.action_spaces[agent]

    @draws_human_frame
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.np_random, _ = seeding.np_random(seed)
        obs = self.sim.reset(_episode_seed(self.np_random, seed), options)
        self.agents = list(self.possible_agents)
        infos = self.sim.infos()
        return dict(zip(self.agents, obs)), dict(zip(self.agents, infos))

    def _commands(self, actions) -> np.ndarray:
        if not isinstance(actions, Mapping):
            raise TypeError(f"actions: expected a dict {{agent: action}}, got {type(actions).__name__}")
        if not self.agents:
            raise ValueError("step() after the episode ended; call reset()")
        unknown = [a for a in actions if a not in self.agents]
        if unknown:
            raise ValueError(f"actions: unknown agent(s) {unknown}; expected {', '.join(self.agents)}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"actions: missing agent(s) {missing}; expected one action for each of {self.agents}")
        return stack_commands(actions, self.possible_agents)

    @draws_human_frame
    def step(self, actions):
        return self._step_rows(self._commands(actions))

    def _step_rows(self, commands: np.ndarray):
        """``step`` with the actions already validated and clipped: (n, 2) float64 rows in
        ``possible_agents`` order, during an episode (the FDI adapters' way in, which checked them)."""
        obs = self.sim.step(commands)
        agents = self.agents
        truncated = self.sim.step_count >= self.max_cycles
        rewards = {a: 0.0 for a in agents}
        terminations = {a: False for a in agents}
        truncations = {a: truncated for a in agents}
        observations = dict(zip(agents, obs))
        infos = dict(zip(agents, self.sim.infos()))
        if truncated:
            self.agents = []
        return observations, rewards, terminations, truncations, infos


def parallel_env(**config) -> CoopFDIParallelEnv:
    """The PettingZoo parallel env; see ``CoopFDIParallelEnv`` for the manual."""
    return CoopFDIParallelEnv(**config)


class _GymTeamEnv(_Rendering, gymnasium.Env):
    """n robots under one controller: flattened actions and observations."""

    metadata = dict(_METADATA)
    n_robots = 3

    def __init__(self, *, render_mode: str | None = None, **config):
        _check_render_mode(render_mode)
        self.sim = TeamSim(n_robots=self.n_robots, **config)
        self._init_rendering(render_mode)
        n = self.n_robots
        self.observation_space = spaces.Box(
            np.tile(self.sim.obs_low, n), np.tile(self.sim.obs_high, n), dtype=np.float32
        )
        self.action_space = spaces.Box(-1.0, 1.0, (2 * n,), dtype=np.float32)

    def _info(self) -> dict:
        return dict(zip(self.sim.agents, self.sim.infos()))

    @draws_human_frame
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs = self.sim.reset(_episode_seed(self.np_random, seed), options)
        return obs.reshape(-1), self._info()

    @draws_human_frame
    def step(self, action):
        commands = as_commands(action, self.action_space.shape).reshape(self.n_robots, 2)
        obs = self.sim.step(commands)
        return obs.reshape(-1), 0.0, False, False, self._info()


class SingleRobotEnv(_GymTeamEnv):
    __doc__ = "One robot alone in the arena (the layer-1 setting).\n" + __doc__
    n_robots = 1


class CoopRobotsEnv(_GymTeamEnv):
    __doc__ = "The three robots under one centralised controller.\n" + __doc__
    n_robots = 3
