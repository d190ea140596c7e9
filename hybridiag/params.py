"""The one parameter source (``hybridiag/data/params.toml``), read once.

Every entry is ``{ value, unit, origin }`` (the per-test CUSUM entries carry ``nu`` and
``J`` instead of ``value``). :func:`load` returns plain nested dicts of values, so that
model code reads ``p["em"]["R_em"]``; :func:`load_raw` keeps units and origins for
documentation and code generation.
"""

from __future__ import annotations

import functools
import sys
from importlib import resources
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from .errors import ParameterError

PARAMS_FILE = Path(str(resources.files("hybridiag") / "data" / "params.toml"))


def load_raw(path: Path | str | None = None) -> dict[str, Any]:
    """The parameter file as parsed TOML, with units and origins."""
    p = Path(path) if path is not None else PARAMS_FILE
    try:
        with open(p, "rb") as f:
            return tomllib.load(f)
    except OSError as e:
        raise ParameterError(f"cannot read parameter file {p}: {e.strerror}") from None
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(f"parameter file {p} is malformed: {e}") from None


def _values(node: Any, where: str) -> Any:
    if isinstance(node, dict):
        if "value" in node:
            return node["value"]
        if "nu" in node and "J" in node:
            return {"nu": float(node["nu"]), "J": float(node["J"])}
        return {k: _values(v, f"{where}.{k}") for k, v in node.items()}
    raise ParameterError(f"parameter {where} has no value/unit/origin entry")


@functools.cache
def _load_cached(path: str) -> dict[str, Any]:
    return _values(load_raw(path), "params")


def load(path: Path | str | None = None) -> dict[str, Any]:
    """Nested dict of parameter values (SI units). Cached; do not mutate the result."""
    return _load_cached(str(Path(path) if path is not None else PARAMS_FILE))
