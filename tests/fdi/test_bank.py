"""The Kalman bank (eqs. 2-10): the batched NumPy bank against filterpy, the floor, robustness."""

from __future__ import annotations

import numpy as np
import pytest

from coopfdi_env.fdi.bank import (
    BACKENDS,
    FilterpyKalmanBank,
    KalmanBank,
    NumpyKalmanBank,
    floor_normalise,
    posterior_probabilities,
)
from coopfdi_env.fdi.models import BankParams, build_models
from coopfdi_env.sim.config import RobotParams, noise_preset

from helpers.synth import DT_S, RandomCommands, SynthPlant

ROBOT = RobotParams()
NOISE = noise_preset("paper_layer1", ROBOT)
FLOOR = BankParams().prob_floor


def make_models(**kwargs):
    return build_models(ROBOT, DT_S, NOISE, BankParams(**kwargs))


# ---- construction --------------------------------------------------------------------------


def test_backend_dispatch_and_errors():
    models = make_models()
    assert isinstance(KalmanBank(models, 3), NumpyKalmanBank)
    assert isinstance(KalmanBank(models, 2, backend="filterpy"), FilterpyKalmanBank)
    assert BACKENDS == ("numpy", "filterpy")
    with pytest.raises(ValueError, match=r"backend: expected one of numpy, filterpy, got 'torch'"):
        KalmanBank(models, 3, backend="torch")
    with pytest.raises(ValueError, match=r"n_robots: expected an int >= 1, got 0"):
        KalmanBank(models, 0)
    with pytest.raises(TypeError, match=r"n_robots: expected an int, got float 3\.0"):
        KalmanBank(models, 3.0)
    with pytest.raises(TypeError, match=r"models: expected a ModelSet"):
        KalmanBank("models", 3)


def test_update_checks_shapes_and_nan():
    bank = KalmanBank(make_models(), 3)
    with pytest.raises(ValueError, match=r"y: expected shape \(3, 3\)"):
        bank.update(np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match=r"u: expected shape \(3, 2\)"):
        bank.update(np.zeros((3, 3)), np.zeros(2))
    y = np.zeros((3, 3))
    y[1, 2] = np.nan
    for backend in BACKENDS:
        bank = KalmanBank(make_models(), 3, backend=backend)
        with pytest.raises(ValueError, match=r"y: expected numbers, got NaN"):
            bank.update(y, np.zeros((3, 2)))
        with pytest.raises(ValueError, match=r"u: expected numbers, got NaN"):
            bank.update(np.zeros((3, 3)), np.full((3, 2), np.nan))
        bank.update(np.zeros((3, 3)), np.zeros((3, 2)))  # still usable
        assert np.all(np.isfinite(bank.x))


def test_reset_state_and_prior():
    bank = KalmanBank(make_models(), 2)
    np.testing.assert_array_equal(bank.probabilities, np.full((2, 8), 1 / 8))
    bank.update(np.ones((2, 3)), np.ones((2, 2)))
    bank.reset(x0=[0.1, 2.0, 3.0], prior=[1, 0, 0, 0, 0, 0, 0, 0])
    assert bank.steps == 0
    np.testing.assert_allclose(bank.x, np.broadcast_to([0.1, 2.0, 3.0], (2, 8, 3)))
    np.testing.assert_allclose(bank.P, np.broadcast_to(bank.models.P0, (2, 8, 3, 3)))
    p = bank.probabilities
    np.testing.assert_allclose(p[:, 0], 1 - 7 * FLOOR)
    np.testing.assert_array_equal(p[:, 1:], FLOOR)
    with pytest.raises(ValueError, match=r"x0: expected shape"):
        bank.reset(x0=np.zeros(4))
    with pytest.raises(ValueError, match=r"prior: expected shape"):
        bank.reset(prior=np.ones(7))


