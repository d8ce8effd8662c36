"""Thin adapters that run one FDI layer (a plain class) on a PettingZoo or a Gymnasium env.

An FDI layer (``Layer``) knows nothing of either API. It sees what the robots could see: the
measurements of the step (``sim.last``), the commands that were actually sent
(``sim.commands_rad_s``), and whatever it is told by peers; it may reverse a wheel's command (the
probe), add components to the action, append features to the observation, and writes a report per
robot. ``ParallelFDIWrapper`` and ``GymFDIWrapper`` do the API work and nothing else, so that the
PettingZoo side and the Gymnasium side share one implementation of each layer; the layer's work
around each step is that of ``FDILayers`` (``coopfdi_env.wrappers.layers``) for the env's one team,
what the batched env runs for its E teams. The layers are ``ContinuousLayer`` and ``CooperativeLayer``.

Wrappers compose in either order: each writes its own key under ``info[agent]["fdi"]`` (and checks
that the key is free), appends its own features after the inner env's observation (so a robot's
raw readings always lead), and strips its own action components before passing the wheel
commands inward.

Rendering: a layer may describe its belief per robot for the frames (``Layer.overlay``, plain
data of ``coopfdi_env.sim.render``); the adapters register it with the core env, which draws it
beside the truth at render time only. With the core env in ``"human"`` mode the frame of a
reset or step is drawn once the outermost adapter returns (``coopfdi_env.sim.envs.draws_human_frame``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo.utils.wrappers import BaseParallelWrapper

from coopfdi_env.sim.core import TeamSim
from coopfdi_env.sim.envs import CoopFDIParallelEnv, as_commands, draws_human_frame, human_core, stack_commands
from coopfdi_env.sim.scene import OverlayView

from .layers import FDILayers


class Layer(ABC):
    """The interface an FDI layer implements for the adapters (see the module docstring).

    Subclasses implement ``bind``, ``reset``, ``after_step`` and ``report``; the rest have
    defaults for a layer that adds no action components and no observation features.
    """

    key: str = ""
    action_extra: int = 0  # extra action components per robot, each in [-1, 1]

    @abstractmethod
    def bind(self, sim: TeamSim) -> None:
        """Called once, with the simulation the layer reads (n, dt, robot and noise parameters, ``last``,
        ``commands_rad_s``): a team (``TeamView``), or all the robots of a batch as one team (layer 1
        in ``FDILayers``)."""

    def feature_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Low and high of the features this layer appends per robot (empty when it appends none)."""
        return np.zeros(0, np.float32), np.zeros(0, np.float32)

    @abstractmethod
    def reset(self) -> None:
        """A new episode: forget everything (called before the inner env's reset)."""

    def before_step(self, commands: np.ndarray, extra: np.ndarray | None) -> np.ndarray:
        """Normalised wheel commands (n, 2) to send, given the policy's (and its extra components)."""
        return commands

    @abstractmethod
    def after_step(self, sim: TeamSim) -> None:
        """Read the step's measurements and commands from ``sim`` and update the layer."""

    @abstractmethod
    def report(self, i: int) -> dict:
        """Robot i's report for ``info[agent]["fdi"][key]``: fresh plain objects every call."""

    def features(self) -> np.ndarray:
        """(n, k) float32, the appended observation features of every robot."""
        return np.zeros((0, 0), np.float32)

    def overlay(self) -> OverlayView | None:
        """What this layer believes, per robot, for the rendered frames (None: nothing to draw).

        Called at render time only, after ``reset``; it must read the layer's state and change
        nothing. The default draws nothing.
        """
        return None


def _sim_of(env) -> TeamSim:
    sim = getattr(env.unwrapped, "sim", None)
    if not isinstance(sim, TeamSim):
        raise TypeError(f"expected a coopfdi env (parallel_env() or a coopfdi_env/* gym id), got {env!r}")
    return sim


def _add_report(info: dict, key: str, report: dict) -> None:
    fdi = info.setdefault("fdi", {})
    assert key not in fdi, f"info['fdi'][{key!r}] is already taken"  # the adapters refuse a second wrap
    fdi[key] = report


def find_layer(env, cls: type) -> Layer | None:
    """The first FDI layer of type ``cls`` in ``env``'s wrapper stack, or None."""
    return next((layer for layer in _layers_in(env) if isinstance(layer, cls)), None)


