"""Loads the cffi build of the C core: ``hybridiag._hdcore`` (float) or ``_hdcore_d`` (double).

The one place that imports the compiled module, so that the runtime, the calibration
and the CAN sampler share it without importing each other.
"""

from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
from pathlib import Path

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


def load_core_file(path: Path | str):
    """(ffi, lib) of a core compiled elsewhere (hybridiag._build_core.build): a build
    with other systems, for ``Diagnoser(system, core=...)``."""
    path = Path(path)
    name = path.name.split(".")[0]
    loader = importlib.machinery.ExtensionFileLoader(name, str(path))
    spec = importlib.util.spec_from_file_location(name, str(path), loader=loader)
    if spec is None:
        raise InputError(f"{path}: not a compiled core")
    try:
        mod = importlib.util.module_from_spec(spec)
        loader.exec_module(mod)
    except ImportError as e:
        raise InputError(f"{path}: not a loadable core: {e}") from None
    return mod.ffi, mod.lib
