#!/usr/bin/env python3
"""The campaign of ds2i and ds4 on their plant's samples and through the bus, from one
simulation per drive.

    nice -n 10 python bench/bench_ch6_campaign.py simulate [--seeds 0-9] [--cycles ftp75,highway]
    python bench/bench_ch6_campaign.py diagnose [--seeds 0-9] [--cycles ftp75,highway]

`simulate` runs the jobs of `hybridiag campaign --systems ds2i,ds4` (hybridiag.campaign.plan:
every fault of each system at 400 s with its size, fault-free drives, the DC machine for
ds2i and the map machine for ds4) and keeps, per drive, the diagnosis inputs of the
plant's own samples and of the same drive's CAN frames with real bus timing through the
C sampler (nodes.plant.sample_drive, senders' clocks from the seed), under
out/ch6_eval/. A drive does not depend on any nu, J or observer setting, so the cache
can be made while those are tuned; it never enters a tuning. Inputs are kept as float32,
which the float core reads bit for bit as it reads float64 (`--check` proves it on the
first drive).

`diagnose` runs `hybridiag.campaign.evaluate` on both versions of every drive with the
shipped calibration and writes out/campaign_ch6_none.csv and out/campaign_ch6_real.csv
with `hybridiag.campaign.markdown` of each (the README's tables). Fault-free-only runs
(e.g. the held-out wltc) take `--faults none`.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
CACHE = ROOT / "out" / "ch6_eval"
SYSTEMS = ("ds2i", "ds4")
MODES = ("none", "real")


def parse_seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",")]


def jobs(a):
    from hybridiag.campaign import plan

    faults = a.faults.split(",") if a.faults else None
    return plan(a.systems.split(","), a.cycles.split(","), parse_seeds(a.seeds), faults, a.duration)


def path_of(job, mode: str) -> Path:
    dur = "" if job.duration is None else f"_{job.duration:g}s"
    return CACHE / f"{job.machine}_{job.cycle}{dur}_{job.fault}_{job.seed}_{mode}.parquet"


def sizes_of(job) -> dict:
    from hybridiag import params

    p = params.load()
    return p["faults"]["size_map"] if job.machine == "map" else p["faults"]["size"]


def simulate_one(job) -> float:
    """The drive of one campaign job, as hybridiag.campaign.run_job simulates it."""
    from hybridiag.sim import Fault, simulate

    from hybridiag import params
    from hybridiag.nodes.plant import sample_drive
    from hybridiag.signals import DIAG_INPUTS

    if all(path_of(job, m).exists() for m in MODES):
        return 0.0
    t = time.process_time()
    t0 = float(params.load()["faults"]["size"]["t_onset"])
    faults = [] if job.fault == "none" else [Fault(job.fault, float(sizes_of(job)[job.fault]), t0)]
    df = simulate(job.cycle, faults=faults, seed=job.seed, noise=True, duration=job.duration,
                  machine=job.machine)
    for mode in MODES:
        d = df if mode == "none" else sample_drive(df, job.seed, mode)
        keep = pd.DataFrame({"t": d["t"].to_numpy(dtype=np.float64)})
        for c in DIAG_INPUTS:
            if c in d:
                keep[c] = d[c].to_numpy(dtype=np.float32)
        keep.to_parquet(path_of(job, mode), compression="zstd")
    return time.process_time() - t


def diagnose(job, mode: str) -> list[dict]:
    from hybridiag import params
    from hybridiag.campaign import evaluate
    from hybridiag.runtime import Diagnoser

    t0 = float(params.load()["faults"]["size"]["t_onset"])
    df = pd.read_parquet(path_of(job, mode))
    rows = []
    for system in job.systems:
        d = Diagnoser(system)
        v = d.run(df)
        size = float(sizes_of(job)[job.fault]) if job.fault != "none" else math.nan
        row = evaluate(v, system, job.fault, t0, d.signature, size)
        row.update(cycle=job.cycle, seed=job.seed)
        rows.append(row)
    return rows


def check(job) -> None:
    """The float32 cache gives the verdicts of the float64 drive (plant samples)."""
    from hybridiag.sim import Fault, simulate

    from hybridiag import params
    from hybridiag.runtime import Diagnoser

    t0 = float(params.load()["faults"]["size"]["t_onset"])
    faults = [] if job.fault == "none" else [Fault(job.fault, float(sizes_of(job)[job.fault]), t0)]
    df = simulate(job.cycle, faults=faults, seed=job.seed, noise=True, duration=job.duration,
                  machine=job.machine)
    for system in job.systems:
        a = Diagnoser(system).run(df)
        b = Diagnoser(system).run(pd.read_parquet(path_of(job, "none")))
        cols = [c for c in a.columns if c.startswith(("T_", "r_", "dtc_"))]
        same = all(a[c].equals(b[c]) or np.array_equal(a[c].to_numpy(), b[c].to_numpy(), equal_nan=True)
                   for c in cols)
        print(f"check {system} {job.cycle} {job.fault} seed {job.seed}: float32 cache "
              f"{'identical' if same else 'DIFFERS'} in {len(cols)} columns", flush=True)
        if not same:
            raise SystemExit(1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("simulate", "diagnose"))
    ap.add_argument("--systems", default=",".join(SYSTEMS))
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--cycles", default="ftp75,highway")
    ap.add_argument("--faults", default=None, help="only these faults, e.g. none")
    ap.add_argument("--duration", type=float, default=None, help="only the first S seconds (a trial)")
    ap.add_argument("--check", action="store_true", help="after simulating: cache == float64 drive")
    ap.add_argument("--tag", default="", help="suffix of the output tables")
    a = ap.parse_args(argv)
    js = jobs(a)
    CACHE.mkdir(parents=True, exist_ok=True)
    if a.what == "simulate":
        t = time.time()
        for i, j in enumerate(js):
            cpu = simulate_one(j)
            print(f"[{i + 1}/{len(js)}] {j.machine} {j.cycle} {j.fault} seed {j.seed}: {cpu:.0f} s CPU "
                  f"({time.time() - t:.0f} s wall)", flush=True)
        if a.check:
            check(js[0])
        return 0
    from hybridiag.campaign import COLUMNS, markdown

    missing = [j for j in js if not all(path_of(j, m).exists() for m in MODES)]
    if missing:
        raise SystemExit(f"{len(missing)} drives not simulated yet (run 'simulate' first)")
    t = time.time()
    for mode in MODES:
        rows = [r for j in js for r in diagnose(j, mode)]
        table = pd.DataFrame(rows, columns=COLUMNS).sort_values(["system", "cycle", "fault", "seed"])
        out = ROOT / "out" / f"campaign_ch6_{mode}{a.tag}.csv"
        table.to_csv(out, index=False)
        print(f"\n## bus timing {mode} ({len(table)} rows, {out.relative_to(ROOT)})\n")
        print(markdown(table))
        free = table[table.fault == "none"]
        print(f"\nfault-free runs with a false alarm: {int((free.false_alarms > 0).sum())} of {len(free)}")
    print(f"\n{time.time() - t:.0f} s wall", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