def test_riccati_table_reaches_its_fixed_point():
    bank = KalmanBank(make_models(), 3)
    assert 2 <= bank.riccati_steps < 200
    m = bank.models
    rng = np.random.default_rng(0)
    for _ in range(bank.riccati_steps):  # P does not depend on the data: any will do
        bank.update(rng.normal(size=(3, 3)), rng.normal(size=(3, 2)))
    P = bank.P[0]  # the table's last entry, which every later step reuses
    for _ in range(3):
        bank.update(rng.normal(size=(3, 3)), rng.normal(size=(3, 2)))
        np.testing.assert_array_equal(bank.P[0], P)
    # one more step of eqs. 2-5 from the fixed point gives the same P
    Pm = m.A @ P @ m.A.transpose(0, 2, 1) + m.Q
    S = m.C @ Pm @ m.C.transpose(0, 2, 1) + m.R
    K = Pm @ m.C.transpose(0, 2, 1) @ np.linalg.inv(S)
    IKC = np.eye(3) - K @ m.C
    P_next = IKC @ Pm @ IKC.transpose(0, 2, 1) + K @ m.R @ K.transpose(0, 2, 1)
    np.testing.assert_allclose(P_next, P, rtol=1e-13, atol=1e-15)


# ---- numpy against filterpy ----------------------------------------------------------------


@pytest.mark.parametrize("residual", ["innovation", "posterior"])
def test_numpy_bank_matches_filterpy(residual):
    """Over 1000 steps of 3 robots that develop different faults, both banks agree number for number."""
    models = make_models(residual=residual)
    fast = KalmanBank(models, 3, backend="numpy")
    ref = KalmanBank(models, 3, backend="filterpy")
    prior = np.array([0.5, 0.1, 0.1, 0.1, 0.05, 0.05, 0.05, 0.05])
    x0 = np.array([[0.0, 1.0, -1.0], [0.2, 0.0, 0.0], [0.0, 0.0, 0.0]])
    fast.reset(x0=x0, prior=prior)
    ref.reset(x0=x0, prior=prior)
    plant = SynthPlant(["right_wheel_stuck", "left_encoder_zero", "right_wheel_slip"], [150, 400, 650], seed=3)
    commands = RandomCommands(3, seed=4)
    worst = dict(x=0.0, P=0.0, S=0.0, loglik=0.0, prob=0.0)
    saw_fault_prob = np.zeros(3)
    for _ in range(1000):
        u = commands()
        y = plant.step(u)
        p_fast = fast.update(y, u)
        p_ref = ref.update(y, u)
        for name, a, b in (
            ("x", fast.x, ref.x),
            ("P", fast.P, ref.P),
            ("S", fast.S, ref.S),
            ("loglik", fast.log_likelihoods, ref.log_likelihoods),
            ("prob", p_fast, p_ref),
        ):
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9, err_msg=name)
            worst[name] = max(worst[name], float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b)))))
        saw_fault_prob = np.maximum(saw_fault_prob, 1 - p_ref[:, 0])
    # the run did exercise the fault hypotheses and the floor
    assert np.all(saw_fault_prob > 0.99)
    print(f"numpy vs filterpy ({residual}), worst relative-or-absolute difference:", worst)


# ---- probabilities: eq. 6 in log space and the exact floor ---------------------------------


def _floor_by_iteration(w, floor):
    """Reference: clip and renormalise the unclipped ones until nothing moves (per row)."""
    out = []
    for row in w:
        p = row / row.sum()
        fixed = np.zeros(len(p), bool)
        while True:
            low = (p < floor) & ~fixed
            if not low.any():
                break
            fixed |= low
            p = np.where(fixed, floor, p)
            free = ~fixed
            p[free] = row[free] / row[free].sum() * (1 - floor * fixed.sum())
        out.append(p)
    return np.array(out)


def test_floor_normalise_is_exact():
    rng = np.random.default_rng(0)
    for scale in (1.0, 1e-3, 1e-6, 1e3):
        w = rng.exponential(size=(500, 8)) ** 6 * scale
        w[:, rng.integers(8)] = scale  # a positive maximum per row
        q = floor_normalise(w, FLOOR)
        assert np.all(np.abs(q.sum(axis=1) - 1) < 1e-12)
        assert np.all(q >= FLOOR)
        np.testing.assert_allclose(q, _floor_by_iteration(w, FLOOR), rtol=1e-12, atol=1e-15)
        # unfloored entries keep their ratios
        for row_w, row_q in zip(w[:20], q[:20]):
            free = row_q > FLOOR
            ratio = row_q[free] / row_w[free]
            np.testing.assert_allclose(ratio, ratio[0], rtol=1e-12)


