"""The one parameter source (``hybridiag/data/params.toml``), read once.

Every entry is ``{ value, unit, origin }`` (the per-test CUSUM entries carry ``nu`` and
``J`` instead of ``value``). :func:`load` returns plain nested dicts of values, so that
model code reads ``p["em"]["R_em"]``; :func:`load_raw` keeps units and origins for
documentation and code generation.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path
from typing import Any

from .errors import ParameterError

# the package's folder (what importlib.resources.files gives for a package on disk,
# without importing importlib.resources and zipfile on every process's start)
PACKAGE_DIR = Path(__file__).parent
PARAMS_FILE = PACKAGE_DIR / "data" / "params.toml"


def _tomllib():
    """tomllib (tomli before 3.11), imported when a TOML file is parsed: with the cache
    below a process's start parses none."""
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    return tomllib
_TOML_CACHE_VERSION = 1


def cache_root() -> Path | None:
    """Where hybridiag caches what it parsed (the TOML files, DBC layouts), by content:
    ``$HYBRIDIAG_CACHE``, else ``$XDG_CACHE_HOME/hybridiag`` (``~/.cache/hybridiag``);
    None (no cache) when ``HYBRIDIAG_CACHE`` is ``off`` or ``0``."""
    import os

    root = os.environ.get("HYBRIDIAG_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "hybridiag")
    return None if root in ("0", "off") else Path(root)


def toml_loads(data: bytes) -> dict[str, Any]:
    """``tomllib.loads`` of a file's bytes, from a JSON copy cached by their SHA-256 when
    these bytes were parsed before (tomllib, pure Python, took ~5 ms for params.toml and
    ~15-25 ms in all at a process's start, for the file and the system declarations;
    JSON takes a tenth of a ms). Only documents JSON gives back equal are cached (no
    dates, no NaN); tomllib.TOMLDecodeError and UnicodeDecodeError as tomllib raises them."""
    import hashlib
    import json
    import os

    root = cache_root()
    cache = None
    if root is not None:
        digest = hashlib.sha256(data).hexdigest()
        cache = root / "toml" / f"{digest}.v{_TOML_CACHE_VERSION}.json"
        try:
            got = json.loads(cache.read_text())
            if isinstance(got, dict):
                return got
        except (OSError, ValueError):
            pass
    doc = _tomllib().loads(data.decode("utf-8"))
    if cache is not None:
        try:
            text = json.dumps(doc, allow_nan=False)
            if json.loads(text) == doc:  # written whole, then renamed: never half a file
                cache.parent.mkdir(parents=True, exist_ok=True)
                tmp = cache.with_name(f"{cache.name}.{os.getpid()}.tmp")
                tmp.write_text(text)
                os.replace(tmp, cache)
        except (OSError, TypeError, ValueError):
            pass  # not cached: the next process parses again
    return doc


def load_raw(path: Path | str | None = None) -> dict[str, Any]:
    """The parameter file as parsed TOML, with units and origins."""
    p = Path(path) if path is not None else PARAMS_FILE
    try:
        return toml_loads(p.read_bytes())
    except OSError as e:
        raise ParameterError(f"cannot read parameter file {p}: {e.strerror}") from None
    except ValueError as e:  # tomllib.TOMLDecodeError, UnicodeDecodeError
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
