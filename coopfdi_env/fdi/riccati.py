"""The data-independent part of the numpy Kalman bank (:class:`~coopfdi_env.fdi.bank.NumpyKalmanBank`).

A, C, Q and R are constant per model, so P, S and K follow a recursion that does not depend on
the data (eqs. 2-5); :func:`riccati_table` runs it until it has converged and folds each step into
the block matrix that one product applies to every robot's column [x_0 .. x_7, u, y]. Written with
:mod:`coopfdi_env.fdi.kernels`' small-matrix helpers, every sum in a fixed order (no BLAS or LAPACK).
"""

from __future__ import annotations

import math

import numpy as np

from .kernels import cholesky3, inv3, inv_lower3, mm, tr
from .models import N_HYPOTHESES, ModelSet

__all__ = ["riccati_table"]

_DIM_X = 3  # [phi_dot, w1, w2]
_DIM_Z = 3  # the same, measured (eq. 11)
_DIM_U = 2  # commanded [u1, u2]
_LOG_2PI = math.log(2.0 * math.pi)
RICCATI_MAX_STEPS = 100_000


def riccati_table(m: ModelSet, P_init: np.ndarray, posterior: bool) -> tuple[np.ndarray, ...]:
    """The data-independent part of the numpy bank's update (see :class:`NumpyKalmanBank`): per step
    k until P has converged, from P_{-1} = ``P_init``, the block matrix M_k (48, 29) and S_k, K_k,
    P_k (8, 3, 3) and log((2 pi)^m |S_k|) (8,); returned stacked over k: (M, S, K, P, log_norm)."""
    A, B, C, Q, R = m.A, m.B, m.C, m.Q, m.R
    At, Ct = tr(A), tr(C)
    eye = np.eye(_DIM_X)
    eps = np.finfo(float).eps
    scale = max(float(np.abs(R).max()), float(np.abs(Q).max()))
    P = np.broadcast_to(P_init, (N_HYPOTHESES, _DIM_X, _DIM_X)).copy()
    rows: list[tuple[np.ndarray, ...]] = []
    for _ in range(RICCATI_MAX_STEPS):
        Pm = mm(mm(A, P), At) + Q  # P^- = A P A' + Q                            (eq. 2)
        PCt = mm(Pm, Ct)
        S = mm(C, PCt) + R  # S = C P^- C' + R                                   (eq. 5)
        S = 0.5 * (S + tr(S))
        K = mm(PCt, inv3(S))  # K = P^- C' S^-1                                  (eq. 4)
        IKC = eye - mm(K, C)
        P_new = mm(mm(IKC, Pm), tr(IKC)) + mm(mm(K, R), tr(K))  # (eq. 3), Joseph
        P_new = 0.5 * (P_new + tr(P_new))
        rows.append((S, K, P_new))
        change = float(np.abs(P_new - P).max())
        P = P_new
        if change <= 4.0 * eps * max(scale, float(np.abs(P).max())):
            break
    else:  # the models are stable and Q, R > 0: this does not happen
        raise RuntimeError(f"the Riccati recursion did not converge in {RICCATI_MAX_STEPS} steps")

    S_t, K_t, P_t = (np.stack(col) for col in zip(*rows))  # (N, 8, 3, 3) each
    n_steps = S_t.shape[0]
    L = cholesky3(S_t)
    W = inv_lower3(L)  # whitening: D = r' S^-1 r = |L^-1 r|^2
    log_det_S = 2.0 * np.log(np.diagonal(L, axis1=-2, axis2=-1)).sum(-1)
    IKC = eye - mm(K_t, C)
    F = mm(IKC, A)  # x_k = F x_{k-1} + G u + K y
    G = mm(IKC, B)
    if posterior:  # r = y - C x_k                                              (eq. 10)
        Rx, Ru, Ry = -mm(C, F), -mm(C, G), eye - mm(C, K_t)
    else:  # r = y - C x^- = y - C A x_{k-1} - C B u
        shape = (n_steps,) + F.shape[1:]
        Rx = np.broadcast_to(-mm(C, A), shape)
        Ru = np.broadcast_to(-mm(C, B), (n_steps,) + G.shape[1:])
        Ry = np.broadcast_to(eye, shape)
    Ex, Eu, Ey = mm(W, Rx), mm(W, Ru), mm(W, Ry)

    nx = N_HYPOTHESES * _DIM_X
    M = np.zeros((n_steps, 2 * nx, nx + _DIM_U + _DIM_Z))
    for i in range(N_HYPOTHESES):
        rx = slice(_DIM_X * i, _DIM_X * (i + 1))  # x_i rows and columns
        re = slice(nx + _DIM_X * i, nx + _DIM_X * (i + 1))  # e_i rows
        M[:, rx, rx] = F[:, i]
        M[:, rx, nx : nx + _DIM_U] = G[:, i]
        M[:, rx, nx + _DIM_U :] = K_t[:, i]
        M[:, re, rx] = Ex[:, i]
        M[:, re, nx : nx + _DIM_U] = Eu[:, i]
        M[:, re, nx + _DIM_U :] = Ey[:, i]
    return M, S_t, K_t, P_t, log_det_S + _DIM_Z * _LOG_2PI
