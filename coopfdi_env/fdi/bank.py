"""A bank of eight Kalman filters per robot and the hypothesis probabilities (paper eqs. 2-10).

``KalmanBank(models, n_robots, backend="numpy")`` runs the eight models of
:func:`coopfdi_env.fdi.models.build_models` for ``n_robots`` robots. Each ``update(y, u)``:

* predicts with the command ``u`` applied during the step (eq. 2),
* updates with the measurement ``y`` that followed (eqs. 3-5; Joseph form, then symmetrised),
* weighs the residual r with the innovation covariance S, D = r' S^-1 r (eq. 8), where r is the
  innovation Y - C X^- (default, Maybeck and Hanlon) or the posterior residual Y - C X (eq. 10 as
  printed), selected by ``BankParams.residual``,
* turns D into log-likelihoods, log f = -(D + log((2 pi)^m |S|)) / 2 (eqs. 7, 9), and the
  posterior probabilities of eq. 6 in log space (log-sum-exp), floored at ``prob_floor`` exactly.

Two backends compute the same numbers:

* ``"numpy"``: one batched update for all robots and models. A, C, Q and R are constant per model,
  so P, S and K follow a recursion that does not depend on the data. It is run once at
  construction until it has converged to machine precision; every robot starts from the same P0
  and reuses that table (then its fixed point), so an update is only state and residual work: one
  stacked matrix product gives the new states and the whitened residuals of all filters.
* ``"filterpy"``: ``n_robots * 8`` :class:`filterpy.kalman.KalmanFilter` objects, the per-filter
  reference that the tests pin the fast path against.

Shapes (n = n_robots, 8 models in ``HYPOTHESES`` order): ``y`` (n, 3) = [phi_dot, w_right,
w_left] in rad/s, ``u`` (n, 2) = commanded [u_right, u_left] in rad/s; ``x`` (n, 8, 3), ``P`` and
``S`` (n, 8, 3, 3), ``log_likelihoods`` and ``probabilities`` (n, 8).

Inputs are checked: NaN is a ``ValueError``; finite values beyond ``+-measurement_clip`` and
``+-inf`` are clipped, so any measurement keeps every number finite.

**The rate channel dropped.** ``drop_rate(rows)`` stops those robots' filters from using phi_dot
(for the rest of their episode, until ``reset``/``reset_rows``): from then on their models'
first row of C is zero and the reading is taken as 0, so it weighs the same (nothing) under every
hypothesis. phi_dot comes from the compass, and a compass found faulty says nothing of the turn
rate. Without it a slip looks like the nominal model and a stuck wheel like its dead encoder; the
bank can still tell both wheels stuck (both encoders at 0) from the rest. The numpy backend's
covariances then follow the recursion of these models from the nominal fixed point (the switch
comes after the table has converged: the filterpy reference, which starts it from its own P,
agrees to machine precision).
"""

from __future__ import annotations

import dataclasses
import numbers

import numpy as np

from .kernels import product, sparsity
from .models import N_HYPOTHESES, ModelSet
from .posterior import floor_normalise, gaussian_log_likelihood, posterior_probabilities
from .riccati import riccati_table

__all__ = [
    "BACKENDS",
    "KalmanBank",
    "NumpyKalmanBank",
    "FilterpyKalmanBank",
    "gaussian_log_likelihood",
    "posterior_probabilities",
    "floor_normalise",
    "row_indices",
]

BACKENDS: tuple[str, ...] = ("numpy", "filterpy")
_DIM_X = 3  # [phi_dot, w1, w2]
_DIM_Z = 3  # the same, measured (eq. 11)
_DIM_U = 2  # commanded [u1, u2]


def row_indices(rows: object, n: int) -> np.ndarray:
    """Robot indices for a partial reset, from a bool mask (n,) or ints in [0, n)."""
    idx = np.asarray(rows)
    if idx.dtype == bool:
        if idx.shape != (n,):
            raise ValueError(f"rows: expected a bool mask of shape ({n},), got shape {idx.shape}")
        return np.flatnonzero(idx)
    if idx.ndim != 1 or idx.dtype.kind not in "iu" or (idx.size and not (0 <= idx.min() and idx.max() < n)):
        raise ValueError(f"rows: expected robot indices in [0, {n}) or a bool mask, got {rows!r}")
    return idx


