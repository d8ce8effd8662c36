"""The Kalman bank's rows are independent: a batch of teams gives each team the numbers it gets alone.

The batched env runs one bank over all its robots and resets a team's rows when its episode ends;
these tests pin that a row's numbers depend on its own inputs only, bit for bit.
"""

import numpy as np
import pytest

from coopfdi_env.fdi.bank import KalmanBank
from coopfdi_env.fdi.models import BankParams, build_models
from coopfdi_env.sim.config import RobotParams, noise_preset

MODELS = build_models(RobotParams(), 0.1, noise_preset("paper_layer1"), BankParams())
NOMINAL = np.eye(8)[0]


@pytest.mark.parametrize("n_teams", [2, 90, 300])  # up to 900 columns in one product
def test_rows_of_a_big_bank_equal_small_banks(n_teams):
    rng = np.random.default_rng(n_teams)
    big = KalmanBank(MODELS, 3 * n_teams)
    small = KalmanBank(MODELS, 3)
    big.reset(prior=NOMINAL)
    small.reset(prior=NOMINAL)
    team = n_teams - 1  # the last team's rows
    rows = slice(3 * team, 3 * team + 3)
    for _ in range(60):
        y, u = rng.normal(0, 2, (3 * n_teams, 3)), rng.normal(0, 2, (3 * n_teams, 2))
        p = big.update(y, u)
        assert np.array_equal(p[rows], small.update(y[rows], u[rows]))
    assert np.array_equal(big.x[rows], small.x)


@pytest.mark.parametrize("backend", ["numpy", "filterpy"])
def test_reset_rows_restarts_those_robots_alone(backend):
    """Reset one team's rows mid-run: they then follow a fresh bank (through the Riccati table, at
    their own step), and the other rows go on as if nothing happened."""
    rng = np.random.default_rng(1)
    steps = 150 if backend == "numpy" else 30
    big, fresh, untouched = (KalmanBank(MODELS, n, backend) for n in (6, 3, 6))
    for bank in (big, untouched):
        bank.reset(prior=NOMINAL)
    for t in range(steps):
        y, u = rng.normal(0, 2, (6, 3)), rng.normal(0, 2, (6, 2))
        if t == 20:
            big.reset_rows([3, 4, 5], prior=NOMINAL)
            fresh.reset(prior=NOMINAL)
        p = big.update(y, u)
        q = untouched.update(y, u)
        assert np.array_equal(p[:3], q[:3])
        if t >= 20:
            assert np.array_equal(p[3:], fresh.update(y[3:], u[3:])), t
            assert np.array_equal(big.P[3:], fresh.P)
    assert np.allclose(big.probabilities.sum(axis=1), 1.0, atol=1e-12)


def test_reset_rows_rejects_bad_rows():
    bank = KalmanBank(MODELS, 6)
    for bad in ([6], [[0, 1]], np.zeros(5, bool), [0.5]):
        with pytest.raises(ValueError, match="rows"):
            bank.reset_rows(bad)
