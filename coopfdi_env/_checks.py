"""Argument checks shared by the parameter classes: one message style everywhere.

Each names what it checked (``what``), what was expected and what came, and raises ``TypeError``
for a wrong type and ``ValueError`` for a wrong value.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import fields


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


def positive_fields(params, zero_ok: tuple[str, ...] = (), skip: tuple[str, ...] = ()) -> None:
    """Every field of the dataclass ``params`` finite and > 0 (>= 0 for those in ``zero_ok``).

    A field annotated ``int`` must be an int; any other, a real number (bools are refused in both).
    Fields named in ``skip`` are left to the caller's own checks.
    """
    cls = type(params).__name__
    for f in fields(params):
        if f.name in skip:
            continue
        value = getattr(params, f.name)
        kind, what = (numbers.Integral, "an int") if f.type == "int" else (numbers.Real, "a real number")
        if isinstance(value, bool) or not isinstance(value, kind):
            raise TypeError(f"{cls}.{f.name}: expected {what}, got {type(value).__name__} {value!r}")
        zero = f.name in zero_ok
        if not math.isfinite(value) or value < 0 or (value == 0 and not zero):
            raise ValueError(f"{cls}.{f.name}: expected a finite value {'>=' if zero else '>'} 0, got {value!r}")
