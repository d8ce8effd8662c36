"""The statistics of layer 2's pairwise tests (paper section 4.1, eqs. 14-18).

How many readings a test takes so that a healthy pair passes with probability P_n, the false-alarm
rate a given count gives, and the test statistics themselves. Scalars or NumPy arrays alike: the
diagnoser (:mod:`coopfdi_env.fdi.cooperative`) and the vectorised campaign tests share them. The
method is described in the docstring of :mod:`coopfdi_env.fdi.cooperative`.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from statistics import NormalDist
from typing import Any

import numpy as np

__all__ = [
    "SAMPLE_MODES",
    "d_p",
    "sample_count",
    "threshold_for_samples",
    "false_alarm_rate",
    "wrap180",
    "angle_mean_deg",
    "sonar_mean_m",
    "sonar_difference",
    "compass_difference",
    "pair_test",
    "chi2_sf",
    "is_flat",
]

SAMPLE_MODES = ("eq14", "paper")
_STD_NORMAL = NormalDist()


# --------------------------------------------------------------------------------------------
# Eqs. 14-18: how many readings, and what false-alarm rate they give
# --------------------------------------------------------------------------------------------


def d_p(p_n: float) -> float:
    """D_P of eq. 17: ``P(|Z| < D_P) = P_n`` for a standard normal Z (3.89 for 99.99 %)."""
    if isinstance(p_n, bool) or not isinstance(p_n, numbers.Real) or not 0.0 < p_n < 1.0:
        raise ValueError(f"p_n: expected a probability in (0, 1), got {p_n!r}")
    return _STD_NORMAL.inv_cdf((1.0 + float(p_n)) / 2.0)


def _mode_variance(sigma_i: float, sigma_j: float, mode: str) -> float:
    """The variance eq. 16 divides: sigma_d^2 (eq. 14) or, for "paper", one sensor's sigma^2."""
    for name, s in (("sigma_i", sigma_i), ("sigma_j", sigma_j)):
        if isinstance(s, bool) or not isinstance(s, numbers.Real) or not math.isfinite(s) or s < 0:
            raise ValueError(f"{name}: expected a finite standard deviation >= 0, got {s!r}")
    if mode == "eq14":
        return sigma_i**2 + sigma_j**2  # eq. 14
    if mode == "paper":
        return max(sigma_i, sigma_j) ** 2
    raise ValueError(f"mode: expected one of {', '.join(SAMPLE_MODES)}, got {mode!r}")


def sample_count(sigma_i: float, sigma_j: float, threshold: float, p_n: float, mode: str | int = "eq14") -> int:
    """Readings per test so that a healthy pair fails with probability ``1 - P_n`` (eq. 16).

    ``mode="eq14"``: ``n = ceil(sigma_d^2 / sigma_n^2)`` with ``sigma_d^2 = sigma_i^2 + sigma_j^2``
    (eq. 14) and ``sigma_n = threshold / D_P`` (eqs. 15-17). ``mode="paper"``: the same with one
    sensor's sigma for sigma_d (the paper's reported counts). An int: that n.
    """
    if isinstance(mode, numbers.Integral) and not isinstance(mode, bool):
        if mode < 1:
            raise ValueError(f"mode: expected an int >= 1, 'eq14' or 'paper', got {mode!r}")
        return int(mode)
    variance = _mode_variance(sigma_i, sigma_j, mode)
    _check_threshold(threshold)
    sigma_n = threshold / d_p(p_n)  # eq. 16
    ratio = variance / sigma_n**2  # eq. 16: n = sigma_d^2 / sigma_n^2
    return max(1, math.ceil(ratio - 1e-9))


def threshold_for_samples(sigma_i: float, sigma_j: float, n: int, p_n: float, mode: str = "eq14") -> float:
    """Eq. 18: the threshold that keeps the false-alarm rate ``1 - P_n`` with only n readings."""
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
        raise ValueError(f"n: expected an int >= 1, got {n!r}")
    return math.sqrt(_mode_variance(sigma_i, sigma_j, mode)) * d_p(p_n) / math.sqrt(n)


def false_alarm_rate(sigma_i: float, sigma_j: float, threshold: float, n: int) -> float:
    """Predicted P(healthy pair fails) = ``2 (1 - Phi(D_TH / (sigma_d / sqrt n)))``, sigma_d of eq. 14."""
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
        raise ValueError(f"n: expected an int >= 1, got {n!r}")
    _check_threshold(threshold)
    sigma_t = math.sqrt(_mode_variance(sigma_i, sigma_j, "eq14") / n)
    if sigma_t == 0.0:
        return 0.0
    return math.erfc(threshold / sigma_t / math.sqrt(2.0))  # = 2 (1 - Phi(threshold / sigma_t))


