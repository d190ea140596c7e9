"""Evaluation of Diagnosis system 4 (chapter 6) on the EVALUATION seeds (0-9): every
chapter 6 fault (f_em_k = -0.03, f_em_R = -0.03, f_pe = -0.01, at 400 s) and the
fault-free drive, on FTP75 and the highway, with the map machine. Tuning used seeds
100-102 only (tools/tune_ds4.py).

Per run: the first confirmed DTC and its time after the onset, whether the DTC is the
injected fault alone, the estimate of the matching observer at the end of the drive
and its error relative to the true size, and for fault-free drives any alarm at all.

    python bench/bench_ds4.py [--seeds 0-9] [--cycles ftp75,highway] [--jobs 2]
                              [--highway-duration S] [--out out/ds4_eval.csv]
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
FAULTS = {"f_em_k": -0.03, "f_em_R": -0.03, "f_pe": -0.01}  # 6.6
EST_COL = {"f_em_k": "est_ds4_t1", "f_em_R": "est_ds4_t2", "f_pe": "est_ds4_t3"}
T0 = 400.0


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",")]


def run_one(job) -> dict:
    cycle, seed, fault, duration = job
    from hybridiag.sim.simulate import simulate

    from hybridiag.observers import diagnose_ds4

    faults = [f"{fault}={FAULTS[fault]}@{T0}"] if fault else []
    d = simulate(cycle, faults=faults, seed=seed, machine="map", duration=duration)
    o = diagnose_ds4(d)
    t = o["t"].to_numpy()
    dtc = o["dtc_ds4"].to_numpy()
    row = {"cycle": cycle, "seed": seed, "fault": fault or "none", "duration_s": float(t[-1])}
    alarms = o[[f"alarm_ds4_t{i}" for i in (1, 2, 3)]].to_numpy()
    if fault is None:
        row["false_alarm"] = bool(alarms.any())
        row["first_alarm_s"] = float(t[np.argmax(alarms.any(axis=1))]) if alarms.any() else np.nan
        row["dtc"] = dtc[-1]
        for _f, c in EST_COL.items():
            row[f"max_abs_{c}"] = float(np.abs(o[c]).max())
        return row
    hit = np.flatnonzero(dtc != "")
    row["dtc"] = dtc[-1]
    row["first_dtc"] = dtc[hit[0]] if len(hit) else ""
    row["t_dtc_s"] = float(t[hit[0]] - T0) if len(hit) else np.nan
    row["isolated"] = row["first_dtc"] == fault and dtc[-1] == fault
    pre = alarms[t < T0]
    row["alarm_before_onset"] = bool(pre.any())
    est = float(o[EST_COL[fault]].iloc[-1])
    row["estimate"] = est
    row["est_err_pct"] = 100.0 * abs(est - FAULTS[fault]) / abs(FAULTS[fault])
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--cycles", default="ftp75,highway")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--highway-duration", type=float, default=None,
                    help="cut the highway drive to its first S seconds (default: all 5400 s)")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "ds4_eval.csv")
    a = ap.parse_args(argv)
    jobs = [(c, s, f, a.highway_duration if c == "highway" else None)
            for c in a.cycles.split(",") for s in _seeds(a.seeds) for f in (None, *FAULTS)]
    t = time.perf_counter()
    rows = []
    a.out.parent.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(a.jobs) as ex:
        for row in ex.map(run_one, jobs):
            rows.append(row)
            print(row, flush=True)
            pd.DataFrame(rows).to_csv(a.out, index=False)  # partial results survive
    df = pd.DataFrame(rows)
    print(f"\n{len(df)} runs in {time.perf_counter() - t:.0f} s wall -> {a.out}\n")
    faulty = df[df.fault != "none"]
    ff = df[df.fault == "none"]
    for (cyc, f), g in faulty.groupby(["cycle", "fault"]):
        print(f"{cyc:8s} {f:7s}: isolated {int(g.isolated.sum())}/{len(g)}, DTC after "
              f"{g.t_dtc_s.min():.1f}..{g.t_dtc_s.max():.1f} s, estimate error max "
              f"{g.est_err_pct.max():.1f} %, alarms before onset {int(g.alarm_before_onset.sum())}")
    for cyc, g in ff.groupby("cycle"):
        print(f"{cyc:8s} fault-free: false alarms {int(g.false_alarm.sum())}/{len(g)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
