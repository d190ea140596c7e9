"""Convert public drive cycles of NREL's FASTSim (Apache-2.0) into the project's CSV form.

FASTSim's cycle files (``fastsim/resources/cycles/*.csv`` in its wheel) have the columns
cycSecs, cycMps, cycGrade[, cycRoadType], at 1 s, some with a UTF-8 byte-order mark.
The project's form is ``time_s,speed_mps[,grade]`` (sim/cycle.py), speed to 0.1 mm/s and
grade to 1e-5, as highway_hills.csv. Which rows become which cycle is fixed here, so
the files in sim/cycles/ can be rebuilt from the same wheel:

- ``longhaul.csv``: longHaulDriveCycle.csv from second 9636 (the one after the last
  second of highway_hills.csv, which is seconds 4235-9635 of the same trip) to one
  minute after the truck last stops; the 8.4 h it then stands parked are left out.
- ``wltc.csv``: wltc_3b.csv, the WLTC class 3b cycle (1800 s, no grade).

    python tools/convert_cycles.py FASTSIM_CYCLES_DIR [--check]

--check compares the conversion with the files in sim/cycles/ and fails on a difference.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "sim" / "cycles"
HIGHWAY_FIRST, HIGHWAY_LAST = 4235, 9635  # highway_hills.csv within longHaulDriveCycle.csv
PARKED_KEEP_S = 60


def _read(path: Path) -> pd.DataFrame:
    df = pd.read_csv(path, encoding="utf-8-sig")
    if not (np.diff(df["cycSecs"].to_numpy()) == 1).all():
        raise SystemExit(f"{path}: not a 1 s cycle")
    return df


def _form(df: pd.DataFrame, grade: bool) -> str:
    t = df["cycSecs"].to_numpy() - int(df["cycSecs"].iloc[0])
    out = pd.DataFrame({"time_s": t, "speed_mps": np.round(df["cycMps"].to_numpy(), 4)})
    if grade:
        out["grade"] = np.round(df["cycGrade"].to_numpy(), 5)
    return out.to_csv(index=False, lineterminator="\n", float_format="%.6g")


def longhaul(src: Path) -> str:
    df = _read(src / "longHaulDriveCycle.csv")
    rest = df.iloc[HIGHWAY_LAST + 1:]
    moving = np.flatnonzero(rest["cycMps"].to_numpy() > 0)
    return _form(rest.iloc[: moving[-1] + 1 + PARKED_KEEP_S], grade=True)


def wltc(src: Path) -> str:
    df = _read(src / "wltc_3b.csv")
    if df["cycGrade"].abs().max() != 0:
        raise SystemExit("wltc_3b.csv: expected no grade")
    return _form(df, grade=False)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("src", type=Path, help="FASTSim's resources/cycles directory")
    ap.add_argument("--check", action="store_true")
    a = ap.parse_args(argv)
    bad = 0
    for name, text in (("longhaul.csv", longhaul(a.src)), ("wltc.csv", wltc(a.src))):
        path = OUT / name
        if a.check:
            same = path.is_file() and path.read_text() == text
            print(f"{name}: {'same' if same else 'DIFFERS'}")
            bad += not same
        else:
            path.write_text(text)
            print(f"wrote {path.relative_to(ROOT)} ({text.count(chr(10)) - 1} rows)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