def _distances(e: np.ndarray) -> np.ndarray:
    """Mahalanobis distances D (n, 8) from the whitened residuals ``e`` (24, n): |e_i|^2 per model (eq. 8).

    Written as sums of squares, not a product with a block matrix, so that a robot's D does not
    depend on the other columns of the call (the batch-of-one guarantee, ``coopfdi_env.sim.arrays``).
    """
    e2 = e * e
    return (e2[0::_DIM_X] + e2[1::_DIM_X] + e2[2::_DIM_X]).T


def _check_n_robots(n_robots: object) -> int:
    if isinstance(n_robots, bool) or not isinstance(n_robots, numbers.Integral):
        raise TypeError(f"n_robots: expected an int, got {type(n_robots).__name__} {n_robots!r}")
    if n_robots < 1:
        raise ValueError(f"n_robots: expected an int >= 1, got {n_robots!r}")
    return int(n_robots)


class KalmanBank:
    """Eight Kalman filters (H0..H7) for each of ``n_robots`` robots, and their probabilities.

    ``KalmanBank(models, n_robots, backend="numpy")`` returns a :class:`NumpyKalmanBank` or a
    :class:`FilterpyKalmanBank`. See the module docstring for the equations and shapes.

    Attributes and properties after ``update``: ``x`` (n, 8, 3) posterior states, ``P`` (n, 8, 3, 3)
    posterior covariances, ``S`` (n, 8, 3, 3) innovation covariances (eq. 5), ``log_likelihoods``
    (n, 8), ``probabilities`` (n, 8), ``steps`` (updates since reset). Properties return fresh or
    read-only arrays. Before the first update S and the log-likelihoods are zeros.
    """

    backend: str = ""

    def __new__(cls, models: ModelSet | None = None, n_robots: int = 3, backend: str = "numpy"):
        # Only a call of KalmanBank itself dispatches on ``backend``; a backend class needs no
        # argument here. copy and pickle make an instance with ``cls.__new__(cls)``, no arguments,
        # then restore its state (``__init__`` still requires ``models``).
        if cls is KalmanBank:
            if not isinstance(backend, str) or backend not in BACKENDS:
                raise ValueError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
            cls = NumpyKalmanBank if backend == "numpy" else FilterpyKalmanBank
        return super().__new__(cls)

    def __init__(self, models: ModelSet, n_robots: int = 3, backend: str | None = None) -> None:
        if backend is not None and backend != self.backend:
            raise ValueError(f"backend: {type(self).__name__} is the {self.backend!r} backend, got {backend!r}")
        if not isinstance(models, ModelSet):
            raise TypeError(f"models: expected a ModelSet (from build_models), got {type(models).__name__}")
        self.models = models
        self.n_robots = _check_n_robots(n_robots)
        self.params = models.params
        self._floor = models.params.prob_floor
        self._clip = models.params.measurement_clip
        self._posterior = models.params.residual == "posterior"
        n = self.n_robots
        self._uy = np.zeros((n, _DIM_U + _DIM_Z))  # [u1, u2, phi_dot, w1, w2], checked and clipped
        self._rate_free = np.zeros(n, dtype=bool)  # the rate channel dropped (drop_rate)
        self._p = np.full((n, N_HYPOTHESES), 1.0 / N_HYPOTHESES)
        self._log_p = np.log(self._p)
        self._loglik = np.zeros((n, N_HYPOTHESES))
        self.steps = 0

    # ---- shared pieces ----------------------------------------------------------------------

    def _initial_state(self, x0: object) -> np.ndarray:
        n = self.n_robots
        if x0 is None:
            return np.zeros((n, N_HYPOTHESES, _DIM_X))
        x0 = np.asarray(x0, dtype=float)
        if x0.shape == (_DIM_X,):
            x0 = np.broadcast_to(x0, (n, N_HYPOTHESES, _DIM_X))
        elif x0.shape == (n, _DIM_X):
            x0 = np.broadcast_to(x0[:, None, :], (n, N_HYPOTHESES, _DIM_X))
        elif x0.shape != (n, N_HYPOTHESES, _DIM_X):
            raise ValueError(f"x0: expected shape (3,), ({n}, 3) or ({n}, {N_HYPOTHESES}, 3), got {x0.shape}")
        if not np.all(np.isfinite(x0)):
            raise ValueError("x0: expected finite values")
        return np.array(x0, dtype=float)

    def _reset_probabilities(self, prior: object) -> None:
        n = self.n_robots
        if prior is None:
            p = np.full((n, N_HYPOTHESES), 1.0 / N_HYPOTHESES)
        else:
            p = np.asarray(prior, dtype=float)
            if p.shape not in ((N_HYPOTHESES,), (n, N_HYPOTHESES)):
                raise ValueError(f"prior: expected shape (8,) or ({n}, 8), got {p.shape}")
            p = np.broadcast_to(p, (n, N_HYPOTHESES))
            if not (np.all(np.isfinite(p)) and np.all(p >= 0) and np.all(p.sum(axis=1) > 0)):
                raise ValueError(
                    f"prior: expected non-negative weights with a positive sum per robot, got {p.tolist()!r}"
                )
            p = floor_normalise(p, self._floor)
        self._p = p
        self._log_p = np.log(p)
        self._loglik = np.zeros((self.n_robots, N_HYPOTHESES))
        self.steps = 0

    def _rows(self, rows: object) -> np.ndarray:
        return row_indices(rows, self.n_robots)

    @property
    def rate_free(self) -> np.ndarray:
        """(n,) bool: the robots whose rate channel is dropped (see the module docstring)."""
        return self._rate_free.copy()

    def drop_rate(self, rows: object) -> None:
        """Stop the robots ``rows`` (indices or a bool mask) from using phi_dot, from their next update
        on, until they are reset (the module docstring); robots already without it are unchanged."""
        rows = self._rows(rows)
        new = rows[~self._rate_free[rows]]
        if new.size:
            self._rate_free[new] = True
            self._dropped(new)

    def _dropped(self, rows: np.ndarray) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def restart_probabilities(self, rows: object, prior: object = None) -> None:
        """The probabilities of robots ``rows`` back to ``prior`` (shape (8,) or None for uniform); their
        filters' states go on."""
        self._reset_rows_probabilities(self._rows(rows), prior)

    def _reset_rows_probabilities(self, rows: np.ndarray, prior: object) -> None:
        fresh = np.full((rows.size, N_HYPOTHESES), 1.0 / N_HYPOTHESES)
        if prior is not None:
            p = np.asarray(prior, dtype=float)
            if p.shape != (N_HYPOTHESES,):
                raise ValueError(f"prior: expected shape (8,) for a partial reset, got {p.shape}")
            if not (np.all(np.isfinite(p)) and np.all(p >= 0) and p.sum() > 0):
                raise ValueError(f"prior: expected non-negative weights with a positive sum, got {p.tolist()!r}")
            fresh = floor_normalise(np.broadcast_to(p, fresh.shape), self._floor)
        self._p = self._p.copy(order="K")  # the array last returned by update stays the caller's
        self._p[rows] = fresh
        self._log_p = np.log(self._p)
        self._loglik = self._loglik.copy()
        self._loglik[rows] = 0.0

    def _check_shapes(self, y: np.ndarray, u: np.ndarray) -> None:
        n = self.n_robots
        if y.shape != (n, _DIM_Z):
            raise ValueError(f"y: expected shape ({n}, {_DIM_Z}) = [phi_dot, w_right, w_left] per robot, got {y.shape}")
        if u.shape != (n, _DIM_U):
            raise ValueError(f"u: expected shape ({n}, {_DIM_U}) = [u_right, u_left] per robot, got {u.shape}")

    def _sanitise(self, uy: np.ndarray) -> np.ndarray:
        """[u, y] rows (n, 5): NaN is a ValueError; +-inf and values beyond +-clip are clipped."""
        if np.isnan(uy).any():
            bad = "u" if np.isnan(uy[:, :_DIM_U]).any() else "y"
            raise ValueError(f"{bad}: expected numbers, got NaN in [u, y] = {uy.tolist()!r}")
        return np.clip(uy, -self._clip, self._clip)

    def _load_inputs(self, y: object, u: object) -> np.ndarray:
        """Check y (n, 3) and u (n, 2); return the (n, 5) rows [u, y], sanitised."""
        y = np.asarray(y, dtype=float)
        u = np.asarray(u, dtype=float)
        self._check_shapes(y, u)
        uy = self._uy
        uy[:, :_DIM_U] = u
        uy[:, _DIM_U:] = y
        if not np.all(np.abs(uy) <= self._clip):
            uy[...] = self._sanitise(uy)
        uy[self._rate_free, _DIM_U] = 0.0  # a dropped rate channel reads nothing
        return uy

    def _finish(self, loglik: np.ndarray) -> np.ndarray:
        """Eq. 6 and the floor; store and return the probabilities."""
        self._loglik = loglik
        self._p, self._log_p = posterior_probabilities(self._log_p, loglik, self._floor)
        self.steps += 1
        return self._p

    # ---- public -----------------------------------------------------------------------------

    def reset(self, x0: object = None, prior: object = None) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def update(self, y: object, u: object) -> np.ndarray:  # pragma: no cover - overridden
        raise NotImplementedError

    @property
    def probabilities(self) -> np.ndarray:
        """P(H_i) per robot, (n, 8); each row sums to 1 and no entry is below ``prob_floor``."""
        return self._p.copy()

    @property
    def log_likelihoods(self) -> np.ndarray:
        """log f(Y | M_i, past) of the last update (eqs. 7, 9), (n, 8)."""
        return self._loglik.copy()


