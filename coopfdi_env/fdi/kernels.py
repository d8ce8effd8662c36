"""The FDI layers' linear algebra, with no BLAS or LAPACK: every sum in a fixed order.

A BLAS product's last bits depend on the kernel the library picks for the CPU (and on the
environment, e.g. ``OPENBLAS_CORETYPE``) and on its thread count; the numbers here depend on
neither. Each entry is a sum of IEEE products taken left to right, as written.

* :func:`product` ``(M, v, columns, starts)``: ``M @ v`` for a matrix M (r, k) and columns v (k, n), a
  numba kernel. ``out[i, c] = M[i, j0] v[j0, c] + M[i, j1] v[j1, c] + ...`` over the columns
  j0 < j1 < ... that the pattern ``(columns, starts)`` lists for row i, in that order; :func:`sparsity`
  gives the pattern of a matrix or a stack of them (the columns that are not zero), so the terms left out
  are those that would add +-0. No fastmath: the compiler may vectorise across the columns c,
  not reorder or fuse the sum, so a column's numbers do not depend on the other columns.
  ``NUMBA_DISABLE_JIT=1`` runs the same code as Python, with the same result bit for bit.
* :func:`mm`, :func:`tr`, :func:`inv3`, :func:`cholesky3`, :func:`inv_lower3`: stacks of small
  matrices (..., 3, 3), elementwise NumPy in a fixed order; for tables built once per bank or
  detector.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types

__all__ = ["product", "sparsity", "mm", "tr", "inv3", "cholesky3", "inv_lower3"]

_MATRIX = types.Array(types.float64, 2, "C", readonly=True)  # accepts writeable C arrays too
_INDEX = types.Array(types.int64, 1, "C", readonly=True)


def sparsity(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pattern of the matrix M (r, k), or of a stack of them (..., r, k), for :func:`product`:
    ``(columns, starts)``, int64, where row i's columns are ``columns[starts[i] : starts[i + 1]]``,
    ascending, the j with ``M[..., i, j] != 0`` for some matrix of the stack. Read-only arrays."""
    nonzero = (np.asarray(M) != 0).reshape(-1, *np.shape(M)[-2:]).any(axis=0)
    columns = np.ascontiguousarray(np.nonzero(nonzero)[1], dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(nonzero.sum(axis=1))]).astype(np.int64)
    columns.flags.writeable = starts.flags.writeable = False
    return columns, starts


@njit(types.float64[:, ::1](_MATRIX, _MATRIX, _INDEX, _INDEX), cache=True)
def product(M, v, columns, starts):
    """``M @ v``, (r, k) by (k, n) -> a new (r, n) array, over the pattern ``(columns, starts)`` of
    :func:`sparsity` (of M, or of a stack that holds M); float64, C-contiguous. See the module
    docstring for the order of the sums."""
    rows = M.shape[0]
    n = v.shape[1]
    out = np.zeros((rows, n))
    for i in range(rows):
        o = out[i]
        for p in range(starts[i], starts[i + 1]):
            j = columns[p]
            m = M[i, j]
            vj = v[j]
            for c in range(n):
                o[c] += m * vj[c]
    return out


def tr(a: np.ndarray) -> np.ndarray:
    """The transpose of each matrix of a stack (..., m, p) -> (..., p, m), a view."""
    return np.swapaxes(a, -1, -2)


def mm(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for stacks (..., m, k) and (..., k, p), broadcast: ``out[..., i, j] = a[..., i, 0] b[..., 0, j]
    + a[..., i, 1] b[..., 1, j] + ...``, summed in order of the inner index."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    out = a[..., :, 0, None] * b[..., None, 0, :]
    for k in range(1, a.shape[-1]):
        out = out + a[..., :, k, None] * b[..., None, k, :]
    return out


def inv3(a: np.ndarray) -> np.ndarray:
    """The inverse of each 3 x 3 matrix of a stack (..., 3, 3): the adjugate over the determinant
    (expanded along the first row). A singular matrix gives inf or NaN, not an error."""
    a = np.asarray(a, dtype=float)
    a00, a01, a02 = a[..., 0, 0], a[..., 0, 1], a[..., 0, 2]
    a10, a11, a12 = a[..., 1, 0], a[..., 1, 1], a[..., 1, 2]
    a20, a21, a22 = a[..., 2, 0], a[..., 2, 1], a[..., 2, 2]
    c00 = a11 * a22 - a12 * a21  # cofactors of the first row
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    adj = np.empty(a.shape)
    adj[..., 0, 0], adj[..., 0, 1], adj[..., 0, 2] = c00, a02 * a21 - a01 * a22, a01 * a12 - a02 * a11
    adj[..., 1, 0], adj[..., 1, 1], adj[..., 1, 2] = c01, a00 * a22 - a02 * a20, a02 * a10 - a00 * a12
    adj[..., 2, 0], adj[..., 2, 1], adj[..., 2, 2] = c02, a01 * a20 - a00 * a21, a00 * a11 - a01 * a10
    return adj / det[..., None, None]


def cholesky3(s: np.ndarray) -> np.ndarray:
    """The lower Cholesky factor L of each symmetric positive definite 3 x 3 matrix of a stack,
    ``s = L L'`` (the lower triangle of ``s`` is read). Not positive definite: NaN, not an error."""
    s = np.asarray(s, dtype=float)
    L = np.zeros(s.shape)
    l00 = np.sqrt(s[..., 0, 0])
    l10 = s[..., 1, 0] / l00
    l20 = s[..., 2, 0] / l00
    l11 = np.sqrt(s[..., 1, 1] - l10 * l10)
    l21 = (s[..., 2, 1] - l20 * l10) / l11
    l22 = np.sqrt(s[..., 2, 2] - l20 * l20 - l21 * l21)
    L[..., 0, 0], L[..., 1, 0], L[..., 2, 0] = l00, l10, l20
    L[..., 1, 1], L[..., 2, 1], L[..., 2, 2] = l11, l21, l22
    return L


def inv_lower3(L: np.ndarray) -> np.ndarray:
    """The inverse of each lower-triangular 3 x 3 matrix of a stack (..., 3, 3), lower triangular
    too (forward substitution; the upper triangle of ``L`` is not read)."""
    L = np.asarray(L, dtype=float)
    W = np.zeros(L.shape)
    w00 = 1.0 / L[..., 0, 0]
    w11 = 1.0 / L[..., 1, 1]
    w22 = 1.0 / L[..., 2, 2]
    w10 = -(L[..., 1, 0] * w00) * w11
    w21 = -(L[..., 2, 1] * w11) * w22
    w20 = -(L[..., 2, 0] * w00 + L[..., 2, 1] * w10) * w22
    W[..., 0, 0], W[..., 1, 0], W[..., 2, 0] = w00, w10, w20
    W[..., 1, 1], W[..., 2, 1], W[..., 2, 2] = w11, w21, w22
    return W