def test_floor_cases_that_one_pass_of_clipping_gets_wrong():
    # after flooring the first, renormalising pushes the second under the floor
    w = np.array([[1e-9, 1.0001e-4, 1.0, 1e-9, 1e-9, 1e-9, 1e-9, 1e-9]])
    q = floor_normalise(w, FLOOR)
    assert q.min() >= FLOOR and abs(q.sum() - 1) < 1e-15
    np.testing.assert_allclose(q, _floor_by_iteration(w, FLOOR), rtol=1e-13)
    # all equal, and one dominant
    np.testing.assert_allclose(floor_normalise(np.ones((1, 8)), FLOOR), 1 / 8)
    one = floor_normalise(np.eye(8)[:1], FLOOR)
    assert one[0, 0] == pytest.approx(1 - 7 * FLOOR) and np.all(one[0, 1:] == FLOOR)


def test_posterior_in_log_space_survives_huge_distances():
    log_prior = np.log(np.full((4, 8), 1 / 8))
    loglik = np.array(
        [
            [-1e300, -1e300, -1e300, -1e300, -1e300, -1e300, -1e300, -1e300],  # all absurd
            [-5e5, -5e5 - 30, -1e6, -1e12, -1e18, -2.0, -1e300, -5e5],  # exp() underflows
            [0.0, -745.0, -746.0, -1e3, 10.0, 700.0, 710.0, -1e308],
            [-1.0, -2.0, -3.0, -4.0, -5.0, -6.0, -7.0, -8.0],
        ]
    )
    p, log_p = posterior_probabilities(log_prior, loglik, FLOOR)
    assert np.all(np.isfinite(p)) and np.all(np.isfinite(log_p))
    assert np.all(np.abs(p.sum(axis=1) - 1) < 1e-12) and np.all(p >= FLOOR)
    np.testing.assert_allclose(p[0], 1 / 8)
    assert np.argmax(p[1]) == 5 and np.argmax(p[2]) == 6
    expected = np.exp(loglik[3] - loglik[3].max())
    np.testing.assert_allclose(p[3], floor_normalise(expected[None, :], FLOOR)[0], rtol=1e-13)
    np.testing.assert_allclose(log_p, np.log(p))


# ---- robustness ----------------------------------------------------------------------------


