"""Loads the cffi build of the C core: ``hybridiag._hdcore`` (float) or ``_hdcore_d`` (double).

The one place that imports the compiled module, so that the runtime, the calibration
and the CAN sampler share it without importing each other.
"""

from __future__ import annotations

import importlib

from .errors import HybridiagError, InputError

MODULES = {"float": "hybridiag._hdcore", "double": "hybridiag._hdcore_d"}


def load_core(precision: str = "float"):
    """(ffi, lib) of the float or the double build of the C core."""
    if precision not in MODULES:
        raise InputError(f"unknown precision {precision!r} (choose from {', '.join(MODULES)})")
    try:
        mod = importlib.import_module(MODULES[precision])
    except ImportError as e:  # pragma: no cover - a broken install
        raise HybridiagError(f"the C core {MODULES[precision]} is not built: {e}") from None
    return mod.ffi, mod.lib