def _check_threshold(threshold: float) -> None:
    if (
        isinstance(threshold, bool)
        or not isinstance(threshold, numbers.Real)
        or not math.isfinite(threshold)
        or threshold <= 0
    ):
        raise ValueError(f"threshold: expected a finite value > 0, got {threshold!r}")


# --------------------------------------------------------------------------------------------
# The pairwise tests. Scalars or NumPy arrays alike: the class and the vectorised tests share them.
# --------------------------------------------------------------------------------------------


def wrap180(angle_deg: Any) -> Any:
    """Wrap degrees into [-180, 180)."""
    return (angle_deg + 180.0) % 360.0 - 180.0


def angle_mean_deg(angles_deg: Any, axis: int = -1) -> Any:
    """Mean of headings along ``axis``, in [0, 360), safe across the 0/360 seam.

    Averages the wrapped deviations from the first reading, then adds that reading back: exact
    for readings that spread over less than 180 deg, which n readings of one heading do.
    """
    a = np.asarray(angles_deg, dtype=float)
    ref = np.take(a, [0], axis=axis)
    mean = np.squeeze(ref, axis=axis) + np.mean(wrap180(a - ref), axis=axis)
    mean = mean % 360.0
    return float(mean) if np.ndim(mean) == 0 else mean


def sonar_mean_m(distances_m: Any, axis: int = -1) -> Any:
    """Mean of sonar readings along ``axis``."""
    mean = np.mean(np.asarray(distances_m, dtype=float), axis=axis)
    return float(mean) if np.ndim(mean) == 0 else mean


def sonar_difference(mean_i_m: Any, mean_j_m: Any) -> Any:
    """Sonar test statistic: i's mean distance to j minus j's mean distance to i, m."""
    return mean_i_m - mean_j_m


def compass_difference(heading_i_deg: Any, bearing_i_deg: Any, heading_j_deg: Any, bearing_j_deg: Any) -> Any:
    """Compass test statistic, deg: world direction i->j minus direction j->i minus 180, wrapped.

    ``h + b`` is the world direction in which a robot sees its peer (its heading plus its camera
    bearing, counter-clockwise positive). For healthy sensors the two directions differ by 180
    deg; the result estimates ``delta_i - delta_j``, compass error of i minus that of j.
    """
    return wrap180(heading_i_deg + bearing_i_deg - heading_j_deg - bearing_j_deg - 180.0)


def pair_test(difference: Any, threshold: float) -> Any:
    """True where the pair passes (``|difference| <= threshold``), False where a fault is detected."""
    return np.abs(difference) <= threshold


def chi2_sf(stat: float, dof: int) -> float:
    """P(X >= stat) for X ~ chi-square(dof), in closed form (dof is an integer).

    Even dof: ``exp(-x) sum_{i < dof/2} x^i / i!``; odd dof: ``erfc(sqrt x)`` plus
    ``exp(-x) sum_{i=1}^{(dof-1)/2} x^(i-1/2) / Gamma(i+1/2)``, with ``x = stat / 2``.
    """
    if stat <= 0.0:
        return 1.0
    x = stat / 2.0
    log_x = math.log(x)
    if dof % 2 == 0:
        total = math.fsum(math.exp(i * log_x - math.lgamma(i + 1.0) - x) for i in range(dof // 2))
    else:
        total = math.erfc(math.sqrt(x)) + math.fsum(
            math.exp((i - 0.5) * log_x - math.lgamma(i + 0.5) - x) for i in range(1, (dof - 1) // 2 + 1)
        )
    return min(1.0, total)


def is_flat(values: Sequence[float], sigma: float, alpha: float, angular: bool) -> bool:
    """True when readings spread far less than noise of std ``sigma`` allows (a stuck sensor).

    Chi-square test of ``sum (x - mean)^2 / sigma^2`` with n - 1 degrees of freedom: a healthy
    sensor is called flat with probability ``alpha``.
    """
    n = len(values)
    if n < 2 or sigma <= 0.0:
        return False
    if angular:
        ref = values[0]
        values = [wrap180(v - ref) for v in values]
    mean = math.fsum(values) / n
    stat = math.fsum((v - mean) ** 2 for v in values) / sigma**2
    return 1.0 - chi2_sf(stat, n - 1) < alpha
