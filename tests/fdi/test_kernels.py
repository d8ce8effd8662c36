"""The FDI layers' BLAS-free linear algebra (coopfdi_env.fdi.kernels): the order of the sums, the
independence of the columns, the 3 x 3 helpers against LAPACK, and the same bits without the JIT."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from coopfdi_env.fdi.kernels import cholesky3, inv3, inv_lower3, mm, product, sparsity, tr

from helpers.nojit import trace_without_jit


def _sparse(rng, shape, density=0.3):
    M = rng.normal(size=shape) * 10.0 ** rng.integers(-3, 4, shape)
    M[rng.random(shape) > density] = 0.0
    return M


def _reference(M, v):
    """``M @ v`` as the kernel's contract states it, in Python floats: the nonzero terms of each row
    in order of the inner index."""
    out = np.zeros((M.shape[0], v.shape[1]))
    for i in range(M.shape[0]):
        for c in range(v.shape[1]):
            acc = 0.0
            for j in range(M.shape[1]):
                if M[i, j] != 0.0:
                    acc = acc + float(M[i, j]) * float(v[j, c])
            out[i, c] = acc
    return out


@pytest.mark.parametrize("n", [1, 3, 17, 300])
def test_product_sums_in_order(n):
    rng = np.random.default_rng(n)
    M = _sparse(rng, (48, 29))
    v = rng.normal(size=(29, n)) * 10.0 ** rng.integers(-3, 4, (29, n))
    out = product(M, v, *sparsity(M))
    assert out.shape == (48, n) and out.flags.c_contiguous
    assert out.tobytes() == _reference(M, v).tobytes()
    np.testing.assert_allclose(out, M @ v, rtol=1e-12, atol=1e-9 * np.abs(M).max() * np.abs(v).max())


def test_product_columns_do_not_depend_on_the_others():
    rng = np.random.default_rng(0)
    M = _sparse(rng, (48, 29))
    v = rng.normal(size=(29, 777))
    pattern = sparsity(M)
    full = product(M, v, *pattern)
    for cols in ([5], [0, 1, 2], list(range(3, 776, 7)), [776, 0]):
        part = product(M, np.ascontiguousarray(v[:, cols]), *pattern)
        assert part.tobytes() == np.ascontiguousarray(full[:, cols]).tobytes()


def test_sparsity_of_a_stack():
    M = np.zeros((2, 3, 4))
    M[0, 0, 3] = M[1, 0, 1] = M[0, 2, 0] = M[1, 2, 2] = 1.0
    columns, starts = sparsity(M)
    assert columns.tolist() == [1, 3, 0, 2] and starts.tolist() == [0, 2, 2, 4]
    assert columns.dtype == starts.dtype == np.int64
    assert not (columns.flags.writeable or starts.flags.writeable)
    # a pattern of the stack serves each matrix of it
    v = np.arange(8.0).reshape(4, 2)
    for k in range(2):
        assert np.array_equal(product(M[k], v, columns, starts), M[k] @ v)


def test_small_matrix_helpers_match_lapack():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(5, 8, 3, 3))
    b = rng.normal(size=(8, 3, 2))
    np.testing.assert_allclose(mm(a, b), a @ b, rtol=1e-13, atol=1e-14)
    np.testing.assert_array_equal(tr(a), np.swapaxes(a, -1, -2))
    g = a + 3 * np.eye(3)  # well conditioned, not symmetric
    np.testing.assert_allclose(inv3(g), np.linalg.inv(g), rtol=1e-12, atol=1e-13)
    s = mm(a, tr(a)) + 0.1 * np.eye(3)  # symmetric positive definite
    L = cholesky3(s)
    np.testing.assert_allclose(L, np.linalg.cholesky(s), rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(inv_lower3(L), np.linalg.inv(L), rtol=1e-12, atol=1e-12)
    assert np.all(np.triu(L, 1) == 0) and np.all(np.triu(inv_lower3(L), 1) == 0)


TRACE = r"""
import numpy as np
from coopfdi_env.fdi.bank import KalmanBank
from coopfdi_env.fdi.detectors import CusumDetector
from coopfdi_env.fdi.models import BankParams, build_models
from coopfdi_env.sim.config import RobotParams, noise_preset


def trace():
    robot = RobotParams()
    noise = noise_preset("paper_layer1", robot)
    rng = np.random.default_rng(5)
    out = []
    for residual in ("innovation", "posterior"):
        bank = KalmanBank(build_models(robot, 0.1, noise, BankParams(residual=residual)), 4)
        for t in range(30):
            if t == 12:
                bank.reset_rows([1, 3])  # the robots at different table steps
            out.append(bank.update(rng.normal(0, 2, (4, 3)), rng.uniform(-10, 10, (4, 2))).copy())
        out.append(bank.x)
    cusum = CusumDetector(robot=robot, dt_s=0.1, noise=noise, n_robots=2)
    for t in range(40):  # measurements that fit no model: both robots detect, then isolate
        d = cusum.update(rng.normal(0, 1, (2, 3)), rng.uniform(2, 10, (2, 2)))
        out.append((cusum.statistic, d.detected, d.isolated))
    return out
"""


def test_the_same_bits_without_the_jit():
    """``NUMBA_DISABLE_JIT=1`` runs the kernels as Python: a short trace of the bank (both residuals,
    a partial reset) and of the CUSUM detector is the same bit for bit."""
    got = trace_without_jit(TRACE)
    space: dict = {}
    exec(TRACE, space)
    assert pickle.dumps(got) == pickle.dumps(space["trace"]())
