#!/usr/bin/env python3
"""Record, or compare against a record, every verdict of every diagnosis system on noisy
faulty FTP75 runs: the check that a refactoring of the C core changed no behaviour.

For each fault of Table 4.1 (plus the DS3 sensor pair), FTP75 with noise (seed 0) and
the fault at 400 s is simulated once, and every system runs on it. The record holds the
columns r, T, Tn, valid, alarm of every test and diag, dtc of every system, as the
Diagnoser returns them (r/T/Tn are the core's float values widened to double, so
equality is bit equality of the core's float).

usage: bench/verdicts_identical.py record FILE.npz
       bench/verdicts_identical.py compare FILE.npz     (exit 1 on any difference)
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from hybridiag.sim.simulate import simulate  # noqa: E402

from hybridiag import Diagnoser  # noqa: E402

FAULTS = ("f_em_ka", "f_em_R", "f_pe", "f_b_sc", "f_em_U_sens", "f_b_U_sens_a", "f_b_U_sens_b",
          "f_gb_w_sens")
SYSTEMS = ("ds1", "ds2", "ds3")  # the systems of the record (fixed: a record is history)


def verdicts() -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for fault in FAULTS:
        df = simulate("ftp75", faults=[f"{fault}@400"], seed=0, noise=True)
        for s in SYSTEMS:
            res = Diagnoser(s).run(df)
            for c in res.columns:
                if c == "t":
                    continue
                v = res[c].to_numpy()
                out[f"{fault}/{c}"] = v.astype(str) if v.dtype == object or v.dtype.kind in "OUT" else v
    return out


def main(argv: list[str]) -> int:
    if len(argv) != 2 or argv[0] not in ("record", "compare"):
        print(__doc__.strip().splitlines()[-2].strip())
        return 2
    mode, path = argv
    now = verdicts()
    if mode == "record":
        np.savez_compressed(path, **now)
        print(f"recorded {len(now)} columns in {path}")
        return 0
    with np.load(path) as ref:
        keys = set(ref.files)
        bad = sorted(keys ^ set(now))
        for k in sorted(keys & set(now)):
            a, b = ref[k], now[k]
            if a.dtype.kind == "f":
                bits = b.astype(np.float64).view(np.uint64)
                same = a.shape == b.shape and np.array_equal(a.view(np.uint64), bits)
            else:
                same = a.shape == b.shape and np.array_equal(a, b.astype(a.dtype))
            if not same:
                bad.append(k)
    if bad:
        print(f"{len(bad)} of {len(keys)} columns differ:")
        with np.load(path) as ref:
            for k in bad:
                if k not in ref.files or k not in now:
                    print(f"  {k}: only in {'the record' if k in ref.files else 'this run'}")
                elif ref[k].dtype.kind == "f":
                    d = np.abs(ref[k] - now[k].astype(np.float64))
                    scale = np.maximum(np.abs(ref[k]), 1e-30)
                    print(f"  {k}: {np.count_nonzero(d)} samples, max |diff| {d.max():.3g}, "
                          f"max relative {np.max(d / scale):.3g}")
                else:
                    print(f"  {k}: {np.count_nonzero(ref[k] != now[k].astype(ref[k].dtype))} samples")
        return 1
    print(f"all {len(keys)} columns bit-identical "
          f"({len(FAULTS)} faulty noisy FTP75 runs x {len(SYSTEMS)} systems)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
