"""Python access to the C core's calibration (``hd_calib``, csrc/hd_calib.h).

The default calibration is generated from params.toml (tools/gen_calib.py) and lives in
the C library as a const struct. For tuning (4.1.2: choose nu and J from fault-free
runs) a caller can run a :class:`hybridiag.Diagnoser` with a modified copy instead of
regenerating C: ``Diagnoser("ds3", calib={"cusum": {"t6": {"nu": 400, "J": 20000}}})``.
The final values belong in params.toml, with their origin.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .errors import InputError


def _fields(ffi) -> list[str]:
    """The numeric fields (the pointer to DS4's map and observers is not one)."""
    return [name for name, f in ffi.typeof("hd_calib").fields if f.type.kind != "pointer"]


def as_dict(ffi, cal) -> dict[str, Any]:
    """The calibration behind the cdata pointer ``cal`` as plain Python values."""
    out: dict[str, Any] = {}
    for name in _fields(ffi):
        v = getattr(cal, name)
        if name == "cusum":
            out[name] = [[{"nu": float(c.nu), "J": float(c.J)} for c in row] for row in v]
        elif name == "w_gb_min":
            out[name] = [[float(x) for x in row] for row in v]
        elif isinstance(v, (int, float)):
            out[name] = v
        else:
            out[name] = list(v)
    return out


def default(precision: str = "float") -> dict[str, Any]:
    """The default calibration (generated from params.toml) as a dict."""
    from ._core import load_core

    ffi, lib = load_core(precision)
    return as_dict(ffi, lib.hd_calib_default_ptr())


def build(ffi, lib, system_index: int, overrides: Mapping[str, Any] | None):
    """A new ``hd_calib`` (owned cdata) = the default with ``overrides`` applied.

    overrides: field name -> value (arrays as sequences of the right length), and
    ``"cusum"``: test name ('t1'...) -> {"nu": .., "J": ..} for the system at
    ``system_index`` (0 = ds1); ``"w_gb_min"``: test name -> the regime validity's
    gearbox speed (rad/s, 0 = none) for that system. Unknown names raise InputError; ranges are checked by
    hd_init when the Diagnoser starts.
    """
    cal = ffi.new("hd_calib *")
    cal[0] = lib.hd_calib_default_ptr()[0]
    if not overrides:
        return cal
    if not isinstance(overrides, Mapping):
        raise InputError(f"calib must be a mapping of calibration fields, not {type(overrides).__name__}")
    names = set(_fields(ffi))
    for key, value in overrides.items():
        if key == "cusum":
            if not isinstance(value, Mapping):
                raise InputError("calib['cusum'] must map test names to {'nu': .., 'J': ..}")
            for test, nuj in value.items():
                i = _test_index(test, int(lib.HD_MAX_TESTS))
                if not isinstance(nuj, Mapping) or set(nuj) - {"nu", "J"}:
                    raise InputError(f"calib['cusum'][{test!r}] must be {{'nu': .., 'J': ..}}")
                for q, x in nuj.items():
                    setattr(cal.cusum[system_index][i], q, _number(x, f"cusum.{test}.{q}"))
        elif key == "w_gb_min":
            if not isinstance(value, Mapping):
                raise InputError("calib['w_gb_min'] must map test names to a gearbox speed, rad/s")
            for test, x in value.items():
                cal.w_gb_min[system_index][_test_index(test, int(lib.HD_MAX_TESTS))] = _number(
                    x, f"w_gb_min.{test}")
        elif key in names:
            cur = getattr(cal, key)
            if isinstance(cur, (int, float)):
                setattr(cal, key, _number(value, key) if isinstance(cur, float) else _integer(value, key))
            else:
                seq = list(value) if not isinstance(value, (str, bytes)) else None
                if seq is None or len(seq) != len(cur):
                    raise InputError(f"calib[{key!r}] must be a sequence of {len(cur)} numbers")
                for j, x in enumerate(seq):
                    cur[j] = _number(x, f"{key}[{j}]")
        else:
            raise InputError(f"unknown calibration field {key!r}")
    return cal


def _test_index(test: str, n: int) -> int:
    if isinstance(test, str) and test.startswith("t") and test[1:].isdigit() and 1 <= int(test[1:]) <= n:
        return int(test[1:]) - 1
    raise InputError(f"unknown test {test!r} in calib['cusum']")


def _number(x: Any, what: str) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        raise InputError(f"calibration {what} must be a number, not {x!r}") from None


def _integer(x: Any, what: str) -> int:
    if isinstance(x, bool) or not isinstance(x, int):
        raise InputError(f"calibration {what} must be an integer, not {x!r}")
    return x
