"""Argument checks shared by the parameter classes: one message style everywhere.

Each names what it checked (``what``), what was expected and what came, and raises ``TypeError``
for a wrong type and ``ValueError`` for a wrong value.
"""

from __future__ import annotations

import math
import numbers


def real(value, what: str) -> float:
    """A finite real number (bools are refused), as float."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{what}: expected a real number, got {type(value).__name__} {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{what}: expected a finite value, got {value!r}")
    return value


def integer(value, what: str, minimum: int) -> int:
    """An int >= minimum (bools are refused)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{what}: expected an int, got {type(value).__name__} {value!r}")
    if value < minimum:
        raise ValueError(f"{what}: expected an int >= {minimum}, got {value!r}")
    return int(value)
