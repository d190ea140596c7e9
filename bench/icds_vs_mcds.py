#!/usr/bin/env python3
"""MCDS (ds2) against ICDS (ds2i), as Figs 5.2-5.4 of the thesis (5.4.2).

Both systems diagnose the very same drives: FTP75 (and, with --cycles, more), one fault of
Table 4.1 at 400 s or none, on evaluation seeds, with the noise of chapter 5 (power 0.01
on every sensor; --noise table4.2 keeps Table 4.2's). Per system and fault it reports
whether the fault is isolated (named alone by the single-fault diagnosis at the end of
the drive and at some time after the onset), the first detection time, and per dynamic
test (T3, T4) the largest Tn before the onset (false-alarm margin) and after it; and,
for the sensor offset f_em_U_sens, how the ICDS integrator drifts: the mean residual in
successive 200 s windows after the onset.

--cusum ds2i.t3=NU:J,... overrides a calibration (e.g. one tuned by
tools/tune_cusum.py --noise-power 0.01).

usage: python bench/icds_vs_mcds.py [--seeds 0-9] [--cycles ftp75] [--noise ch5|table4.2]
                                    [--cusum SYS.TEST=NU:J,...]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

FAULTS = ("none", "f_em_ka", "f_em_R", "f_pe", "f_b_sc", "f_em_U_sens")
T0 = 400.0


def parse_seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",")]


def drive(cycle: str, fault: str, seed: int, noise: str):
    import copy

    from hybridiag.sim import Fault, simulate

    from hybridiag import params

    p = copy.deepcopy(params.load())
    if noise == "ch5":
        for k in p["sensors"]["noise_power"]:
            p["sensors"]["noise_power"][k] = 0.01  # 5.4.2: "the noise power used in all sensors is 0.01"
    faults = [] if fault == "none" else [Fault(fault, float(p["faults"]["size"][fault]), T0)]
    return simulate(cycle, faults=faults, seed=seed, noise=True, params=p)


def judge(v, system: str, fault: str) -> dict:
    t = v["t"].to_numpy()
    diag = v[f"diag_{system}"].astype(str).to_numpy()
    after = t >= T0
    out = {"isolated_end": diag[-1] == fault, "isolated_ever": bool(np.any(diag[after] == fault)),
           "false_alarm": bool(np.any(diag[~after] != ""))}
    alarms = np.flatnonzero(after & (diag != ""))
    out["detect_s"] = float(t[alarms[0]] - T0) if alarms.size else float("nan")
    for test in ("t3", "t4"):
        tn = v[f"Tn_{system}_{test}"].to_numpy()
        out[f"{test}_Tn_pre"] = float(np.nanmax(tn[~after])) if np.any(~after) else float("nan")
        out[f"{test}_Tn_post"] = float(np.nanmax(tn[after])) if np.any(after) else float("nan")
    return out


def drift(v, system: str, test: str, width: float = 200.0) -> list[float]:
    t = v["t"].to_numpy()
    r = v[f"r_{system}_{test}"].to_numpy()
    ok = v[f"valid_{system}_{test}"].to_numpy(dtype=bool)
    out = []
    for a in np.arange(T0, t[-1], width):
        m = ok & (t >= a) & (t < a + width)
        out.append(float(np.nanmean(r[m])) if m.any() else float("nan"))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-9", help="evaluation seeds (the campaign's 0-9)")
    ap.add_argument("--cycles", default="ftp75")
    ap.add_argument("--noise", choices=("ch5", "table4.2"), default="ch5")
    ap.add_argument("--systems", default="ds2,ds2i")
    ap.add_argument("--cusum", default="", help="SYS.TEST=NU:J,... calibration overrides")
    a = ap.parse_args(argv)
    over: dict[str, dict] = {}
    for item in filter(None, a.cusum.split(",")):
        key, val = item.split("=")
        sys_, test = key.split(".")
        nu, J = (float(x) for x in val.split(":"))
        over.setdefault(sys_, {})[test] = {"nu": nu, "J": J}
    from hybridiag.runtime import Diagnoser

    systems = a.systems.split(",")
    rows = []
    drifts: dict[str, list[list[float]]] = {s: [] for s in systems}
    for cycle in a.cycles.split(","):
        for seed in parse_seeds(a.seeds):
            for fault in FAULTS:
                df = drive(cycle, fault, seed, a.noise)
                for s in systems:
                    v = Diagnoser(s, calib={"cusum": over[s]} if s in over else None).run(df)
                    rows.append({"cycle": cycle, "seed": seed, "fault": fault, "system": s,
                                 **judge(v, s, fault)})
                    if fault == "f_em_U_sens":
                        drifts[s].append(drift(v, s, "t4"))
                print(f"{cycle} seed {seed} {fault} done", file=sys.stderr, flush=True)
    import pandas as pd

    d = pd.DataFrame(rows)
    print(f"noise: {a.noise}; cycles {a.cycles}; seeds {a.seeds}; fault at {T0:.0f} s")
    for s in systems:
        ds = d[d.system == s]
        free = ds[ds.fault == "none"]
        n_false = int(ds.false_alarm.sum())
        print(f"\n{s}: false alarms in {n_false} of {len(ds)} drives (before the onset or fault-free)")
        for f in FAULTS[1:]:
            x = ds[ds.fault == f]
            print(f"  {f:<12} isolated at the end {int(x.isolated_end.sum())}/{len(x)}, ever "
                  f"{int(x.isolated_ever.sum())}/{len(x)}; "
                  f"first detection median {x.detect_s.median():.0f} s; "
                  f"max Tn T3 {x.t3_Tn_post.max():.2f} T4 {x.t4_Tn_post.max():.2f}")
        print(f"  fault-free max Tn: T3 {free.t3_Tn_pre.max():.2f}, T4 {free.t4_Tn_pre.max():.2f}")
        if drifts[s]:
            m = np.nanmean(np.array([x[:min(map(len, drifts[s]))] for x in drifts[s]]), axis=0)
            print("  f_em_U_sens: mean r of T4 per 200 s after the onset: "
                  + ", ".join(f"{x:.3g}" for x in m))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