def _layers_in(env) -> list[Layer]:
    """The FDI layers of ``env``'s wrapper stack, outermost first. An env that runs its layers itself
    (a view of a batch of one, ``coopfdi_env.task.scalar``) names them as ``fdi_layers``, outermost
    first; the walk stops there."""
    out, e = [], env
    while e is not None:
        if getattr(type(e), "fdi_layers", None) is not None:
            return out + [layer for layer in e.fdi_layers if isinstance(layer, Layer)]
        layer = e.__dict__.get("layer") if hasattr(e, "__dict__") else None
        if isinstance(layer, Layer):
            out.append(layer)
        inner = e.__dict__.get("env") if hasattr(e, "__dict__") else None
        e = None if inner is e else inner
    return out


def _fdi_in(env) -> list[FDILayers]:
    """The ``FDILayers`` of the FDI wrappers in ``env``'s stack, outermost first."""
    out, e = [], env
    while e is not None and hasattr(e, "__dict__"):
        driver = e.__dict__.get("_driver")
        if isinstance(driver, _Driver):
            out.append(driver.fdi)
        inner = e.__dict__.get("env")
        e = None if inner is e else inner
    return out


class _Driver:
    """What both adapters share: the wrapper's layer run as the ``FDILayers`` of its env's team
    (E = 1, ``coopfdi_env.wrappers.layers``), linked to the other FDI wrappers' of the stack.

    A robot's action is the inner env's action (its first two entries the wheel commands) with
    this layer's extra components after it; ``split`` peels those off and lets the layer adjust
    the wheel commands (the probe) before the rest goes inward.
    """

    def __init__(self, env, layer: Layer, observe: bool, inner_width: int):
        self.sim = _sim_of(env)
        if layer.key not in ("continuous", "cooperative"):
            raise TypeError(f"layer: expected a ContinuousLayer or a CooperativeLayer, got {type(layer).__name__}")
        if find_layer(env, type(layer)) is not None:
            raise ValueError(
                f"{type(layer).__name__}: this env is already wrapped in the same FDI layer "
                f"(info['fdi'][{layer.key!r}] would be written twice); wrap each layer once"
            )
        self.layer, self.observe = layer, observe
        if layer.key == "continuous":
            self.fdi = FDILayers([self.sim], continuous=layer, defer_idle=False)
        else:
            self.fdi = FDILayers([self.sim], cooperative=[layer], defer_idle=False)
        for other in _fdi_in(env):
            self.fdi.link(other)
            other.link(self.fdi)
        env.unwrapped.add_overlay_source(layer)
        self.n, self.inner_width = self.sim.n, inner_width
        self.width = inner_width + layer.action_extra
        self.feat_low, self.feat_high = self.fdi.feature_bounds()

    def split(self, actions: np.ndarray) -> np.ndarray:
        """(n, width) validated actions -> (n, inner_width) actions for the inner env, in [-1, 1]."""
        return self.fdi.split(actions[None], self.inner_width)[0]

    def finish(self, infos: list[dict], obs: np.ndarray | None) -> np.ndarray | None:
        """After a reset or step: this layer's report written into each robot's info
        (``FDILayers.reports``); (n, d) inner observations -> (n, d + k) with this layer's
        features (``observe``), float32; None passes."""
        key = self.layer.key
        for info, report in zip(infos, self.fdi.reports(key, 0)):
            _add_report(info, key, report)
        if not self.observe or obs is None:
            return obs
        return np.concatenate([obs, self.fdi.features()[0]], axis=1).astype(np.float32, copy=False)