class NumpyKalmanBank(KalmanBank):
    """The batched bank: one product per update for all robots and models.

    Per model and step k the data-independent part is tabulated at construction (eqs. 2-5):

    * P^-_k = A P_{k-1} A' + Q,  S_k = C P^-_k C' + R,  K_k = P^-_k C' S_k^-1,
    * P_k = (I - K_k C) P^-_k (I - K_k C)' + K_k R K_k'  (Joseph form), symmetrised,

    from P_{-1} = P0 until P stops changing (change <= a few machine epsilons); later steps reuse
    the last entry, the fixed point. The update of filter i is then linear in [x_{k-1}, u, y] ::

        x_k = F_k x_{k-1} + G_k u + K_k y,   F_k = (I - K_k C) A,  G_k = (I - K_k C) B
        e   = L_k^-1 r,                       r = y - C x^-  (or y - C x_k),  S_k = L_k L_k'
        D   = |e|^2                                                               (eq. 8)

    All eight models of a robot are one block matrix M_k (48, 29) acting on the column
    v = [x_0 .. x_7, u, y] (29,), and the robots are the columns of v, so one product
    (:func:`coopfdi_env.fdi.kernels.product`) gives every new state and whitened residual. The
    table and the product are written without BLAS or LAPACK, every sum in a fixed order, so the
    numbers do not depend on the BLAS build, its kernel or thread count, nor a robot's on the
    other columns of the call.
    """

    backend = "numpy"

    def __init__(self, models: ModelSet, n_robots: int = 3, backend: str | None = None) -> None:
        super().__init__(models, n_robots, backend)
        self._build_table()
        self._v = np.zeros((N_HYPOTHESES * _DIM_X + _DIM_U + _DIM_Z, self.n_robots))  # columns [x_0..x_7, u, y]
        self._bind_views()
        self.reset()

    _VIEWS = ("_vx", "_vu", "_vy", "_uy_rows", "_uy_abs")
    _TABLES = ("_M", "_M_columns", "_M_starts", "_log_norm", "_S_t", "_P_t", "_K_t")
    _TABLES += tuple(f"_F{name}" for name in _TABLES)  # the rate channel dropped

    def _bind_views(self) -> None:
        nx = N_HYPOTHESES * _DIM_X
        self._vx = self._v[:nx]
        self._vu = self._v[nx : nx + _DIM_U]
        self._vy = self._v[nx + _DIM_U :]
        self._uy_rows = self._v[nx:]  # contiguous (5, n): [u; y]
        self._uy_abs = np.empty_like(self._uy_rows)

    # copy and pickle: a copied view would be an array of its own, and the updates written into it
    # would no longer reach ``_v``; so the views are left out and rebuilt on the copy's ``_v``.
    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k not in self._VIEWS}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind_views()
        for name in self._TABLES:  # copies of the read-only tables come back writeable
            getattr(self, name).flags.writeable = False

    def _build_table(self) -> None:
        m = self.models
        M, S_t, K_t, P_t, log_norm = riccati_table(m, m.P0, self._posterior)
        self.riccati_steps = M.shape[0]  # table length; step >= riccati_steps - 1 uses the fixed point
        self._M = M
        self._M_columns, self._M_starts = sparsity(M)  # the terms of M that are not zero at any step
        self._log_norm = log_norm  # log((2 pi)^m |S|)                            (eq. 9)
        self._S_t, self._P_t, self._K_t = S_t, P_t, K_t
        # the rate channel dropped: the same models with no first row of C, from the fixed point on
        C = np.array(m.C)
        C[:, 0, :] = 0.0
        C.flags.writeable = False
        M, S_t, K_t, P_t, log_norm = riccati_table(dataclasses.replace(m, C=C), P_t[-1], self._posterior)
        self.free_steps = M.shape[0]
        self._F_M = M
        self._F_M_columns, self._F_M_starts = sparsity(M)
        self._F_log_norm = log_norm
        self._F_S_t, self._F_P_t, self._F_K_t = S_t, P_t, K_t
        for name in self._TABLES:
            getattr(self, name).flags.writeable = False

    def reset(self, x0: object = None, prior: object = None) -> None:
        """States to ``x0`` (default zeros; shape (3,), (n, 3) or (n, 8, 3)), P to P0, probabilities to ``prior``.

        ``prior``: None for uniform (1/8 each), or weights of shape (8,) or (n, 8), normalised and
        floored here.
        """
        x0 = self._initial_state(x0)
        self._vx[...] = x0.reshape(self.n_robots, -1).T
        self._reset_probabilities(prior)
        self._row_steps = np.zeros(self.n_robots, dtype=np.int64)  # updates since each robot's reset
        self._ragged = False  # some robots were reset on their own: table indices differ per robot
        self._rate_free[:] = False
        self._free_steps = np.zeros(self.n_robots, dtype=np.int64)  # updates since the rate was dropped

    def reset_rows(self, rows: object, prior: object = None) -> None:
        """Reset only the robots ``rows`` (indices or a bool mask): states to 0, P to P0, probabilities
        to ``prior`` (shape (8,) or None for uniform). The others go on untouched; each robot's filters
        then follow their own step count (a batch of teams whose episodes end at different times)."""
        rows = self._rows(rows)
        self._vx[:, rows] = 0.0
        self._reset_rows_probabilities(rows, prior)
        self._row_steps[rows] = 0
        self._rate_free[rows] = False
        self._free_steps[rows] = 0
        self._ragged = bool(rows.size) and bool((self._row_steps != self._row_steps[0]).any())
        if not self._ragged:
            self.steps = int(self._row_steps[0])

    def _dropped(self, rows: np.ndarray) -> None:
        self._free_steps[rows] = 0

    def update(self, y: object, u: object) -> np.ndarray:
        """One step for every robot: ``y`` (n, 3) measured after ``u`` (n, 2) was applied.

        Returns P(H_i), (n, 8): a new array every step, kept by the bank until the next one (the
        ``probabilities`` property returns a copy).
        """
        n = self.n_robots
        y = np.asarray(y, dtype=float)
        u = np.asarray(u, dtype=float)
        if y.shape != (n, _DIM_Z) or u.shape != (n, _DIM_U):
            self._check_shapes(y, u)
        self._vu[...] = u.T
        self._vy[...] = y.T
        if not np.maximum.reduce(np.abs(self._uy_rows, out=self._uy_abs), axis=None) <= self._clip:  # NaN, inf, huge
            self._uy_rows[...] = self._sanitise(self._uy_rows.T).T
        self._row_steps += 1
        free = self._rate_free
        if free.any():
            self._vy[0, free] = 0.0  # a dropped rate channel reads nothing
            self._free_steps[free] += 1
            return self._finish(self._grouped_loglik())
        if self._ragged:
            return self._finish(self._grouped_loglik())
        k = self.steps if self.steps < self.riccati_steps else self.riccati_steps - 1
        # (48, n): [x_k of the 8 models; e of the 8 models]
        out = product(self._M[k], self._v, self._M_columns, self._M_starts)
        nx = N_HYPOTHESES * _DIM_X
        self._vx[...] = out[:nx]
        e = out[nx:]
        return self._finish(gaussian_log_likelihood(_distances(e), self._log_norm[k]))

    def _grouped_loglik(self) -> np.ndarray:
        """The update when robots are at different table steps, or some have dropped the rate channel:
        one product per group of robots at the same step of the same table (a product's columns do
        not depend on the other columns, so each robot gets the numbers it would get alone)."""
        last = self.riccati_steps - 1
        ks = np.minimum(self._row_steps - 1, last)
        free = self._rate_free
        fks = np.minimum(self._free_steps - 1, self.free_steps - 1)
        nx = N_HYPOTHESES * _DIM_X
        loglik = np.empty((N_HYPOTHESES, self.n_robots)).T  # (n, 8), in the posterior's memory order
        tables = (
            (~free, ks, self._M, self._M_columns, self._M_starts, self._log_norm),
            (free, fks, self._F_M, self._F_M_columns, self._F_M_starts, self._F_log_norm),
        )
        for rows, steps, M, columns, starts, log_norm in tables:
            for k in np.unique(steps[rows]).tolist():
                cols = np.flatnonzero(rows & (steps == k))
                out = product(M[k], np.ascontiguousarray(self._v[:, cols]), columns, starts)
                self._vx[:, cols] = out[:nx]
                loglik[cols] = gaussian_log_likelihood(_distances(out[nx:]), log_norm[k])
        if self._ragged and ks.min() == last:  # every robot at the fixed point: one product again
            self._ragged = False
            self.steps = max(self.steps, last)
        return loglik

    def _table_index(self) -> int | np.ndarray:
        if self._ragged:  # per robot, (n,)
            return np.minimum(self._row_steps, self.riccati_steps) - 1
        return min(self.steps, self.riccati_steps) - 1

    def _per_robot(self, table: np.ndarray, free: np.ndarray, before: np.ndarray) -> np.ndarray:
        """Robot-wise entries of a Riccati table (``free``: the same with the rate channel dropped;
        ``before`` for robots not yet updated), read-only."""
        k = self._table_index()
        if isinstance(k, int) and not self._rate_free.any():
            out = before if k < 0 else table[k]
            return np.broadcast_to(out, (self.n_robots, *out.shape))
        k = np.broadcast_to(k, (self.n_robots,))
        out = np.where((k < 0)[:, None, None, None], before, table[np.maximum(k, 0)])
        fk = np.minimum(self._free_steps, self.free_steps) - 1
        dropped = self._rate_free & (fk >= 0)
        out[dropped] = free[fk[dropped]]
        out.flags.writeable = False
        return out

    @property
    def x(self) -> np.ndarray:
        """Posterior state estimates X_k per robot and model, (n, 8, 3)."""
        return self._vx.T.reshape(self.n_robots, N_HYPOTHESES, _DIM_X).copy()

    @property
    def P(self) -> np.ndarray:
        """Posterior covariances P_k, (n, 8, 3, 3), read-only."""
        return self._per_robot(self._P_t, self._F_P_t, np.broadcast_to(self.models.P0, self._P_t.shape[1:]))

    @property
    def S(self) -> np.ndarray:
        """Innovation covariances S_k of the last update (eq. 5), (n, 8, 3, 3), read-only."""
        return self._per_robot(self._S_t, self._F_S_t, np.zeros(self._S_t.shape[1:]))

    @property
    def K(self) -> np.ndarray:
        """Kalman gains of the last update (eq. 4), (n, 8, 3, 3), read-only."""
        return self._per_robot(self._K_t, self._F_K_t, np.zeros(self._K_t.shape[1:]))


