"""``ContinuousFDI``: layer 1 of the paper (section 3) as a wrapper of any coopfdi env.

Description
===========
Runs a :class:`~coopfdi_env.fdi.continuous.ContinuousDetector` (a bank of 8 Kalman filters per
robot on Y = [phi_dot, w_right, w_left], hypothesis probabilities, the paper's detection and
isolation rules, and the virtual-bumper probe) on the robots' own readings and the commands they
actually sent. Every step, for every live agent::

    info[agent]["fdi"]["continuous"] = {
        "probabilities": [8 floats, H0..H7],   # nominal, right_wheel_slip, left_wheel_slip,
                                               # right_wheel_stuck, left_wheel_stuck,
                                               # both_wheels_stuck, right_encoder_zero, left_encoder_zero
        "detected": bool, "isolated": name or None,
        "probe": "idle" | "running" | "collision" | "confirmed", "virtual_bumper": bool,
        "rate_channel": "used" | "dropped", "withdrawn": name or None,
        "withdrawn_reason": None | "compass_faulty"}

**Layers that inform each other** (beyond the paper): in a stack that also runs
``CooperativeFDI`` (either order), once layer 2 marks a robot's compass faulty, that robot's
layer 1 drops its rate channel phi_dot (which is the compass's difference between steps: a stuck
compass reads no turn, which the bank takes for a slip), withdraws a standing isolation
(``withdrawn``, ``withdrawn_reason``) and starts its decisions again
(:meth:`~coopfdi_env.fdi.continuous.ContinuousDetector.drop_rate`). Layer 1 reads layer 2's
statuses as the last step left them, before the step's commands. ``trust_layer2=False`` keeps
the layers apart.

Arguments
=========
| argument | meaning |
|---|---|
| ``env`` | ``coopfdi_env.parallel_env(...)`` (or a wrapper of it), or a ``coopfdi_env/*`` gym env |
| ``probe`` | ``"off"`` (the paper's simulations), ``"auto"`` (the virtual bumper of section 3.4), ``"policy"`` (the agent asks for the probe) |
| ``observe`` | append the 8 probabilities and the probe state (one-hot of the 4 states) to each robot's observation |
| ``backend`` | ``"numpy"`` (batched, fast) or ``"filterpy"`` (the reference: 8 ``KalmanFilter`` per robot) |
| ``residual`` | ``"innovation"`` (default) or ``"posterior"`` (eq. 10 as printed) |
| ``params`` | a ``BankParams`` (P_DT, P_IS, detection steps, floor, probe window, ...) |
| ``trust_layer2`` | with ``CooperativeFDI`` in the stack, a compass it finds faulty stops feeding phi_dot (default True; above) |

Action space
============
Unchanged, except with ``probe="policy"``: each robot's action becomes ``Box(-1, 1, (3,))``,
``[right, left, probe]``; a probe component > 0 asks for the wheel-reversal probe this step
(ignored while a probe runs or after isolation). The gym envs take the robots' triples
concatenated.

Observation space
=================
Unchanged, or with ``observe=True`` each robot's observation is followed by 12 entries in [0, 1]:
P(H0)..P(H7), then the probe state one-hot (idle, running, collision, confirmed).

Rendering
=========
With the env's ``render_mode`` set, each robot's panel in the frame shows this layer as
``layer 1``: the isolated fault (green when it is the robot's active fault, red when not, grey
when none), an ``alarm`` chip while detected and not isolated, the probe state, and P(H0)..P(H7)
as bars labelled H0..H7 (the legend names them), the isolated one outlined.

Version history
===============
* v0: initial release; the rate channel's keys and ``trust_layer2`` added to the info and the
  arguments (the observation is unchanged).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import gymnasium
import numpy as np

from coopfdi_env.fdi.continuous import PROBE_MODES, PROBE_STATES, ContinuousDetector
from coopfdi_env.fdi.models import HYPOTHESES, BankParams
from coopfdi_env.sim.scene import DiagnosisView, OverlayView

from .base import GymFDIWrapper, Layer, ParallelFDIWrapper

N_FEATURES = 8 + len(PROBE_STATES)
_BAR_LABELS = tuple(f"H{k}" for k in range(len(HYPOTHESES)))
_LEGEND = tuple(f"H{k} {name}" for k, name in enumerate(HYPOTHESES))
_PROBE_TONES = {"idle": "neutral", "running": "warn", "collision": "info", "confirmed": "bad"}


class ContinuousLayer(Layer):
    """The adapter between a ContinuousDetector and the env wrappers."""

    key = "continuous"

    def __init__(
        self,
        probe: str = "off",
        backend: str = "numpy",
        residual: str | None = None,
        params: BankParams | None = None,
        trust_layer2: bool = True,
    ):
        if params is None:
            params = BankParams()
        if not isinstance(params, BankParams):
            raise TypeError(f"params: expected a BankParams, got {type(params).__name__}")
        if residual is not None:
            params = dataclasses.replace(params, residual=residual)  # validated by BankParams
        if not isinstance(probe, str) or probe not in PROBE_MODES:
            raise ValueError(f"probe: expected one of {', '.join(PROBE_MODES)}, got {probe!r}")
        _check_bool("trust_layer2", trust_layer2)
        self.probe, self.backend, self.params, self.trust_layer2 = probe, backend, params, trust_layer2
        self.action_extra = 1 if probe == "policy" else 0
        self._request: np.ndarray | None = None
        # layer 2's faulty compasses, once linked (FDILayers.link)
        self.compass_faulty: Callable[[], np.ndarray] | None = None

    def bind(self, sim) -> None:
        self.detector = ContinuousDetector(sim.robot, sim.dt_s, sim.noise, self.params, sim.n, self.backend, self.probe)
        self._unit_rad_s = sim.robot.max_wheel_speed_rad_s
        self._eye = np.eye(len(PROBE_STATES), dtype=np.float32)
        self._state_index = {s: k for k, s in enumerate(PROBE_STATES)}
        self._y = np.empty((sim.n, 3))

    def feature_bounds(self):
        return np.zeros(N_FEATURES, np.float32), np.ones(N_FEATURES, np.float32)

    def reset(self) -> None:
        self.detector.reset()
        self._request = None

    def before_step(self, commands, extra):
        if self.compass_faulty is not None:  # layer 2's statuses as the last step left them
            faulty = self.compass_faulty()
            if faulty.any():
                self.detector.drop_rate(faulty)
        self._request = None if extra is None else extra[:, 0] > 0.0
        return self.detector.command_override(commands, self._unit_rad_s)  # normalised commands

    def after_step(self, sim) -> None:
        m = sim.last
        y = self._y  # the bank's measurement rows [rate, right encoder, left encoder]
        y[:, 0] = m.rate_rad_s
        y[:, 1:] = m.encoders_rad_s
        self.detector.step(y, sim.commands_rad_s, self._request)

    def report(self, i: int) -> dict:
        return self.detector.report(i)

    def features(self) -> np.ndarray:
        probe = self._eye[[self._state_index[s] for s in self.detector.probe]]
        return np.concatenate([self.detector.probabilities.astype(np.float32), probe], axis=1)

    def overlay(self) -> OverlayView:
        """Per robot: the isolated fault, an alarm chip while detected, the probe state, P(H0)..P(H7)."""
        views = []
        for i in range(self.detector.n_robots):
            r = self.detector.report(i)
            chips = [(f"probe: {r['probe']}", _PROBE_TONES[r["probe"]])]
            if r["detected"] and r["isolated"] is None:
                chips.insert(0, ("alarm", "warn"))
            isolated = r["isolated"]
            views.append(
                DiagnosisView(
                    verdict=isolated,
                    chips=tuple(chips),
                    bars=tuple(min(1.0, max(0.0, p)) for p in r["probabilities"]),
                    bar_labels=_BAR_LABELS,
                    highlight=None if isolated is None else HYPOTHESES.index(isolated),
                )
            )
        return OverlayView("layer 1", tuple(views), legend=_LEGEND)


class GymContinuousFDI(GymFDIWrapper):
    """ContinuousFDI on a coopfdi gym env (a ``gymnasium.Wrapper``); see the module docstring."""

    def __init__(
        self,
        env,
        probe: str = "off",
        observe: bool = False,
        backend: str = "numpy",
        residual: str = "innovation",
        params: BankParams | None = None,
        trust_layer2: bool = True,
    ):
        gymnasium.utils.RecordConstructorArgs.__init__(
            self,
            probe=probe,
            observe=observe,
            backend=backend,
            residual=residual,
            params=params,
            trust_layer2=trust_layer2,
        )
        _check_observe(observe)
        super().__init__(env, ContinuousLayer(probe, backend, residual, params, trust_layer2), observe)


class ParallelContinuousFDI(ParallelFDIWrapper):
    """ContinuousFDI on the PettingZoo parallel env (a ``BaseParallelWrapper``); see the module docstring."""

    def __init__(
        self,
        env,
        probe: str = "off",
        observe: bool = False,
        backend: str = "numpy",
        residual: str = "innovation",
        params: BankParams | None = None,
        trust_layer2: bool = True,
    ):
        _check_observe(observe)
        super().__init__(env, ContinuousLayer(probe, backend, residual, params, trust_layer2), observe)


def _check_bool(name: str, value) -> None:
    if not isinstance(value, bool):
        raise TypeError(f"{name}: expected a bool, got {value!r}")


def _check_observe(observe) -> None:
    _check_bool("observe", observe)


def ContinuousFDI(
    env,
    probe: str = "off",
    observe: bool = False,
    backend: str = "numpy",
    residual: str = "innovation",
    params: BankParams | None = None,
    trust_layer2: bool = True,
):
    """Wrap ``env`` with the continuous FDI layer (see the module docstring for the manual).

    Returns a :class:`ParallelContinuousFDI` (a PettingZoo ``BaseParallelWrapper``) for a
    parallel env and a :class:`GymContinuousFDI` (a ``gymnasium.Wrapper``) for a gym env; the
    layer inside is the same class either way.
    """
    cls = ParallelContinuousFDI if hasattr(env, "possible_agents") else GymContinuousFDI
    return cls(
        env, probe=probe, observe=observe, backend=backend, residual=residual, params=params, trust_layer2=trust_layer2
    )
