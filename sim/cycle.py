"""Driving cycles: the built-in ones (BUILTIN), any CSV of time, speed and optional grade.

A cycle is a DataFrame with columns ``time_s`` (s, strictly increasing),
``speed_mps`` (m/s, >= 0) and ``grade`` (rise over run, a fraction; 0 when absent).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hybridiag.errors import InputError

CYCLES_DIR = Path(__file__).resolve().parent / "cycles"
# ftp75 and highway are the tuning cycles (tools/tune_cusum.py); longhaul and wltc are
# held out: no offset, threshold or design choice was made on them (cycles/README.md)
BUILTIN = {"ftp75": "ftp75.csv", "highway": "highway_hills.csv",
           "longhaul": "longhaul.csv", "wltc": "wltc.csv"}
TUNING = ("ftp75", "highway")

# accepted header spellings -> canonical column
_ALIASES = {
    "time_s": "time_s", "t": "time_s", "time": "time_s",
    "speed_mps": "speed_mps", "v": "speed_mps", "speed": "speed_mps",
    "grade": "grade",
}


def _check(time: np.ndarray, speed: np.ndarray, grade: np.ndarray, where: str) -> None:
    if time.size < 2:
        raise InputError(f"cycle {where}: needs at least two rows")
    for name, a in (("time_s", time), ("speed_mps", speed), ("grade", grade)):
        if not np.all(np.isfinite(a)):
            raise InputError(f"cycle {where}: column {name} has a non-numeric or non-finite value")
    if np.any(np.diff(time) <= 0):
        i = int(np.argmax(np.diff(time) <= 0)) + 1
        raise InputError(f"cycle {where}: time_s is not strictly increasing (row {i + 1})")
    if np.any(speed < 0):
        raise InputError(f"cycle {where}: negative speed in speed_mps")
    if np.any(np.abs(grade) >= 1.0):
        raise InputError(f"cycle {where}: |grade| >= 1 (grade is a fraction, not per cent)")


def _from_frame(df, where: str):
    import pandas as pd

    cols = {}
    for c in df.columns:
        key = _ALIASES.get(str(c).strip().lower())
        if key is not None and key not in cols:
            cols[key] = c
    for need in ("time_s", "speed_mps"):
        if need not in cols:
            have = ", ".join(map(str, df.columns)) or "none"
            raise InputError(f"cycle {where}: missing column {need} (have {have})")
    out = {}
    for key in ("time_s", "speed_mps", "grade"):
        if key not in cols:
            continue
        s = pd.to_numeric(df[cols[key]], errors="coerce")
        if s.isna().any():
            row = int(np.argmax(s.isna().to_numpy())) + 1
            raise InputError(f"cycle {where}: column {cols[key]} is not numeric (data row {row})")
        out[key] = s.to_numpy(dtype=float)
    if "grade" not in out:
        out["grade"] = np.zeros_like(out["time_s"])
    _check(out["time_s"], out["speed_mps"], out["grade"], where)
    return pd.DataFrame(out)


def load_cycle(spec):
    """The cycle named by ``spec``: a BUILTIN name, a CSV path, or a DataFrame.

    Raises InputError naming the problem for a missing file, a missing column, a
    non-numeric value, a non-increasing time, a negative speed or an empty file.
    """
    import pandas as pd

    if isinstance(spec, pd.DataFrame):
        return _from_frame(spec, "(DataFrame)")
    if not isinstance(spec, (str, Path)):
        raise InputError(f"cycle must be one of {', '.join(BUILTIN)}, a CSV path or a DataFrame, "
                         f"not {type(spec).__name__}")
    name = str(spec)
    if name in BUILTIN:
        path = CYCLES_DIR / BUILTIN[name]
    else:
        path = Path(name)
        if not path.is_file():
            raise InputError(f"cycle {name}: no such file (built-in cycles: {', '.join(BUILTIN)})")
    try:
        df = pd.read_csv(path)
    except pd.errors.EmptyDataError:
        raise InputError(f"cycle {path}: file is empty") from None
    except (pd.errors.ParserError, UnicodeDecodeError) as e:
        raise InputError(f"cycle {path}: not a readable CSV ({str(e).splitlines()[0]})") from None
    if df.empty:
        raise InputError(f"cycle {path}: no data rows")
    return _from_frame(df, str(path))