class ParallelFDIWrapper(BaseParallelWrapper):
    """A PettingZoo ``BaseParallelWrapper`` running one FDI layer (see the module docstring)."""

    def __init__(self, env, layer: Layer, observe: bool = False):
        super().__init__(env)
        self.layer = layer
        self._driver = _Driver(env, layer, observe, env.action_space(env.possible_agents[0]).shape[0])
        self._human_core = human_core(env)
        self.metadata = env.metadata
        inner_obs = env.observation_space(env.possible_agents[0])
        inner_act = env.action_space(env.possible_agents[0])
        if observe:
            d = self._driver
            box = spaces.Box(
                np.concatenate([inner_obs.low, d.feat_low]).astype(np.float32),
                np.concatenate([inner_obs.high, d.feat_high]).astype(np.float32),
                dtype=np.float32,
            )
        else:
            box = inner_obs
        self._obs_spaces = {a: box for a in env.possible_agents}
        # Validated rows go straight into a coopfdi env or adapter below (no second dict, no second
        # check); any other wrapper in between gets the dict of actions its API expects.
        self._inner_rows = env._step_rows if isinstance(env, (CoopFDIParallelEnv, ParallelFDIWrapper)) else None
        act = spaces.Box(-1.0, 1.0, (self._driver.width,), np.float32) if layer.action_extra else inner_act
        self._act_spaces = {a: act for a in env.possible_agents}

    def observation_space(self, agent):
        return self._obs_spaces[agent]

    def action_space(self, agent):
        return self._act_spaces[agent]

    def _finish(self, obs: dict, infos: dict) -> tuple[dict, dict]:
        d = self._driver
        rows = d.finish([infos[a] for a in obs], np.stack(list(obs.values())) if d.observe and obs else None)
        if rows is not None:
            obs = dict(zip(obs, rows))
        return obs, infos

    @draws_human_frame
    def reset(self, seed: int | None = None, options: dict | None = None):
        self._driver.fdi.reset()
        obs, infos = self.env.reset(seed=seed, options=options)
        return self._finish(obs, infos)

    @draws_human_frame
    def step(self, actions: dict):
        d = self._driver
        if not isinstance(actions, dict):
            raise TypeError(f"actions: expected a dict {{agent: action}}, got {type(actions).__name__}")
        live = list(self.env.agents)  # all robots or none: the team lives and ends together
        unknown = [a for a in actions if a not in live]
        missing = [a for a in live if a not in actions]
        if unknown or missing:
            raise ValueError(f"actions: expected one action for each of {live}; unknown {unknown}, missing {missing}")
        if len(live) != d.n:
            raise ValueError("step() after the episode ended; call reset()")
        return self._step_rows(stack_commands(actions, live, d.width))

    def _step_rows(self, rows: np.ndarray):
        """``step`` with the actions validated: (n, width) rows in the agents' order."""
        d = self._driver
        commands = d.split(rows)
        if self._inner_rows is not None:
            obs, rewards, terms, truncs, infos = self._inner_rows(commands)
        else:
            obs, rewards, terms, truncs, infos = self.env.step(dict(zip(self.env.agents, commands)))
        d.fdi.after_step()
        obs, infos = self._finish(obs, infos)
        return obs, rewards, terms, truncs, infos


class GymFDIWrapper(gymnasium.Wrapper, gymnasium.utils.RecordConstructorArgs):
    """A ``gymnasium.Wrapper`` running one FDI layer on ``SingleRobot-v0`` or ``CoopRobots-v0``."""

    def __init__(self, env: gymnasium.Env, layer: Layer, observe: bool = False):
        # Subclasses record their own constructor arguments first (RecordConstructorArgs), so
        # that Gymnasium can rebuild the wrapper stack from env.spec.
        gymnasium.Wrapper.__init__(self, env)
        self.layer = layer
        n = _sim_of(env).n
        self._driver = d = _Driver(env, layer, observe, env.action_space.shape[0] // n)
        self._human_core = human_core(env)
        if observe:
            low = np.concatenate([env.observation_space.low.reshape(n, -1), np.tile(d.feat_low, (n, 1))], axis=1)
            high = np.concatenate([env.observation_space.high.reshape(n, -1), np.tile(d.feat_high, (n, 1))], axis=1)
            self.observation_space = spaces.Box(
                low.reshape(-1).astype(np.float32), high.reshape(-1).astype(np.float32), dtype=np.float32
            )
        if layer.action_extra:
            self.action_space = spaces.Box(-1.0, 1.0, (n * d.width,), np.float32)

    def _finish(self, obs: np.ndarray, info: dict) -> np.ndarray:
        d = self._driver
        return d.finish([info[a] for a in d.sim.agents], obs.reshape(d.n, -1)).reshape(-1)

    @draws_human_frame
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._driver.fdi.reset()
        obs, info = self.env.reset(seed=seed, options=options)
        return self._finish(obs, info), info

    @draws_human_frame
    def step(self, action):
        d = self._driver
        rows = as_commands(action, self.action_space.shape).reshape(d.n, d.width)
        commands = d.split(rows)
        obs, reward, terminated, truncated, info = self.env.step(commands.reshape(-1))
        d.fdi.after_step()
        return self._finish(obs, info), reward, terminated, truncated, info
