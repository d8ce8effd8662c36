"""The hypothesis probabilities of the Kalman bank (paper eqs. 6, 7, 9), shared by both backends.

The log-likelihoods of the residuals, the posterior of eq. 6 in log space, and the probability
floor, solved in closed form. Every function works robot by robot, so a robot's probabilities do
not depend on the other robots of the call (a batch of teams gives each team the numbers it would
get alone).

The arrays are (n, 8) per robot; the work runs on their (8, n) transposes (:func:`_columns`), and
the results are the transposes of (8, n) C-contiguous arrays (Fortran order), which the next call
takes without a copy.
"""

from __future__ import annotations

import numpy as np

from .models import N_HYPOTHESES

__all__ = ["gaussian_log_likelihood", "floor_normalise", "posterior_probabilities"]

_RANKS = np.arange(N_HYPOTHESES, dtype=float)


def gaussian_log_likelihood(D: np.ndarray, log_norm: np.ndarray) -> np.ndarray:
    """log f of eqs. 7 and 9: -(D + log((2 pi)^m |S|)) / 2, with ``log_norm`` = log((2 pi)^m |S|)."""
    return -0.5 * (D + log_norm)


def _keep(floor: float) -> np.ndarray:
    """(8, 1): 1 - k floor, k = 0..7, the mass left to the others when the k smallest sit on the floor."""
    keep = _KEEP_CACHE.get(floor)
    if keep is None:
        keep = _KEEP_CACHE[floor] = (1.0 - _RANKS * floor)[:, None]
        keep.flags.writeable = False
    return keep


_KEEP_CACHE: dict[float, np.ndarray] = {}


def _columns(a: np.ndarray) -> np.ndarray:
    """(n, 8) -> its transpose (8, n), C-contiguous: a view when ``a`` is the transpose of such an
    array (what these functions return), else a copy.

    The work runs on (8, n): a reduction over the 8 hypotheses is then an element-wise operation
    over rows of n, where NumPy is fast, while over rows of 8 it pays a loop per robot (timed:
    docs/batched.md). The numbers are the same either way; only the memory order differs.
    """
    return np.ascontiguousarray(a.T)


def _sorted(w: np.ndarray) -> np.ndarray:
    """(8, n) C-contiguous -> each column sorted ascending, (8, n) C-contiguous (by sorting rows of 8
    and transposing twice rather than sorting the columns in place; why: docs/batched.md)."""
    rows = w.T.copy()
    rows.sort(axis=1)
    return np.ascontiguousarray(rows.T)


def _floor_scale(w_sorted: np.ndarray, floor: float) -> np.ndarray:
    """The s of :func:`floor_normalise` per robot, (n,), from the weights (8, n) sorted ascending."""
    # sum_{i >= k} w_(i), k = 0..7, as a running sum per robot: a matrix product here would give
    # values that depend on how many robots share the call (BLAS kernels differ by shape)
    # (np.add.accumulate is np.cumsum, and the ufunc reductions the array methods, without their wrappers)
    suffix = np.add.accumulate(w_sorted[::-1], axis=0)[::-1]
    ratio = np.divide(_keep(floor), suffix, out=suffix)
    return np.minimum.reduce(ratio, axis=0)


def floor_normalise(w: np.ndarray, floor: float) -> np.ndarray:
    """Normalise non-negative weights ``w`` (n, 8) to probabilities q with q >= floor exactly.

    q_i = max(floor, s w_i) with the one s that makes each row sum to 1: the hypotheses pushed
    under the floor sit exactly on it, the others keep their ratios. Solved in closed form, not by
    repeated clip-and-renormalise (which can push a floored value under the floor again): with
    the weights sorted ascending, flooring the k smallest needs s_k = (1 - k floor) / sum_{i >= k}
    w_(i), and the right s is min_k s_k (flooring too few or too many gives a larger s_k). Each row
    needs a positive maximum.
    """
    w = _columns(np.asarray(w, dtype=float))
    return np.maximum(w * _floor_scale(_sorted(w), floor), floor).T


def posterior_probabilities(
    log_prior: np.ndarray, log_likelihood: np.ndarray, floor: float
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 6 in log space, then the probability floor: returns (P_{k+1}(H_i), its log), each (n, 8).

    ``log_prior`` is log P_k(H_i), ``log_likelihood`` is log f(Y_{k+1} | M_i, Y_0..Y_k). The row
    maximum is subtracted before exp (log-sum-exp), so exp(-D/2) cannot underflow to 0/0 for the
    large Mahalanobis distances a fault gives; the normalisation by the denominator of eq. 6 and
    the floor are then :func:`floor_normalise`.
    """
    log_post = _columns(log_prior) + _columns(log_likelihood)  # log of the numerator of eq. 6, (8, n)
    log_post -= np.maximum.reduce(log_post, axis=0)  # the largest weight is exp(0) = 1
    w = np.exp(log_post, out=log_post)
    p = np.maximum(w * _floor_scale(_sorted(w), floor), floor)
    return p.T, np.log(p).T
