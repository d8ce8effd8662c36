"""The eight layer-1 models (paper eqs. 1, 11, 12) and BankParams validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopfdi_env.fdi.models import HYPOTHESES, BankParams, build_models, lambda_mu
from coopfdi_env.sim.config import RobotParams, noise_preset

from helpers.synth import DT_S, SynthPlant

ROBOT = RobotParams()
NOISE = noise_preset("paper_layer1", ROBOT)


@pytest.fixture(scope="module")
def models():
    return build_models(ROBOT, DT_S, NOISE, BankParams())


def test_hypotheses_in_paper_order():
    assert HYPOTHESES == (
        "nominal",
        "right_wheel_slip",
        "left_wheel_slip",
        "right_wheel_stuck",
        "left_wheel_stuck",
        "both_wheels_stuck",
        "right_encoder_zero",
        "left_encoder_zero",
    )


def test_lambda_mu_table():
    lm = lambda_mu(0.4)
    expected = [[1, 1], [0.4, 1], [1, 0.4], [0, 1], [1, 0], [0, 0], [1, 1], [1, 1]]
    np.testing.assert_array_equal(lm, expected)


def test_shapes_and_read_only(models):
    assert models.A.shape == (8, 3, 3)
    assert models.B.shape == (8, 3, 2)
    for name in ("C", "Q", "R"):
        assert getattr(models, name).shape == (8, 3, 3)
    assert models.P0.shape == (3, 3)
    for name in ("A", "B", "C", "Q", "R", "P0"):
        with pytest.raises(ValueError):
            getattr(models, name)[0, 0] = 1.0


def test_wheel_rows_motor_lag_and_stuck_rows_zero(models):
    a = math.exp(-DT_S / ROBOT.motor_time_constant_s)
    A, B = models.A, models.B
    for i, name in enumerate(HYPOTHESES):
        right_stuck = name in ("right_wheel_stuck", "both_wheels_stuck")
        left_stuck = name in ("left_wheel_stuck", "both_wheels_stuck")
        if right_stuck:
            np.testing.assert_array_equal(A[i, 1], 0.0)
            np.testing.assert_array_equal(B[i, 1], 0.0)
        else:
            np.testing.assert_allclose(A[i, 1], [0, a, 0], rtol=0, atol=1e-15)
            np.testing.assert_allclose(B[i, 1], [1 - a, 0], rtol=0, atol=1e-15)
        if left_stuck:
            np.testing.assert_array_equal(A[i, 2], 0.0)
            np.testing.assert_array_equal(B[i, 2], 0.0)
        else:
            np.testing.assert_allclose(A[i, 2], [0, 0, a], rtol=0, atol=1e-15)
            np.testing.assert_allclose(B[i, 2], [0, 1 - a], rtol=0, atol=1e-15)
        # phi_dot depends on nothing of the previous phi_dot
        assert A[i, 0, 0] == 0.0


def test_phi_dot_row_is_eq_12(models):
    k = ROBOT.wheel_radius_m / ROBOT.axle_length_m  # r / (2b)
    lm = lambda_mu(0.4)
    for i in range(8):
        lam, mu = lm[i]
        np.testing.assert_allclose(models.A[i, 0], k * (lam * models.A[i, 1] - mu * models.A[i, 2]), atol=1e-15)
        np.testing.assert_allclose(models.B[i, 0], k * (lam * models.B[i, 1] - mu * models.B[i, 2]), atol=1e-15)
    # slip transmits 40 % of the right wheel's share
    assert models.B[1, 0, 0] == pytest.approx(0.4 * models.B[0, 0, 0])
    assert models.B[1, 0, 1] == pytest.approx(models.B[0, 0, 1])


def test_measurement_matrices(models):
    for i, name in enumerate(HYPOTHESES):
        expected = np.eye(3)
        if name == "right_encoder_zero":
            expected[1, 1] = 0.0
        if name == "left_encoder_zero":
            expected[2, 2] = 0.0
        np.testing.assert_array_equal(models.C[i], expected)


def test_noise_covariances(models):
    sig = np.array(NOISE.layer1_sigmas(DT_S))
    prm = BankParams()
    for i in range(8):
        np.testing.assert_allclose(models.R[i], np.diag(sig**2))
        np.testing.assert_allclose(models.Q[i], np.diag([prm.q_rate_rad_s, prm.q_wheel_rad_s, prm.q_wheel_rad_s]) ** 2)
    np.testing.assert_allclose(models.P0, np.diag([prm.p0_rate_rad_s, prm.p0_wheel_rad_s, prm.p0_wheel_rad_s]) ** 2)


@pytest.mark.parametrize("index", range(8))
def test_models_reproduce_the_synthetic_plant_exactly(models, index):
    """Noise-free, every model's X' = A X + B U and Y = C X is exactly what the plant does."""
    name = HYPOTHESES[index]
    plant = SynthPlant(
        [name],
        [0],
        seed=0,
        noise=noise_preset("paper_layer1", ROBOT, encoder_rad_s=0.0, rate_rad_s=0.0, compass_deg=0.0),
    )
    rng = np.random.default_rng(index)
    x = np.zeros(3)
    for _ in range(50):
        u = rng.uniform(-10, 10, size=2)
        y = plant.step(u[None, :])[0]
        x = models.A[index] @ x + models.B[index] @ u
        np.testing.assert_allclose(models.C[index] @ x, y, rtol=0, atol=1e-12)


# ---- BankParams validation ---------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(p_detect=1.5), r"expected p_detect in \(0, 1\), got 1\.5"),
        (dict(p_detect=0.0), r"expected p_detect in \(0, 1\), got 0\.0"),
        (dict(p_detect=-0.1), r"expected p_detect in \(0, 1\)"),
        (dict(p_isolate=0.01), r"expected p_isolate in \(p_detect, 1\)"),
        (dict(p_isolate=0.005), r"expected p_isolate in \(p_detect, 1\)"),
        (dict(p_isolate=1.0), r"expected p_isolate in \(p_detect, 1\)"),
        (dict(prob_floor=0.0), r"expected prob_floor in \(0, 1/8\), got 0\.0"),
        (dict(prob_floor=-1e-4), r"expected prob_floor in \(0, 1/8\)"),
        (dict(prob_floor=0.125), r"expected prob_floor in \(0, 1/8\)"),
        (dict(prob_floor=0.02), r"expected prob_floor < p_detect"),
        (dict(p_isolate=0.9995), r"expected p_isolate < 1 - 7 \* prob_floor"),
        (dict(detect_steps=0), r"detect_steps: expected an int >= 1, got 0"),
        (dict(probe_steps=0), r"probe_steps: expected an int >= 1, got 0"),
        (dict(residual="prior"), r"residual: expected one of innovation, posterior, got 'prior'"),
        (dict(initial_prior="flat"), r"initial_prior: expected one of nominal, uniform, got 'flat'"),
        (dict(p_recover=0.005), r"expected p_recover in \(p_detect"),
        (dict(slip_factor=1.0), r"expected slip_factor in \(0, 1\)"),
        (dict(q_rate_rad_s=0.0), r"q_rate_rad_s: expected a value > 0, got 0\.0"),
        (dict(q_wheel_rad_s=float("nan")), r"q_wheel_rad_s: expected a finite value, got nan"),
    ],
)
def test_bank_params_value_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BankParams(**kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(p_detect="0.01"), r"p_detect: expected a real number, got str '0\.01'"),
        (dict(p_isolate=True), r"p_isolate: expected a real number, got bool"),
        (dict(detect_steps=2.5), r"detect_steps: expected an int, got float 2\.5"),
        (dict(detect_steps=True), r"detect_steps: expected an int, got bool"),
        (dict(residual=1), r"residual: expected a str, got int 1"),
        (dict(prob_floor=None), r"prob_floor: expected a real number, got NoneType"),
    ],
)
def test_bank_params_type_errors(kwargs, match):
    with pytest.raises(TypeError, match=match):
        BankParams(**kwargs)


def test_bank_params_defaults_are_the_papers():
    prm = BankParams()
    assert (prm.p_detect, prm.detect_steps, prm.p_isolate, prm.prob_floor, prm.slip_factor) == (
        0.01,
        3,
        0.99,
        1e-4,
        0.4,
    )
    assert prm.residual == "innovation"
    assert isinstance(BankParams(p_detect=1 / 50).p_detect, float)


def test_build_models_checks_arguments():
    with pytest.raises(ValueError, match=r"dt_s: expected a finite value > 0, got -0\.1"):
        build_models(ROBOT, -0.1, NOISE, BankParams())
    with pytest.raises(TypeError, match=r"robot: expected a RobotParams"):
        build_models("robot", DT_S, NOISE, BankParams())
    with pytest.raises(TypeError, match=r"params: expected a BankParams"):
        build_models(ROBOT, DT_S, NOISE, {"p_detect": 0.01})
    with pytest.raises(ValueError, match=r"layer-1 standard deviations"):
        build_models(ROBOT, DT_S, noise_preset("paper_layer1", ROBOT, encoder_rad_s=0.0), BankParams())