def hostile_measurements(rng, n_steps, n):
    """(n_steps, n, 3) saturated, stuck, wildly wrong and alternating readings.

    Six kinds; robot i reads kind (i + k // 500) % 6 at step k, so every robot meets all of them.
    """
    k = np.arange(n_steps)[:, None]
    sign = (-1.0) ** k
    kinds = np.stack(
        [
            np.clip(rng.normal(0, 30, (n_steps, 3)), -10, 10),  # saturated
            np.broadcast_to([0.3, 7.0, -7.0], (n_steps, 3)),  # stuck at a constant
            np.where((k // 7) % 2 == 1, 1e6, -1e6) * np.ones(3),  # wildly wrong, switching
            np.array([1e6, -1e6, 1e6]) * sign,  # alternating every step
            rng.normal(0, 1, (n_steps, 3)) * 10.0 ** rng.integers(-3, 300, (n_steps, 1)),  # any size
            np.array([np.inf, -np.inf, 1e308]) * sign,  # beyond the clip
        ]
    )
    kind = (np.arange(n)[None, :] + k // 500) % len(kinds)  # (n_steps, n)
    return kinds[kind, k]


def _check_state(bank):
    p = bank.probabilities
    assert np.all(np.isfinite(p))
    assert np.all(np.abs(p.sum(axis=1) - 1) <= 1e-12)
    assert np.all(p >= bank.params.prob_floor)
    assert np.all(np.isfinite(bank.x))
    assert np.all(np.isfinite(bank.log_likelihoods))


def _check_spd(P, exact=True):
    """Symmetric (exactly: both banks symmetrise P; to rounding for filterpy's S) and positive definite."""
    P = np.asarray(P)
    if exact:
        np.testing.assert_array_equal(P, np.swapaxes(P, -1, -2))
    else:
        np.testing.assert_allclose(P, np.swapaxes(P, -1, -2), rtol=1e-14, atol=0)
    assert np.all(np.linalg.eigvalsh(P) > 0)


@pytest.mark.slow
@pytest.mark.parametrize("residual", ["innovation", "posterior"])
def test_numpy_bank_survives_100k_hostile_steps(residual):
    n_steps, n = 100_000, 6
    bank = KalmanBank(make_models(residual=residual), n)
    rng = np.random.default_rng(7)
    Y = hostile_measurements(rng, n_steps, n)
    U = rng.uniform(-1, 1, (n_steps, n, 2)) * 10.0 ** rng.integers(0, 7, (n_steps, n, 1))
    with np.errstate(over="raise", invalid="raise", divide="raise"):  # underflow in exp is fine
        for k in range(n_steps):
            p = bank.update(Y[k], U[k])
            if not (np.abs(p.sum(axis=1) - 1).max() <= 1e-12 and p.min() >= FLOOR):
                pytest.fail(f"step {k}: probabilities {p!r}")
            if k % 97 == 0:
                _check_state(bank)
            if k <= bank.riccati_steps:  # every covariance any step uses: the table, then its fixed point
                _check_spd(bank.P)
                _check_spd(bank.S)
    _check_state(bank)
    _check_spd(bank.P)
    # and the bank still works normally afterwards
    bank.reset(prior=np.eye(8)[0])
    plant = SynthPlant(["nominal"] * n, [10**9] * n, seed=9)
    commands = RandomCommands(n, seed=10)
    for _ in range(100):
        u = commands()
        p = bank.update(plant.step(u), u)
    assert np.all(p[:, 0] > 0.5)


def test_filterpy_bank_survives_hostile_steps():
    n_steps, n = 300, 6
    bank = KalmanBank(make_models(), n, backend="filterpy")
    rng = np.random.default_rng(11)
    Y = hostile_measurements(rng, 3 * n_steps, n)[::3]  # all six kinds within 300 steps
    U = rng.uniform(-1e6, 1e6, (n_steps, n, 2))
    for k in range(n_steps):
        bank.update(Y[k], U[k])
        _check_state(bank)
        _check_spd(bank.P)
        _check_spd(bank.S, exact=False)


@pytest.mark.parametrize("residual", ["innovation", "posterior"])
def test_a_dropped_rate_channel_matches_filterpy_and_weighs_nothing(residual):
    """Robots 1 and 3 drop phi_dot at step 100 (after the table has converged): the numpy bank follows
    filterpy's filters with the rate row of C zero and the reading 0, to 1e-9 over 300 steps; and
    from then on those robots' probabilities do not depend on the rate they read at all."""
    models = make_models(residual=residual)
    fast, ref = KalmanBank(models, 4, "numpy"), KalmanBank(models, 4, "filterpy")
    other = KalmanBank(models, 4, "numpy")
    rng = np.random.default_rng(0)
    for step in range(300):
        u, y = rng.uniform(-10, 10, (4, 2)), rng.normal(0, 2, (4, 3))
        if step == 100:
            fast.drop_rate([1, 3])
            ref.drop_rate(np.array([False, True, False, True]))
            other.drop_rate([3, 1])
        garbled = y.copy()
        if step >= 100:
            garbled[[1, 3], 0] = rng.normal(0, 50, 2)  # any rate at all on the dropped robots
        p, q, r = fast.update(y, u), ref.update(y, u), other.update(garbled, u)
        assert np.abs(p - q).max() < 1e-9 and np.abs(fast.x - ref.x).max() < 1e-9, step
        assert np.abs(fast.P - ref.P).max() < 1e-9 and np.abs(fast.S - ref.S).max() < 1e-9, step
        assert np.array_equal(p, r), step
    assert fast.rate_free.tolist() == [False, True, False, True] == ref.rate_free.tolist()
    fast.reset_rows([1])
    assert fast.rate_free.tolist() == [False, False, False, True]
    fast.reset()
    assert not fast.rate_free.any()
