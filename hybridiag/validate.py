"""Numeric options checked once, the same way in every command: finite and in range,
or a one-line error that names the option and its range. Nothing is clipped silently."""

from __future__ import annotations

import math

from .errors import InputError


def in_range(value: float, what: str, lo: float, hi: float, *, lo_open: bool = False,
             unit: str = "", zero_ok: bool = False) -> float:
    """``value`` as a float if it is finite and within [lo, hi] ((lo, hi] with
    ``lo_open``; 0 also allowed with ``zero_ok``), else InputError."""
    u = f" {unit}" if unit else ""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a number, not {value!r}") from None
    if zero_ok and x == 0:
        return x
    ok = math.isfinite(x) and (x > lo if lo_open else x >= lo) and x <= hi
    if not ok:
        left = "(" if lo_open else "["
        zero = "0 or " if zero_ok else ""
        raise InputError(f"{what} must be {zero}in {left}{lo:g}, {hi:g}]{u}, not {value}")
    return x


def count(value: int, what: str, lo: int, hi: int) -> int:
    """A whole number within [lo, hi], else InputError."""
    if isinstance(value, bool) or int(value) != value:
        raise InputError(f"{what} must be a whole number, not {value!r}")
    if not lo <= int(value) <= hi:
        raise InputError(f"{what} must be in [{lo}, {hi}], not {value}")
    return int(value)
