"""Exact tail bounds for the statistical tests' counts (scipy is not a dependency).

A statistical test asserts a count against a bound that a correct implementation breaks with a
stated probability ``alpha``, from a *predicted* rate (the code's own prediction, or a published
figure of an independent, larger campaign), never from the count measured when the test was
written. The seeds stay fixed, so a test is deterministic; alpha is the chance that seeds chosen
at random would have failed a correct implementation.

``binomial(n, p)``, ``poisson(lam)`` and ``convolve(a, b, ...)`` (a sum of independent counts)
give a :class:`Count`; ``Count.upper(alpha)`` is the smallest u with P(X > u) <= alpha,
``Count.lower(alpha)`` the largest l with P(X < l) <= alpha. For a two-sided interval split
alpha between the two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Count:
    """A distribution on the integers ``offset .. offset + len(pmf) - 1`` (mass outside: below 1e-30)."""

    offset: int
    pmf: np.ndarray

    @property
    def mean(self) -> float:
        return float(np.dot(np.arange(self.offset, self.offset + len(self.pmf)), self.pmf))

    def upper(self, alpha: float) -> int:
        """The smallest u with P(X > u) <= alpha."""
        above = np.concatenate([np.cumsum(self.pmf[::-1])[::-1][1:], [0.0]])  # P(X > offset + i)
        return self.offset + int(np.flatnonzero(above <= alpha)[0])

    def lower(self, alpha: float) -> int:
        """The largest l with P(X < l) <= alpha."""
        below = np.concatenate([[0.0], np.cumsum(self.pmf)[:-1]])  # P(X < offset + i)
        return self.offset + int(np.flatnonzero(below <= alpha)[-1])

    def sf(self, k: int) -> float:
        """P(X >= k)."""
        i = max(0, k - self.offset)
        return float(self.pmf[i:].sum())

    def cdf(self, k: int) -> float:
        """P(X <= k)."""
        i = k - self.offset + 1
        return float(self.pmf[: max(0, i)].sum())


def _window(mean: float, sd: float, lo: int, hi: int) -> tuple[int, int]:
    half = 40.0 * sd + 60.0  # the tails beyond are far below 1e-30
    return max(lo, int(math.floor(mean - half))), min(hi, int(math.ceil(mean + half)))


def binomial(n: int, p: float) -> Count:
    """The number of successes in ``n`` independent trials of probability ``p``."""
    if not 0.0 <= p <= 1.0 or n < 0:
        raise ValueError(f"binomial: expected n >= 0 and p in [0, 1], got n={n!r}, p={p!r}")
    if p in (0.0, 1.0):
        return Count(0 if p == 0.0 else n, np.ones(1))
    lo, hi = _window(n * p, math.sqrt(n * p * (1 - p)), 0, n)
    k = np.arange(lo, hi + 1)
    log_pmf = (
        np.array([math.lgamma(n + 1) - math.lgamma(j + 1) - math.lgamma(n - j + 1) for j in k.tolist()])
        + k * math.log(p)
        + (n - k) * math.log1p(-p)
    )
    return Count(lo, np.exp(log_pmf))


def poisson(lam: float) -> Count:
    """A Poisson count of mean ``lam``."""
    if not lam >= 0.0:
        raise ValueError(f"poisson: expected a mean >= 0, got {lam!r}")
    if lam == 0.0:
        return Count(0, np.ones(1))
    _, hi = _window(lam, math.sqrt(lam), 0, 10**12)
    k = np.arange(0, hi + 1)
    log_pmf = k * math.log(lam) - lam - np.array([math.lgamma(j + 1) for j in k.tolist()])
    return Count(0, np.exp(log_pmf))


def convolve(*counts: Count) -> Count:
    """The sum of independent counts."""
    out = counts[0]
    for c in counts[1:]:
        out = Count(out.offset + c.offset, np.convolve(out.pmf, c.pmf))
    return out