class FilterpyKalmanBank(KalmanBank):
    """The reference bank: one :class:`filterpy.kalman.KalmanFilter` per robot and model.

    filterpy's ``update`` uses the Joseph form already; its P is symmetrised after each update as
    in the batched bank. The log-likelihoods are filterpy's own (``log_likelihood`` for the
    innovation, ``log_likelihood_of(y)`` for the posterior residual; both scipy's multivariate
    normal with S), so they check the batched bank's D and log|S| independently. The
    probabilities go through the same function as the batched bank.
    """

    backend = "filterpy"

    def __init__(self, models: ModelSet, n_robots: int = 3, backend: str | None = None) -> None:
        from filterpy.kalman import KalmanFilter  # the reference needs filterpy; the fast path does not

        super().__init__(models, n_robots, backend)
        m = models
        self._filters: list[list[KalmanFilter]] = []
        for _ in range(self.n_robots):
            row = []
            for i in range(N_HYPOTHESES):
                kf = KalmanFilter(dim_x=_DIM_X, dim_z=_DIM_Z, dim_u=_DIM_U)
                kf.F = np.array(m.A[i])
                kf.B = np.array(m.B[i])
                kf.H = np.array(m.C[i])
                kf.Q = np.array(m.Q[i])
                kf.R = np.array(m.R[i])
                row.append(kf)
            self._filters.append(row)
        self._x = np.zeros((self.n_robots, N_HYPOTHESES, _DIM_X))
        self._P = np.zeros((self.n_robots, N_HYPOTHESES, _DIM_X, _DIM_X))
        self._S = np.zeros_like(self._P)
        self._K = np.zeros_like(self._P)
        self.reset()

    def reset(self, x0: object = None, prior: object = None) -> None:
        """States to ``x0`` (default zeros; shape (3,), (n, 3) or (n, 8, 3)), P to P0, probabilities to ``prior``.

        ``prior``: None for uniform (1/8 each), or weights of shape (8,) or (n, 8), normalised and
        floored here.
        """
        x0 = self._initial_state(x0)
        for r, row in enumerate(self._filters):
            for i, kf in enumerate(row):
                kf.x = x0[r, i].reshape(_DIM_X, 1).copy()
                kf.P = np.array(self.models.P0)
                kf.H = np.array(self.models.C[i])
        self._rate_free[:] = False
        self._x[...] = x0
        self._P[...] = self.models.P0
        self._S[...] = 0.0
        self._K[...] = 0.0
        self._reset_probabilities(prior)

    def reset_rows(self, rows: object, prior: object = None) -> None:
        """Reset only the robots ``rows``; see :meth:`NumpyKalmanBank.reset_rows`."""
        rows = self._rows(rows)
        for r in rows.tolist():
            for i, kf in enumerate(self._filters[r]):
                kf.x = np.zeros((_DIM_X, 1))
                kf.P = np.array(self.models.P0)
                kf.H = np.array(self.models.C[i])
        self._rate_free[rows] = False
        self._x[rows] = 0.0
        self._P[rows] = self.models.P0
        self._S[rows] = 0.0
        self._K[rows] = 0.0
        self._reset_rows_probabilities(rows, prior)

    def _dropped(self, rows: np.ndarray) -> None:
        for r in rows.tolist():
            for kf in self._filters[r]:
                kf.H = np.array(kf.H)
                kf.H[0, :] = 0.0  # phi_dot measures nothing of the state any more

    def update(self, y: object, u: object) -> np.ndarray:
        """One step for every robot: ``y`` (n, 3) measured after ``u`` (n, 2) was applied. Returns P(H_i), (n, 8)."""
        uy = self._load_inputs(y, u)
        loglik = np.zeros((self.n_robots, N_HYPOTHESES))
        for r, row in enumerate(self._filters):
            u_r = uy[r, :_DIM_U].reshape(_DIM_U, 1)
            y_r = uy[r, _DIM_U:].reshape(_DIM_Z, 1)
            for i, kf in enumerate(row):
                kf.predict(u=u_r)  # eq. 2
                kf.update(y_r)  # eqs. 3-5
                kf.P = 0.5 * (kf.P + kf.P.T)
                # eqs. 7-9 by filterpy (scipy's multivariate normal): with the innovation kf.y,
                # or with the posterior residual y - H x (eq. 10), both weighed with S
                loglik[r, i] = kf.log_likelihood_of(y_r) if self._posterior else kf.log_likelihood
                self._x[r, i] = kf.x[:, 0]
                self._P[r, i] = kf.P
                self._S[r, i] = kf.S
                self._K[r, i] = kf.K
        return self._finish(loglik)

    @property
    def x(self) -> np.ndarray:
        return self._x.copy()

    @property
    def P(self) -> np.ndarray:
        return self._P.copy()

    @property
    def S(self) -> np.ndarray:
        return self._S.copy()

    @property
    def K(self) -> np.ndarray:
        return self._K.copy()
