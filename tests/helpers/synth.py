"""A tiny synthetic plant for the layer-1 tests: exactly the kinematic model of the Kalman bank.

For each robot, with a = exp(-dt / motor_time_constant_s), r the wheel radius and 2b the axle::

    w1' = a w1 + (1 - a) u1,  w2' = a w2 + (1 - a) u2       (a stuck wheel: w' = 0)
    phi_dot' = (lambda r w1' - mu r w2') / (2b)
    y = [phi_dot', enc_right, enc_left] + N(0, diag(layer1_sigmas(dt))^2)

with the encoders reading the wheel speeds, or 0 for a zeroed encoder. ``modes[i]`` is a
hypothesis name (or ``"right_wall"``: the right wheel's push is blocked, lambda = 0, only while
its command is positive, as against a wall on one side) and switches on at step ``onsets[i]``.
"""

from __future__ import annotations

import math

import numpy as np

from coopfdi_env.fdi.models import HYPOTHESES
from coopfdi_env.sim.config import NoiseParams, RobotParams, noise_preset

DT_S = 0.1
SLIP = 0.4

_MODE_TABLE = {
    # name: (lambda, mu, right stuck, left stuck, right encoder zero, left encoder zero)
    "nominal": (1.0, 1.0, False, False, False, False),
    "right_wheel_slip": (SLIP, 1.0, False, False, False, False),
    "left_wheel_slip": (1.0, SLIP, False, False, False, False),
    "right_wheel_stuck": (0.0, 1.0, True, False, False, False),
    "left_wheel_stuck": (1.0, 0.0, False, True, False, False),
    "both_wheels_stuck": (0.0, 0.0, True, True, False, False),
    "right_encoder_zero": (1.0, 1.0, False, False, True, False),
    "left_encoder_zero": (1.0, 1.0, False, False, False, True),
    "right_wall": (1.0, 1.0, False, False, False, False),  # lambda = 0 while u1 > 0, see step()
}
assert set(HYPOTHESES) <= set(_MODE_TABLE)


class SynthPlant:
    """``n`` robots of the reference model; ``step(u)`` applies commands (n, 2) and returns y (n, 3)."""

    def __init__(
        self,
        modes: list[str],
        onsets: list[int] | np.ndarray,
        seed: int,
        robot: RobotParams | None = None,
        noise: NoiseParams | None = None,
        dt_s: float = DT_S,
    ) -> None:
        self.robot = robot if robot is not None else RobotParams()
        self.noise = noise if noise is not None else noise_preset("paper_layer1", self.robot)
        self.n = len(modes)
        self.modes = list(modes)
        self.onsets = np.asarray(onsets, dtype=int).reshape(self.n)
        table = np.array([_MODE_TABLE[m][:2] for m in modes], dtype=float)
        flags = np.array([_MODE_TABLE[m][2:] for m in modes], dtype=bool)
        self._lam, self._mu = table[:, 0], table[:, 1]
        self._stuck = flags[:, :2]
        self._enc_zero = flags[:, 2:]
        self._wall = np.array([m == "right_wall" for m in modes])
        self.a = math.exp(-dt_s / self.robot.motor_time_constant_s)
        self.k = self.robot.wheel_radius_m / self.robot.axle_length_m
        self.sigmas = np.asarray(self.noise.layer1_sigmas(dt_s))
        self.rng = np.random.default_rng(seed)
        self.w = np.zeros((self.n, 2))
        self.step_index = 0

    def active(self) -> np.ndarray:
        """(n,) bool: the fault acts during the next step."""
        return self.step_index >= self.onsets

    def step(self, u: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        on = self.active()
        stuck = self._stuck & on[:, None]
        w = self.a * self.w + (1.0 - self.a) * u
        w[stuck] = 0.0
        lam = np.where(on, self._lam, 1.0)
        mu = np.where(on, self._mu, 1.0)
        lam = np.where(on & self._wall & (u[:, 0] > 0), 0.0, lam)
        phi_dot = self.k * (lam * w[:, 0] - mu * w[:, 1])
        enc = np.where(self._enc_zero & on[:, None], 0.0, w)
        self.w = w
        self.step_index += 1
        y = np.column_stack([phi_dot, enc])
        return y + self.rng.normal(size=y.shape) * self.sigmas


class RandomCommands:
    """Piecewise-constant wheel commands, uniform in [-u_max, u_max], new every ``period`` steps."""

    def __init__(self, n: int, seed: int, period: int = 10, u_max: float = 10.0) -> None:
        self.n, self.period, self.u_max = n, period, u_max
        self.rng = np.random.default_rng(seed)
        self.k = 0
        self.u = np.zeros((n, 2))

    def __call__(self) -> np.ndarray:
        if self.k % self.period == 0:
            self.u = self.rng.uniform(-self.u_max, self.u_max, size=(self.n, 2))
        self.k += 1
        return self.u.copy()


def run_detector(det, plant: SynthPlant, commands, n_steps: int, requests=None) -> dict:
    """Closed loop: override, plant, step. Returns per-robot first detection / isolation steps."""
    n = plant.n
    first_detect = np.full(n, -1)
    first_isolate = np.full(n, -1)
    for k in range(n_steps):
        u = det.command_override(commands())
        y = plant.step(u)
        det.step(y, u, None if requests is None else requests(k, det))
        d = det.detected
        iso = det.isolated
        for i in range(n):
            if first_detect[i] < 0 and d[i]:
                first_detect[i] = k
            if first_isolate[i] < 0 and iso[i] is not None:
                first_isolate[i] = k
    return {"detect": first_detect, "isolate": first_isolate, "isolated": det.isolated}
