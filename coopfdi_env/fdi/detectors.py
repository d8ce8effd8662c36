"""Layer-1 detector plugins: the interface the benchmark runs, and two implementations.

The layer-1 campaign (``coopfdi reproduce``, :func:`coopfdi_env.runner.layer1.layer1_run`) drives one
robot and hands every control step's measurements and commands to a *detector*. Anything that
follows this interface lands in the same tables as the paper's bank of Kalman filters
(``coopfdi reproduce --detector mypackage.mymodule:MyDetector``).

Interface
=========
Construction, by keyword, with what a robot's designer knows (never the plant, the fault, the
onset or the seed)::

    Detector(*, robot: RobotParams, dt_s: float, noise: NoiseParams, n_robots: int = 1)

Members:

=================================  ===========================================================
``name: str``                      a short label for the report's tables
``hypotheses: tuple[str] | None``  the columns of ``Decision.probabilities`` (None: it gives none)
``latches: bool``                  once a robot is detected *and* isolated, nothing the detector
                                   reports for it changes until ``reset()``; the campaign may
                                   then stop the run early (its record cannot change). False or
                                   absent: every run goes to its end.
``reset() -> None``                a new episode: forget everything
``update(y, u) -> Decision``       one control step, see below
``command_override(u)`` (optional) the commands to actually send, ``u`` (n, 2) normalised
                                   [u_right, u_left]: a probe (the virtual bumper) may reverse a
                                   wheel; used when the detector runs alone in a rollout
``probes: bool`` (optional)        True if ``command_override`` may change the commands; such a
                                   detector cannot share a rollout with others
=================================  ===========================================================

``update(y, u)``: ``y`` (n, 3) float, the measurements after the step, ``[phi_dot, w_right,
w_left]`` per robot in rad/s (phi_dot from successive compass readings); ``u`` (n, 2) float, the
wheel speeds commanded for that step, ``[u_right, u_left]`` in rad/s. It returns a
:class:`Decision`:

* ``detected``: n bools, a fault is detected on robot i;
* ``isolated``: n entries, None or one of the seven layer-1 fault names
  (:data:`coopfdi_env.sim.faults.ACTUATOR_FAULTS`: ``right_wheel_slip`` ... ``left_encoder_zero``);
  None means nothing is isolated (column H0 of the confusion matrix);
* ``probabilities``: (n, len(hypotheses)) or None;
* ``probe``: n probe states (``"idle"``, ``"running"``, ``"collision"``, ``"confirmed"``) or None.

The campaign scores the *first* step at which ``detected`` rises (a false alarm if before the
onset) and the first at which ``isolated`` is not None, and takes the *last* step's
``isolated`` as the final diagnosis. :func:`check_decision` is what it checks every step.

Implementations
===============
* :class:`BankDetector` (``"bank"``): the paper's layer 1, an adapter of
  :class:`~coopfdi_env.fdi.continuous.ContinuousDetector` (eight Kalman filters, probabilities,
  P_DT / P_IS decisions, optional probe).
* :class:`BankPosteriorDetector` (``"bank_posterior"``): the same bank with eq. 10 as printed
  (the posterior residual instead of the innovation).
* :class:`CusumDetector` (``"cusum"``): one Kalman filter on the nominal model and Page's
  CUSUM on the chi-square statistic of its whitened innovation; isolates crudely, by matching
  the innovations since the change point to each fault's steady-state signature.

:func:`resolve_detector` turns a built-in name or ``"package.module:Class"`` into a class; :func:`make_detector` builds one for an env's robot, dt and noise.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple, Protocol, runtime_checkable

import numpy as np

from coopfdi_env.sim.config import NoiseParams, RobotParams
from coopfdi_env.sim.faults import ACTUATOR_FAULTS

from .continuous import ContinuousDetector
from .kernels import cholesky3, inv3, inv_lower3, mm, product, sparsity, tr
from .models import HYPOTHESES, BankParams, build_models

__all__ = [
    "Detector",
    "Decision",
    "BankDetector",
    "BankPosteriorDetector",
    "CusumParams",
    "CusumDetector",
    "BUILTIN_DETECTORS",
    "resolve_detector",
    "make_detector",
    "detector_label",
    "check_decision",
]

_PROBE_STATES = ("idle", "running", "collision", "confirmed")
_FAULT_NAMES = frozenset(ACTUATOR_FAULTS)


class Decision(NamedTuple):
    """What a detector reports after one step (see the module docstring)."""

    detected: Sequence[bool]
    isolated: Sequence[str | None]
    probabilities: np.ndarray | None = None
    probe: Sequence[str] | None = None


@runtime_checkable
class Detector(Protocol):
    """The layer-1 detector plugin interface (the module docstring's table), as a type.

    A class that has these members is a detector; it need not inherit from this one.
    ``command_override(u)`` and ``probes`` are optional (a detector that probes has both), so
    they are not part of the protocol; the campaign looks them up with ``getattr``.
    ``isinstance(obj, Detector)`` checks that the members exist, not their signatures.
    """

    name: ClassVar[str] | str
    hypotheses: tuple[str, ...] | None
    latches: bool

    def reset(self) -> None:
        """A new episode: forget everything."""

    def update(self, y: np.ndarray, u: np.ndarray) -> Decision:
        """One control step: ``y`` (n, 3) measurements after it, ``u`` (n, 2) commands (rad/s)."""


def check_decision(decision: object, n_robots: int, who: str) -> Decision:
    """``decision`` if it follows the interface, else a ``TypeError``/``ValueError`` naming ``who``."""
    if not isinstance(decision, tuple) or len(decision) < 2:
        raise TypeError(
            f"{who}.update: expected a Decision (detected, isolated, probabilities, probe), "
            f"got {type(decision).__name__} {decision!r}"
        )
    if not isinstance(decision, Decision):
        decision = Decision(*decision)
    detected, isolated = decision.detected, decision.isolated
    if len(detected) != n_robots or len(isolated) != n_robots:
        raise ValueError(
            f"{who}.update: expected detected and isolated of length {n_robots}, "
            f"got {len(detected)} and {len(isolated)}"
        )
    for name in isolated:
        if name is not None and name not in _FAULT_NAMES:
            raise ValueError(
                f"{who}.update: isolated: expected None or one of {', '.join(ACTUATOR_FAULTS)}, got {name!r}"
            )
    if decision.probe is not None:
        for state in decision.probe:
            if state not in _PROBE_STATES:
                raise ValueError(f"{who}.update: probe: expected one of {', '.join(_PROBE_STATES)}, got {state!r}")
    return decision


def _check_context(robot: object, dt_s: object, noise: object, n_robots: object) -> None:
    if not isinstance(robot, RobotParams):
        raise TypeError(f"robot: expected a RobotParams, got {type(robot).__name__} {robot!r}")
    if not isinstance(noise, NoiseParams):
        raise TypeError(f"noise: expected a NoiseParams, got {type(noise).__name__} {noise!r}")
    if isinstance(dt_s, bool) or not isinstance(dt_s, numbers.Real) or not (math.isfinite(dt_s) and dt_s > 0):
        raise ValueError(f"dt_s: expected a finite control interval > 0 s, got {dt_s!r}")
    if isinstance(n_robots, bool) or not isinstance(n_robots, numbers.Integral) or n_robots < 1:
        raise ValueError(f"n_robots: expected an int >= 1, got {n_robots!r}")


# --------------------------------------------------------------------------------------------
# The paper's bank, as a plugin
# --------------------------------------------------------------------------------------------


class BankDetector:
    """The paper's layer 1 (eight Kalman filters, section 3) behind the plugin interface.

    An adapter of :class:`~coopfdi_env.fdi.continuous.ContinuousDetector`; ``params`` (a
    :class:`~coopfdi_env.fdi.models.BankParams`: P_DT, P_IS, detection steps, residual, ...),
    ``probe`` (``"off"``, ``"auto"``, ``"policy"``; with ``"policy"`` no request is ever made)
    and ``backend`` (``"numpy"``, ``"filterpy"``) are passed through. Its decisions latch after
    isolation (see ContinuousDetector), so ``latches`` is True.
    """

    name = "bank"
    hypotheses: tuple[str, ...] = HYPOTHESES
    latches = True

    def __init__(
        self,
        *,
        robot: RobotParams,
        dt_s: float,
        noise: NoiseParams,
        n_robots: int = 1,
        params: BankParams | None = None,
        probe: str = "off",
        backend: str = "numpy",
    ) -> None:
        _check_context(robot, dt_s, noise, n_robots)
        params = BankParams() if params is None else params
        if not isinstance(params, BankParams):
            raise TypeError(f"params: expected a BankParams or None, got {type(params).__name__} {params!r}")
        self.detector = ContinuousDetector(robot, dt_s, noise, params, int(n_robots), backend, probe)
        self.params = params
        self.n_robots = int(n_robots)
        self._unit_rad_s = robot.max_wheel_speed_rad_s

    @property
    def probes(self) -> bool:
        """True when the probe may reverse a wheel (probe mode ``"auto"`` or ``"policy"``)."""
        return self.detector.probe_mode != "off"

    def reset(self) -> None:
        self.detector.reset()

    def command_override(self, u: np.ndarray) -> np.ndarray:
        """``u`` (n, 2, normalised) with the probe's reversal; unchanged unless a probe runs."""
        return self.detector.command_override(u, self._unit_rad_s)

    def update(self, y: np.ndarray, u: np.ndarray) -> Decision:
        det = self.detector
        det.step(y, u)
        return Decision(det.detected, det.isolated, det.probabilities, det.probe)


class BankPosteriorDetector(BankDetector):
    """The bank with eq. 10 as printed: the posterior residual Y - C X weighed with S.

    The README's *Layer 1*: the default bank uses the innovation Y - C X^- (the standard
    multiple-model test); this one is the paper's literal reading, for the comparison table.
    ``params.residual`` is set to ``"posterior"``; everything else is BankDetector's.
    """

    name = "bank_posterior"

    def __init__(
        self,
        *,
        robot: RobotParams,
        dt_s: float,
        noise: NoiseParams,
        n_robots: int = 1,
        params: BankParams | None = None,
        probe: str = "off",
        backend: str = "numpy",
    ) -> None:
        params = BankParams() if params is None else params
        if not isinstance(params, BankParams):
            raise TypeError(f"params: expected a BankParams or None, got {type(params).__name__} {params!r}")
        super().__init__(
            robot=robot,
            dt_s=dt_s,
            noise=noise,
            n_robots=n_robots,
            params=dataclasses.replace(params, residual="posterior"),
            probe=probe,
            backend=backend,
        )


# --------------------------------------------------------------------------------------------
# A second, simple detector: CUSUM on the nominal filter's innovation
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CusumParams:
    """Parameters of :class:`CusumDetector` (the statistic is in units of chi-square(3))."""

    drift: float = 2.0
    """nu: each step adds ``D - 3 - nu`` to the CUSUM, D the squared whitened innovation (mean 3
    when healthy); the larger nu, the larger a change must be to accumulate."""
    threshold: float = 40.0
    """h: a fault is detected when the CUSUM exceeds this. With ``drift`` 2 a healthy robot's
    CUSUM drifts down by 2 per step (the false alarms and misses of drift 1-3 and h 25 or 40:
    docs/layer1.md)."""
    window_steps: int = 10
    """At most this many steps since the change point (the last step the CUSUM sat at 0) are used
    to isolate."""
    isolate_steps: int = 5
    """Isolate once the detection has this many steps since the change point behind it (at most
    ``window_steps``): a few more innovations make the signature match far less crude."""
    isolate: bool = True
    """False: detect only (``isolated`` stays None)."""
    q_rate_rad_s: float = 0.05
    """Process noise of the nominal filter (as BankParams.q_rate_rad_s)."""
    q_wheel_rad_s: float = 0.1
    """Process noise of the nominal filter (as BankParams.q_wheel_rad_s)."""

    def __post_init__(self) -> None:
        for name in ("drift", "threshold", "q_rate_rad_s", "q_wheel_rad_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
                raise TypeError(f"CusumParams.{name}: expected a finite real number, got {value!r}")
            if value <= 0:
                raise ValueError(f"CusumParams.{name}: expected a value > 0, got {value!r}")
        for name in ("window_steps", "isolate_steps"):
            w = getattr(self, name)
            if isinstance(w, bool) or not isinstance(w, numbers.Integral) or w < 1:
                raise ValueError(f"CusumParams.{name}: expected an int >= 1, got {w!r}")
        if self.isolate_steps > self.window_steps:
            raise ValueError(
                f"CusumParams.isolate_steps: expected at most window_steps = {self.window_steps}, "
                f"got {self.isolate_steps!r}"
            )
        if not isinstance(self.isolate, bool):
            raise TypeError(f"CusumParams.isolate: expected a bool, got {self.isolate!r}")


class CusumDetector:
    """Page's CUSUM on the nominal Kalman filter's innovation; crude isolation by signatures.

    **Filter.** The nominal model H0 of :mod:`coopfdi_env.fdi.models` (the same A, B, C, R as
    the bank's, Q from ``params``), one Kalman filter per robot; its gain and innovation
    covariance S follow a data-independent recursion, tabulated until it converges. Each step:
    the innovation ``r = y - C (A x + B u)``, whitened ``e = L^-1 r`` with ``S = L L'``, and
    ``D = |e|^2``, chi-square(3) while the robot is healthy.

    **Detection.** ``g = max(0, g + D - 3 - drift)``; detected when ``g > threshold``.

    **Isolation** (crude, ``isolate_steps`` after the change point, and not before detection): each fault j shifts the innovation by about its
    steady-state signature ``s_j(u) = (C_j (I - A_j)^-1 B_j - C_0 (I - A_0)^-1 B_0) u`` (the
    filter's prediction follows the commands, since the motor lag is short). The detector
    isolates the fault whose signatures best explain (in whitened least squares) the innovations
    since the change point, at most ``window_steps`` of them. Detection and isolation latch.
    """

    name = "cusum"
    hypotheses = None
    latches = True

    def __init__(
        self,
        *,
        robot: RobotParams,
        dt_s: float,
        noise: NoiseParams,
        n_robots: int = 1,
        params: CusumParams | None = None,
    ) -> None:
        _check_context(robot, dt_s, noise, n_robots)
        params = CusumParams() if params is None else params
        if not isinstance(params, CusumParams):
            raise TypeError(f"params: expected a CusumParams or None, got {type(params).__name__} {params!r}")
        self.params = params
        self.n_robots = n = int(n_robots)
        bank = BankParams(q_rate_rad_s=params.q_rate_rad_s, q_wheel_rad_s=params.q_wheel_rad_s)
        m = build_models(robot, float(dt_s), noise, bank)
        self._table(m)
        # steady-state output per unit command, Y_ss = C (I - A)^-1 B u, per hypothesis (8, 3, 2)
        gain = mm(m.C, mm(inv3(np.eye(3) - m.A), m.B))
        self._signature = gain[1:] - gain[0]  # (7, 3, 2), faults H1..H7
        self._v = np.zeros((8, n))  # the columns [x; u; y] of the robots
        self._window = params.window_steps
        self._r = np.zeros((n, self._window, 3))
        self._u = np.zeros((n, self._window, 2))
        self.reset()

    def _table(self, m) -> None:
        A, C, Q, R = m.A[0], m.C[0], m.Q[0], m.R[0]
        At, Ct = tr(A), tr(C)
        P = np.array(m.P0)
        K_t, S_t = [], []
        for _ in range(10_000):
            Pm = mm(mm(A, P), At) + Q  # P^- = A P A' + Q
            S = mm(mm(C, Pm), Ct) + R  # S = C P^- C' + R
            K = mm(mm(Pm, Ct), inv3(S))  # K = P^- C' S^-1
            IKC = np.eye(3) - mm(K, C)
            P_new = mm(mm(IKC, Pm), tr(IKC)) + mm(mm(K, R), tr(K))  # Joseph form
            P_new = 0.5 * (P_new + tr(P_new))
            K_t.append(K)
            S_t.append(S)
            done = np.abs(P_new - P).max() <= 1e-12 * max(1.0, np.abs(P).max())
            P = P_new
            if done:
                break
        self._K_t = np.stack(K_t)
        self._W_t = inv_lower3(cholesky3(np.stack(S_t)))  # whitening: D = |L^-1 r|^2, S = L L'
        # One step is linear in the column v = [x; u; y]: T_k v = [x_new; e] with
        #   x^- = A x + B u,  r = y - C x^-,  x_new = x^- + K r,  e = L^-1 r.
        B = m.B[0]
        K, W = self._K_t, self._W_t
        IKC = np.eye(3) - mm(K, C)
        T = np.zeros((len(K), 6, 8))
        T[:, :3, :3], T[:, :3, 3:5], T[:, :3, 5:] = mm(IKC, A), mm(IKC, B), K
        T[:, 3:, :3], T[:, 3:, 3:5], T[:, 3:, 5:] = -mm(mm(W, C), A), -mm(mm(W, C), B), W
        self._T = T
        self._T_columns, self._T_starts = sparsity(T)

    def reset(self) -> None:
        n = self.n_robots
        self._v[:3] = 0.0  # the states
        self._k = 0
        self._g = [0.0] * n
        self._since = [0] * n  # steps since the CUSUM last sat at 0
        self._detected = [False] * n
        self._isolated: list[str | None] = [None] * n

    @property
    def statistic(self) -> np.ndarray:
        """The CUSUM g per robot, (n,)."""
        return np.array(self._g)

    def update(self, y: np.ndarray, u: np.ndarray) -> Decision:
        y = np.asarray(y, dtype=float)
        u = np.asarray(u, dtype=float)
        n = self.n_robots
        if y.shape != (n, 3) or u.shape != (n, 2):
            raise ValueError(
                f"expected y (n, 3) = [phi_dot, w_right, w_left] and u (n, 2) with n = {n}, got {y.shape} and {u.shape}"
            )
        k = self._k if self._k < len(self._T) else len(self._T) - 1
        v = self._v
        v[3:5] = u.T
        v[5:] = y.T
        out = product(self._T[k], v, self._T_columns, self._T_starts)  # [x_new; e]: the update, the whitened innovation
        v[:3] = out[:3]
        e = out[3:].T  # (n, 3); D = |e|^2, chi-square(3) when healthy
        slot = self._k % self._window
        self._k += 1
        self._r[:, slot] = e  # the whitened innovations and the commands, for isolation
        self._u[:, slot] = u
        prm = self.params
        D = (e * e).sum(axis=1).tolist()
        for i in range(n):
            g = self._g[i] + D[i] - 3.0 - prm.drift
            g = self._g[i] = g if g > 0.0 else 0.0
            if self._detected[i]:
                self._since[i] += 1  # latched: the change point stays where it was
            else:
                self._since[i] = self._since[i] + 1 if g > 0.0 else 0
                self._detected[i] = g > prm.threshold
            if (
                self._detected[i]
                and prm.isolate
                and self._isolated[i] is None
                and min(self._since[i], self._window) >= min(prm.isolate_steps, self._k)
            ):
                self._isolated[i] = self._classify(i, self._W_t[k])
        return Decision(tuple(self._detected), tuple(self._isolated))

    def _classify(self, i: int, W: np.ndarray) -> str:
        m = int(min(self._since[i], self._window, self._k))
        slots = [(self._k - 1 - s) % self._window for s in range(m)]
        e = self._r[i, slots]  # (m, 3) whitened innovations
        u = self._u[i, slots]  # (m, 2)
        shift = mm(self._signature[:, None], u[None, :, :, None])[..., 0]  # s_j(u) per step (7, m, 3)
        pred = mm(W, shift[..., None])[..., 0]  # whitened (7, m, 3)
        cost = ((e[None] - pred) ** 2).sum(axis=(1, 2))
        return ACTUATOR_FAULTS[int(np.argmin(cost))]


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------

BUILTIN_DETECTORS: dict[str, type] = {
    "bank": BankDetector,
    "bank_posterior": BankPosteriorDetector,
    "cusum": CusumDetector,
}


def resolve_detector(spec: str) -> type:
    """``"bank"``, ``"cusum"`` or ``"package.module:Class"`` -> the class (a ``ValueError`` if not)."""
    if not isinstance(spec, str) or not spec:
        raise ValueError(
            f"detector: expected {' or '.join(repr(k) for k in BUILTIN_DETECTORS)} or 'module:Class', got {spec!r}"
        )
    if spec in BUILTIN_DETECTORS:
        return BUILTIN_DETECTORS[spec]
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name or not attr:
        raise ValueError(
            f"detector: expected {' or '.join(repr(k) for k in BUILTIN_DETECTORS)} or 'module:Class', got {spec!r}"
        )
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise ValueError(f"detector {spec!r}: cannot import module {module_name!r} ({err})") from None
    obj: Any = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"detector {spec!r}: module {module_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    missing = [m for m in ("reset", "update") if not callable(getattr(obj, m, None))]
    if not isinstance(obj, type) or missing:
        raise ValueError(
            f"detector {spec!r}: expected a class with reset() and update(y, u) methods, "
            f"got {obj!r}" + (f" (missing {', '.join(missing)})" if missing else "")
        )
    return obj


def detector_label(spec: str) -> str:
    """The name a detector goes by in the tables: its ``name`` attribute, else the spec."""
    cls = resolve_detector(spec)
    name = getattr(cls, "name", None)
    return name if isinstance(name, str) and name else spec


def make_detector(
    spec: str | type, *, robot: RobotParams, dt_s: float, noise: NoiseParams, n_robots: int = 1, **options: Any
) -> Any:
    """An instance of the detector ``spec`` (a name, ``module:Class`` or a class) for this robot.

    ``options`` go to the constructor as they are (``params=...`` for the built-in ones).
    """
    cls = resolve_detector(spec) if isinstance(spec, str) else spec
    return cls(robot=robot, dt_s=dt_s, noise=noise, n_robots=n_robots, **options)
