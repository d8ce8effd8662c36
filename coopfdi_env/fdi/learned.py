"""A learned layer-1 detector: windowed residual features, any fitted classifier, a decision rule.

The plain logic of the data-driven baseline of docs/learned_detector.md, with nothing above the FDI
layer (no dataset, no scikit-learn import: the classifier is any fitted object with
``predict_proba``; :mod:`coopfdi_env.runner.learned` trains one on the dataset's train split).

* :func:`step_signals`: each robot's per-step signals from what every layer-1 detector is fed,
  ``y`` = [phi_dot, w_right, w_left] and ``u`` = the commanded wheel speeds (rad/s): the raw
  readings and commands, the wheels' residuals (encoder minus command), and the turn rate against
  the turn the encoders and the commands imply (``r (w_r - w_l) / axle``). Inputs are rounded to
  float32 first (the dataset stores float32), so that the campaign's float64 readings and the
  dataset's rows give the same features.
* :func:`window_features`: per signal over the last ``W`` steps, the last value, the mean and the
  standard deviation, summed in a fixed order (the same bytes whatever the memory layout). Before
  ``W`` steps have passed the window is padded with the first step's signals.
* :func:`episode_features`: the features of every step of padded episodes at once (training,
  offline prediction); :class:`FeatureWindow`: the same, one step at a time (online).
* :class:`DecisionRule`: per-step class probabilities to ``detected`` / ``isolated``: detected
  (latched) once P(healthy) < ``threshold`` for ``k`` consecutive steps; isolated: the fault class
  with the largest summed probability over the steps since the first of those ``k`` (``"track"``:
  updated every step after the detection, the last word counts) or over those ``k`` steps only
  (``"latch"``: fixed at the detection).
* :class:`LearnedDetector`: all three as a :class:`~coopfdi_env.fdi.detectors.Detector` (the
  layer-1 plugin interface), so a trained model also runs live in ``layer1_rollouts``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from coopfdi_env.sim.config import RobotParams
from coopfdi_env.sim.faults import ACTUATOR_FAULTS

from .detectors import Decision, _check_context

__all__ = [
    "SIGNALS",
    "feature_names",
    "step_signals",
    "window_features",
    "episode_features",
    "FeatureWindow",
    "RuleParams",
    "DecisionRule",
    "apply_rule",
    "LearnedDetector",
]

SIGNALS = (
    "cmd_right",
    "cmd_left",
    "enc_right",
    "enc_left",
    "rate",
    "res_right",  # enc_right - cmd_right
    "res_left",  # enc_left - cmd_left
    "rate_vs_enc",  # rate - r (enc_right - enc_left) / axle
    "rate_vs_cmd",  # rate - r (cmd_right - cmd_left) / axle
)
_STATS = ("last", "mean", "std")


def feature_names() -> list[str]:
    """The names of the columns of :func:`window_features`, in order."""
    return [f"{s}_{stat}" for stat in _STATS for s in SIGNALS]


def step_signals(y: np.ndarray, u: np.ndarray, robot: RobotParams) -> np.ndarray:
    """``(..., len(SIGNALS))`` float64 signals of readings ``y`` (..., 3) = [phi_dot, w_right, w_left]
    and commands ``u`` (..., 2) = [right, left] (rad/s), rounded to float32 first."""
    y = np.asarray(y, dtype=np.float32).astype(np.float64)
    u = np.asarray(u, dtype=np.float32).astype(np.float64)
    rate, er, el = y[..., 0], y[..., 1], y[..., 2]
    cr, cl = u[..., 0], u[..., 1]
    k = robot.wheel_radius_m / robot.axle_length_m
    return np.stack([cr, cl, er, el, rate, er - cr, el - cl, rate - k * (er - el), rate - k * (cr - cl)], axis=-1)


def window_features(window: np.ndarray) -> np.ndarray:
    """``(..., 3 * S)`` features of ``window`` (..., W, S), the signals of the last W steps, oldest
    first: the last value, the mean and the standard deviation of each signal, summed one step at a
    time in order (so the bytes do not depend on the array's layout)."""
    window = np.asarray(window, dtype=np.float64)
    W = window.shape[-2]
    total = window[..., 0, :].copy()
    for j in range(1, W):
        total = total + window[..., j, :]
    mean = total / W
    sq = (window[..., 0, :] - mean) ** 2
    for j in range(1, W):
        sq = sq + (window[..., j, :] - mean) ** 2
    return np.concatenate([window[..., W - 1, :], mean, np.sqrt(sq / W)], axis=-1)


def episode_features(y: np.ndarray, u: np.ndarray, robot: RobotParams, window: int) -> np.ndarray:
    """Features of every step of runs given as padded arrays ``y`` (runs, K, 3) and ``u`` (runs, K, 2),
    step 1 first: (runs, K, 3 * S), row k the features :class:`FeatureWindow` gives after step k + 1
    (the padding after a run's end changes none of its own rows)."""
    sig = step_signals(y, u, robot)  # (R, K, S)
    R, K, S = sig.shape
    padded = np.concatenate([np.repeat(sig[:, :1], window - 1, axis=1), sig], axis=1)  # (R, K + W - 1, S)
    out = np.empty((R, K, 3 * S))
    for start in range(0, K, 256):  # blocks of steps: the window arrays stay small
        stop = min(K, start + 256)
        idx = np.arange(start, stop)[:, None] + np.arange(window)[None, :]  # (steps, W)
        out[:, start:stop] = window_features(padded[:, idx])  # (R, steps, W, S) -> (R, steps, 3S)
    return out


class FeatureWindow:
    """The features of :func:`episode_features`, one step at a time, for ``n`` robots."""

    def __init__(self, robot: RobotParams, window: int, n: int):
        self.robot, self.window, self.n = robot, int(window), int(n)
        self.reset()

    def reset(self) -> None:
        self._buf: np.ndarray | None = None

    def update(self, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The (n, 3 * S) features after this step's readings ``y`` (n, 3) and commands ``u`` (n, 2)."""
        sig = step_signals(y, u, self.robot)
        if self._buf is None:
            self._buf = np.repeat(sig[:, None, :], self.window, axis=1)
        else:
            self._buf = np.concatenate([self._buf[:, 1:], sig[:, None, :]], axis=1)
        return window_features(self._buf)


@dataclass(frozen=True)
class RuleParams:
    """The decision rule of :class:`DecisionRule` (chosen on the val split, docs/learned_detector.md)."""

    threshold: float = 0.2
    """Detect when P(healthy) < threshold ..."""
    k: int = 3
    """... for this many consecutive steps."""
    isolation: str = "track"
    """``"track"``: the fault with the largest probability summed since the first of those k steps,
    updated every step; ``"latch"``: summed over those k steps, fixed at the detection."""

    def __post_init__(self) -> None:
        if not (0.0 < float(self.threshold) <= 1.0):
            raise ValueError(f"RuleParams.threshold: expected a probability in (0, 1], got {self.threshold!r}")
        if isinstance(self.k, bool) or not isinstance(self.k, int) or self.k < 1:
            raise ValueError(f"RuleParams.k: expected an int >= 1, got {self.k!r}")
        if self.isolation not in ("track", "latch"):
            raise ValueError(f"RuleParams.isolation: expected 'track' or 'latch', got {self.isolation!r}")


class DecisionRule:
    """Per-step class probabilities (n, C), column 0 healthy and column c fault class c - 1, to
    (detected (n,) bool, isolated (n,) int: the fault class index, -1 none); see the module docstring."""

    def __init__(self, params: RuleParams, n: int, n_classes: int):
        self.params, self.n, self.C = params, int(n), int(n_classes)
        self.reset()

    def reset(self) -> None:
        n, C = self.n, self.C
        self.run = np.zeros(n, dtype=np.int64)  # consecutive steps with P(healthy) < threshold
        self.recent = np.zeros((self.params.k, n, C - 1))  # the last k steps' fault probabilities
        self.step = 0
        self.detected = np.zeros(n, dtype=bool)
        self.total = np.zeros((n, C - 1))  # summed since the first of the k steps (track)
        self.isolated = np.full(n, -1, dtype=np.int64)

    def update(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = np.asarray(p, dtype=np.float64)
        k = self.params.k
        low = p[:, 0] < self.params.threshold
        self.run = np.where(low, self.run + 1, 0)
        self.recent[self.step % k] = p[:, 1:]
        self.step += 1
        new = ~self.detected & (self.run >= k)
        if new.any():
            window = self.recent[0].copy()
            for j in range(1, k):
                window = window + self.recent[j]
            self.total[new] = window[new]
            self.isolated[new] = np.argmax(window[new], axis=1)
            self.detected |= new
        if self.params.isolation == "track":
            old = self.detected & ~new
            if old.any():
                self.total[old] = self.total[old] + p[old, 1:]
                self.isolated[old] = np.argmax(self.total[old], axis=1)
        return self.detected.copy(), self.isolated.copy()


def apply_rule(params: RuleParams, proba: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:class:`DecisionRule` over padded runs' probabilities (runs, K, C): (detected (runs, K),
    isolated (runs, K)), step by step."""
    R, K, C = proba.shape
    rule = DecisionRule(params, R, C)
    det = np.empty((R, K), dtype=bool)
    iso = np.empty((R, K), dtype=np.int64)
    for j in range(K):
        det[:, j], iso[:, j] = rule.update(proba[:, j])
    return det, iso


class LearnedDetector:
    """A trained classifier and its decision rule as a layer-1 detector (the plugin interface of
    :mod:`coopfdi_env.fdi.detectors`): ``model`` a fitted object with ``predict_proba`` over
    :func:`window_features` of ``window`` steps, whose classes are ``classes`` (``"none"`` first, then
    fault names, a subset of the actuator faults in any order); ``rule`` the :class:`RuleParams`.
    Its rows do not depend on each other (one detector may watch a batch of runs). Detection latches;
    with ``rule.isolation == "track"`` the isolation may change after it (``latches`` False)."""

    name = "learned"
    hypotheses = None

    def __init__(
        self,
        *,
        robot: RobotParams,
        dt_s: float,
        noise: Any,
        n_robots: int = 1,
        model: Any,
        classes: Sequence[str],
        window: int,
        rule: RuleParams,
    ) -> None:
        _check_context(robot, dt_s, noise, n_robots)
        classes = tuple(classes)
        if not classes or classes[0] != "none" or any(c not in ACTUATOR_FAULTS for c in classes[1:]):
            raise ValueError(f"classes: expected 'none' then actuator fault names, got {list(classes)}")
        if not callable(getattr(model, "predict_proba", None)):
            raise TypeError(f"model: expected a fitted classifier with predict_proba, got {type(model).__name__}")
        self.model, self.classes, self.rule_params = model, classes, rule
        self.n_robots = int(n_robots)
        self.latches = rule.isolation == "latch"
        self._features = FeatureWindow(robot, window, self.n_robots)
        self._rule = DecisionRule(rule, self.n_robots, len(classes))

    def reset(self) -> None:
        self._features.reset()
        self._rule.reset()

    def update(self, y: np.ndarray, u: np.ndarray) -> Decision:
        p = self.model.predict_proba(self._features.update(y, u))
        detected, isolated = self._rule.update(p)
        names = [None if c < 0 else self.classes[c + 1] for c in isolated.tolist()]
        return Decision(detected.tolist(), names, p)
