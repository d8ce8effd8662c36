"""The eight operating-mode models of the continuous FDI layer (paper section 3.1, eqs. 1, 11, 12).

Each hypothesis H_i has a linear discrete-time model (eq. 1)::

    X_{k+1} = A_i X_k + B_i U_k + w_k,     w_k ~ N(0, Q_i)
    Y_{k+1} = C_i X_{k+1} + v_k,           v_k ~ N(0, R_i)

with state and measurement X = Y = [phi_dot, w1, w2] (eq. 11; w1 is the right wheel) and input
U = [u1, u2], the wheel speeds (rad/s) commanded for the step. The wheels follow a first-order motor
lag, a = exp(-dt / motor_time_constant_s)::

    w1' = a w1 + (1 - a) u1          w2' = a w2 + (1 - a) u2       (a stuck wheel: w' = 0)
    phi_dot' = (lambda r w1' - mu r w2') / (2 b)                     (eq. 12)

so the phi_dot row of A and B is the (lambda, mu)-weighted difference of the wheel rows. That is
exactly what the kinematic reference plant simulates, so on that plant the nominal filter is exact.

=====  ======================  ======  ====  ==========================================
index  name                    lambda  mu    what differs from H0
=====  ======================  ======  ====  ==========================================
H0     ``nominal``             1       1
H1     ``right_wheel_slip``    0.4     1     the right wheel turns, transmits 40 %
H2     ``left_wheel_slip``     1       0.4
H3     ``right_wheel_stuck``   0       1     right wheel rows of A and B zero (w1' = 0)
H4     ``left_wheel_stuck``    1       0
H5     ``both_wheels_stuck``   0       0     both wheel rows zero
H6     ``right_encoder_zero``  1       1     row 1 of C zero (the right encoder reads 0)
H7     ``left_encoder_zero``   1       1     row 2 of C zero
=====  ======================  ======  ====  ==========================================

A slipping wheel still turns, so its encoder reads its speed; only its share of phi_dot is scaled.
R = diag(layer1_sigmas(dt))**2 for every model: for an encoder fault the zero row of C keeps its R
entry, so S stays invertible.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from coopfdi_env._checks import integer, real
from coopfdi_env.sim.config import NoiseParams, RobotParams
from coopfdi_env.sim.faults import ACTUATOR_FAULTS

__all__ = [
    "HYPOTHESES",
    "N_HYPOTHESES",
    "RESIDUALS",
    "INITIAL_PRIORS",
    "BankParams",
    "ModelSet",
    "lambda_mu",
    "build_models",
]

# H0..H7 in the paper's order (eq. 12): the nominal model, then the seven layer-1 faults
HYPOTHESES: tuple[str, ...] = ("nominal",) + ACTUATOR_FAULTS
N_HYPOTHESES = len(HYPOTHESES)

RESIDUALS: tuple[str, ...] = ("innovation", "posterior")
INITIAL_PRIORS: tuple[str, ...] = ("nominal", "uniform")

# (right stuck, left stuck) per hypothesis, and which encoder reads zero (C row index or None).
_STUCK = ((False, False), (False, False), (False, False), (True, False), (False, True), (True, True),
          (False, False), (False, False))  # fmt: skip
_ZERO_ROW = (None, None, None, None, None, None, 1, 2)


def _real(obj: object, name: str) -> float:
    return real(getattr(obj, name), f"BankParams.{name}")


def _integer(obj: object, name: str, minimum: int) -> int:
    return integer(getattr(obj, name), f"BankParams.{name}", minimum)


@dataclass(frozen=True)
class BankParams:
    """Parameters of the Kalman bank and of the layer-1 decisions (section 3.2, 3.4).

    Probabilities are plain numbers in (0, 1); rates in rad/s; steps count filter updates.

    * ``p_detect`` (P_DT): a fault is detected when P(H0) < P_DT for ``detect_steps`` consecutive
      steps (paper: 0.01 for 3 steps).
    * ``p_isolate`` (P_IS): after detection, fault i is isolated when P(H_i) > P_IS (paper: 0.99).
    * ``prob_floor``: every probability is kept >= this after each update (paper: 1e-4), so that
      no hypothesis is locked out (eq. 6 can never revive a zero). It must lie below P_DT (else
      P(H0) could never fall below P_DT) and leave room for P_IS (1 - 7 floor > P_IS).
    * ``residual``: ``"innovation"`` (Y - C X^-, the standard multiple-model test of Maybeck and
      Hanlon, the paper's ref. 10; default) or ``"posterior"`` (Y - C X, eq. 10 as printed), both
      weighed with the innovation covariance S of eq. 5.
    * ``slip_factor``: the lambda (or mu) of a slipping wheel (paper: 0.4, chosen empirically to
      ignore the small slip real wheels always have).
    * ``q_rate_rad_s``, ``q_wheel_rad_s``: standard deviations of the process noise w_k on
      phi_dot and on each wheel speed, per step. The reference plant has no process noise, so Q
      only states how far a real robot may stray from the kinematic model in one step. Defaults:
      0.05 rad/s (about 1.3 % of the default robot's 3.75 rad/s turn-rate limit) and 0.1 rad/s (1 %
      of its 10 rad/s wheel limit), ten times below the measurement noise of ``paper_layer1``.
      With Q << R every filter leans on its model: a wrong model cannot chase the data, which is
      what keeps the hypotheses apart; the Q entries still cover small slip and motor-lag
      mismatch on the physics plant. Both must be > 0.
    * ``p0_rate_rad_s``, ``p0_wheel_rad_s``: standard deviations of the initial state estimate
      (state zero at reset). Defaults near the robot's limits: the first update takes the data.
    * ``probe_steps``: length of the wheel-reversal probe window of the virtual bumper (15 steps,
      1.5 s at dt = 0.1 s).
    * ``probe_min_speed_rad_s``: the slowest a probe turns a wheel. For the whole window the probed
      wheel is held at the opposite of its last command before the probe, and at least this fast
      (default 2 rad/s, twice the encoder noise of ``paper_layer1``, and the slowest command of
      the virtual-bumper campaign, so its figures are those of a plain sign flip). The controller
      has no say in it meanwhile: commanding the wheel backwards (which a sign flip would turn
      forwards again) or stopping it would keep a robot that pushes a wall pushing, and the
      collision would be "confirmed" as a fault. With 0, a wheel never commanded before the probe
      stays still through it.
    * ``p_recover``: during a probe, P(H0) > ``p_recover`` means the fault-like behaviour went away
      when the wheel was reversed: a collision (virtual bumper), not a fault. Default 0.9. From
      the floor, that takes ~11 nats of evidence for H0 over the leading fault: a freed robot
      gathers them in a few steps, while under a real fault the chance is of order e^-11 per step
      of the window (the levels measured against each other: docs/layer1.md).
    * ``measurement_clip``: measurements and commands are clipped to +-this before use. It is far
      above any physical value and only keeps the arithmetic finite for absurd inputs.
    * ``initial_prior``: the hypothesis probabilities a :class:`ContinuousDetector` starts from
      at reset. ``"nominal"`` (default): P(H0) = 1 - 7 floor and every fault on the floor; the
      robots start healthy, in the state the floor settles to after a healthy stretch, and a
      false alarm needs ~14 nats of evidence against the truth, as in steady state.
      ``"uniform"``: 1/8 each (what ``KalmanBank.reset`` does by itself). P(H0) then starts at
      1/8, and a few weak first measurements of slow wheels can push it under P_DT for three
      steps: a false alarm at start-up, which ``"nominal"`` avoids. The price: a fault present
      from t = 0 is detected a little later (both measured: docs/layer1.md).
    """

    p_detect: float = 0.01
    detect_steps: int = 3
    p_isolate: float = 0.99
    prob_floor: float = 1e-4
    residual: str = "innovation"
    slip_factor: float = 0.4
    q_rate_rad_s: float = 0.05
    q_wheel_rad_s: float = 0.1
    p0_rate_rad_s: float = 4.0
    p0_wheel_rad_s: float = 10.0
    probe_steps: int = 15
    probe_min_speed_rad_s: float = 2.0
    p_recover: float = 0.9
    measurement_clip: float = 1e9
    initial_prior: str = "nominal"

    def __post_init__(self) -> None:
        for name in (
            "p_detect", "p_isolate", "prob_floor", "slip_factor", "q_rate_rad_s", "q_wheel_rad_s",
            "p0_rate_rad_s", "p0_wheel_rad_s", "p_recover", "measurement_clip", "probe_min_speed_rad_s",
        ):  # fmt: skip
            object.__setattr__(self, name, _real(self, name))
        for name, minimum in (("detect_steps", 1), ("probe_steps", 1)):
            object.__setattr__(self, name, _integer(self, name, minimum))
        if not isinstance(self.residual, str):
            raise TypeError(
                f"BankParams.residual: expected a str, got {type(self.residual).__name__} {self.residual!r}"
            )
        if self.residual not in RESIDUALS:
            raise ValueError(f"BankParams.residual: expected one of {', '.join(RESIDUALS)}, got {self.residual!r}")
        if not isinstance(self.initial_prior, str):
            raise TypeError(
                f"BankParams.initial_prior: expected a str, got {type(self.initial_prior).__name__} {self.initial_prior!r}"
            )
        if self.initial_prior not in INITIAL_PRIORS:
            raise ValueError(
                f"BankParams.initial_prior: expected one of {', '.join(INITIAL_PRIORS)}, got {self.initial_prior!r}"
            )
        if not 0.0 < self.p_detect < 1.0:
            raise ValueError(f"BankParams.p_detect: expected p_detect in (0, 1), got {self.p_detect!r}")
        if not self.p_detect < self.p_isolate < 1.0:
            raise ValueError(
                f"BankParams.p_isolate: expected p_isolate in (p_detect, 1) = ({self.p_detect!r}, 1), "
                f"got {self.p_isolate!r}"
            )
        if not 0.0 < self.prob_floor < 1.0 / N_HYPOTHESES:
            raise ValueError(f"BankParams.prob_floor: expected prob_floor in (0, 1/8), got {self.prob_floor!r}")
        if not self.prob_floor < self.p_detect:
            raise ValueError(
                f"BankParams.prob_floor: expected prob_floor < p_detect ({self.p_detect!r}), "
                f"else P(H0) can never fall below P_DT; got {self.prob_floor!r}"
            )
        top = 1.0 - (N_HYPOTHESES - 1) * self.prob_floor
        if not self.p_isolate < top:
            raise ValueError(
                f"BankParams.p_isolate: expected p_isolate < 1 - 7 * prob_floor = {top!r} "
                f"(the largest probability the floor allows), got {self.p_isolate!r}"
            )
        if not self.p_detect < self.p_recover < top:
            raise ValueError(
                f"BankParams.p_recover: expected p_recover in (p_detect, 1 - 7 * prob_floor) = "
                f"({self.p_detect!r}, {top!r}), got {self.p_recover!r}"
            )
        if not 0.0 < self.slip_factor < 1.0:
            raise ValueError(f"BankParams.slip_factor: expected slip_factor in (0, 1), got {self.slip_factor!r}")
        for name in ("q_rate_rad_s", "q_wheel_rad_s", "p0_rate_rad_s", "p0_wheel_rad_s", "measurement_clip"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"BankParams.{name}: expected a value > 0, got {getattr(self, name)!r}")
        if not 0.0 <= self.probe_min_speed_rad_s < self.measurement_clip:
            raise ValueError(
                f"BankParams.probe_min_speed_rad_s: expected a value in [0, measurement_clip), "
                f"got {self.probe_min_speed_rad_s!r}"
            )


def lambda_mu(slip_factor: float = 0.4) -> np.ndarray:
    """(8, 2) array of (lambda, mu) of eq. 12 per hypothesis, H0..H7."""
    s = float(slip_factor)
    return np.array(
        [[1, 1], [s, 1], [1, s], [0, 1], [1, 0], [0, 0], [1, 1], [1, 1]],
        dtype=float,
    )


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class ModelSet:
    """Stacked model matrices of the eight hypotheses (index 0..7 = H0..H7), read-only.

    Shapes: ``A`` (8, 3, 3), ``B`` (8, 3, 2), ``C`` (8, 3, 3), ``Q`` (8, 3, 3), ``R`` (8, 3, 3),
    ``P0`` (3, 3) the initial covariance, ``lambda_mu`` (8, 2).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    P0: np.ndarray
    lambda_mu: np.ndarray
    dt_s: float
    params: BankParams
    hypotheses: tuple[str, ...] = field(default=HYPOTHESES)

    @property
    def n_models(self) -> int:
        return self.A.shape[0]


def build_models(robot: RobotParams, dt_s: float, noise: NoiseParams, params: BankParams) -> ModelSet:
    """The eight models of eq. 1 for ``robot`` sampled at ``dt_s`` (see the module docstring)."""
    if not isinstance(robot, RobotParams):
        raise TypeError(f"robot: expected a RobotParams, got {type(robot).__name__}")
    if not isinstance(noise, NoiseParams):
        raise TypeError(f"noise: expected a NoiseParams, got {type(noise).__name__}")
    if not isinstance(params, BankParams):
        raise TypeError(f"params: expected a BankParams, got {type(params).__name__}")
    if isinstance(dt_s, bool) or not isinstance(dt_s, numbers.Real):
        raise TypeError(f"dt_s: expected a real number, got {type(dt_s).__name__} {dt_s!r}")
    if not (math.isfinite(dt_s) and dt_s > 0):
        raise ValueError(f"dt_s: expected a finite value > 0, got {dt_s!r}")
    dt_s = float(dt_s)

    a = math.exp(-dt_s / robot.motor_time_constant_s)  # motor lag over one step
    k = robot.wheel_radius_m / robot.axle_length_m  # r / (2b) of eq. 12
    lm = lambda_mu(params.slip_factor)
    sigmas = np.asarray(noise.layer1_sigmas(dt_s), dtype=float)
    if not np.all(sigmas > 0):
        raise ValueError(
            f"noise: the layer-1 standard deviations (rate, right encoder, left encoder) must be > 0 "
            f"for the Kalman bank, got {tuple(sigmas)!r}"
        )

    A = np.zeros((N_HYPOTHESES, 3, 3))
    B = np.zeros((N_HYPOTHESES, 3, 2))
    C = np.zeros((N_HYPOTHESES, 3, 3))
    for i in range(N_HYPOTHESES):
        lam, mu = lm[i]
        right_stuck, left_stuck = _STUCK[i]
        if not right_stuck:  # w1' = a w1 + (1 - a) u1
            A[i, 1, 1], B[i, 1, 0] = a, 1.0 - a
        if not left_stuck:  # w2' = a w2 + (1 - a) u2
            A[i, 2, 2], B[i, 2, 1] = a, 1.0 - a
        # phi_dot' = (lambda r w1' - mu r w2') / (2b)   (eq. 12)
        A[i, 0] = k * (lam * A[i, 1] - mu * A[i, 2])
        B[i, 0] = k * (lam * B[i, 1] - mu * B[i, 2])
        C[i] = np.eye(3)
        if _ZERO_ROW[i] is not None:  # that encoder reads 0
            C[i, _ZERO_ROW[i], _ZERO_ROW[i]] = 0.0

    Q = np.broadcast_to(np.diag([params.q_rate_rad_s, params.q_wheel_rad_s, params.q_wheel_rad_s]) ** 2,
                        (N_HYPOTHESES, 3, 3))  # fmt: skip
    R = np.broadcast_to(np.diag(sigmas**2), (N_HYPOTHESES, 3, 3))
    P0 = np.diag([params.p0_rate_rad_s, params.p0_wheel_rad_s, params.p0_wheel_rad_s]) ** 2
    return ModelSet(
        A=_readonly(A),
        B=_readonly(B),
        C=_readonly(C),
        Q=_readonly(Q),
        R=_readonly(R),
        P0=_readonly(P0),
        lambda_mu=_readonly(lm),
        dt_s=dt_s,
        params=params,
    )
