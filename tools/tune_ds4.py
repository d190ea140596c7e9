#!/usr/bin/env python3
"""Tune Diagnosis system 4 (chapter 6) by the procedure of 4.1.2, on tuning seeds only.

1. Drives on the TUNING seeds (>= 100; the campaign's seeds 0-9 are evaluation seeds),
   both built-in cycles, fault-free and with each chapter 6 fault (-3 %, -3 %, -1 %) at
   400 s, simulated once with the map machine (cached under out/ds4_tune/).
2. For each candidate observer setting (process noise Q per observer, lag tau_r of the
   residual, skew_c: the rms timing error of the request against the sensors, taken as
   measurement noise, docs/ch6.md "Through the bus") the C observers run over every
   drive (hybridiag.observers).
3. Per test: nu = the QUANTILE of the fault-free lagged |r| over the samples where the
   test is valid, J = MARGIN x the largest fault-free CUSUM T of the tuning drives. The
   CUSUM holds while the test is invalid, as the runtime's does. 4.1.2's rule E{s} =
   E{|r|} - nu < 0 is checked as a mean per fault-free tuning drive: a candidate with
   E{|r|} >= nu on any of them is rejected (docs/tuning.md).
4. Candidates are ranked on the faulty tuning drives by (DTCs of another fault than the
   drive's, then missed signature alarms + non-signature alarms at the end of the drive +
   drives without the right DTC, an estimate more than 5 % off, mean detection time): a
   false isolation is worse than a late one.

    python tools/tune_ds4.py [--seeds 100-102] [--bus-timing real] [--write]

--bus-timing real|burst tunes on what the ECU samples from the bus (each drive's frames
with that timing, senders on their own clocks from the seed, through the C sampler), as
tools/tune_cusum.py does; none: the plant's own samples.

--write puts the chosen skew_c, Q, tau_r ([observers]), nu and J ([diagnosis.ds4], in % as the
C residual is 100 x the change of the estimate) into hybridiag/data/params.toml and
regenerates the C calibration (tools/gen_ds4_calib.py, tools/gen_calib.py).
"""

from __future__ import annotations

import argparse
import itertools
import math
import re
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
PARAMS = ROOT / "hybridiag" / "data" / "params.toml"
CACHE = ROOT / "out" / "ds4_tune"
CYCLES = ("ftp75", "highway")
# the highway drive is cut to its first 2400 s for tuning: 2 cores shared by many jobs
# make the full 5400 s drive ~1 min of simulation each; 2000 s after the onset is
# still 5x the longest wrong single-fault diagnosis seen
DURATION = {"ftp75": None, "highway": 2400.0}
FAULTS = {"f_em_k": -0.03, "f_em_R": -0.03, "f_pe": -0.01}  # 6.6
SIGNATURE = {  # Table 6.1: tests (0-based) that react to each fault
    "f_em_k": (1, 2), "f_em_R": (0, 2), "f_pe": (0, 1),
}
T0 = 400.0
QUANTILES = (0.99, 0.999)
MARGIN = 2.0
Q_GRID = (1e-10, 3e-10, 1e-9)
TAU_GRID = (1.0, 2.0, 5.0)
# rms timing error of the request against the sensors, s ([observers] skew_c, docs/ch6.md
# "Through the bus"): 0 (none), Ts/sqrt(3) (a request up to one period behind), Ts, 2 Ts
TS = 0.0125
SKEW_GRID = (0.0, TS / math.sqrt(3.0), TS, 2 * TS)
# samples a single fault must be diagnosed alone to become a DTC: diagnosis.ds4.debounce (30 s)
DEBOUNCE = 2400
COLS = ["t", "T_em_req", "w_em_sens", "U_b_sens_a", "T_em_sens", "I_b_sens"]


def parse_seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",")]


def _sim(job):
    cycle, seed, fault, bus = job
    dur = DURATION[cycle]
    via = "" if bus is None else f"_bus{bus}"
    path = CACHE / f"{cycle}{'' if dur is None else f'_{dur:g}s'}_{seed}_{fault or 'none'}{via}.parquet"
    if not path.exists():
        from hybridiag.sim.simulate import simulate

        faults = [f"{fault}={FAULTS[fault]}@{T0}"] if fault else []
        d = simulate(cycle, faults=faults, seed=seed, machine="map", duration=dur)
        if bus is not None:  # as the ECU samples it: frames with this timing, the C sampler
            from hybridiag.nodes.plant import sample_drive

            d = sample_drive(d, seed, bus)
        d[COLS].to_parquet(path)
    return job[:3], path


def active(df: pd.DataFrame, c) -> np.ndarray:
    """Samples where DS4's tests are valid and their CUSUM updates (csrc/hd_ds4.c): every
    input present, U_b_sens_a >= U_b_min and |w_em_sens| >= w_min."""
    x = df[["T_em_req", "w_em_sens", "U_b_sens_a", "T_em_sens", "I_b_sens"]].to_numpy(dtype=float)
    ok = np.all(np.isfinite(x), axis=1)
    with np.errstate(invalid="ignore"):
        return ok & (x[:, 2] >= float(c.U_b_min)) & (np.abs(x[:, 1]) >= float(c.w_min))


def _cusum_1(a: np.ndarray) -> np.ndarray:
    """Page's T = max(0, T + a) in closed form: T_n = S_n - min(0, min_{m<=n} S_m)."""
    S = np.cumsum(a)
    return S - np.minimum.accumulate(np.minimum(S, 0.0))


def first_dtc(alarms: np.ndarray):
    """The first fault confirmed by Table 6.1 isolation and the debounce, or None."""
    names = list(FAULTS)
    cand = np.ones((len(alarms), 3), dtype=bool)
    for f_i, f in enumerate(names):
        for j in range(3):
            if j not in SIGNATURE[f]:
                cand[:, f_i] &= ~alarms[:, j]  # an alarmed test outside f's signature rules f out
    cand &= alarms.any(axis=1)[:, None]
    alone = cand.sum(axis=1) == 1
    who = np.argmax(cand, axis=1)
    run = 0
    for i in range(len(alarms)):
        same = i > 0 and alone[i - 1] and who[i] == who[i - 1]
        run = run + 1 if alone[i] and same else (1 if alone[i] else 0)
        if run >= DEBOUNCE:
            return names[who[i]]
    return None


def calib(Q: tuple, tau_r: float, base_lib, skew_c: float | None = None):
    from hybridiag._core import load_core

    ffi, lib = load_core("float")
    c = ffi.new("hd_ds4_calib *")
    ffi.memmove(c, lib.hd_ds4_calib_default_ptr(), ffi.sizeof("hd_ds4_calib"))
    for j in range(3):
        c.Q[j] = Q[j]
    c.a_r = math.exp(-0.0125 / tau_r) if tau_r > 0 else 0.0
    if skew_c is not None:
        c.skew_c = skew_c / TS
    return c


def evaluate(drives: dict, Q: tuple, tau_r: float, quantile: float, skew_c: float | None = None):
    from hybridiag.observers import run_observers

    c = calib(Q, tau_r, None, skew_c)
    res = {key: run_observers(df, calib=c) for key, df in drives.items()}
    act = {key: active(df, c) for key, df in drives.items()}
    ff = [(r, act[k]) for k, (r, x) in res.items() if k[2] is None]
    allff = np.concatenate([r[a] for r, a in ff])
    nu = np.quantile(np.abs(allff), quantile, axis=0)
    # 4.1.2: E{s} = E{|r|} - nu < 0, as a mean per fault-free tuning drive
    mean_abs = np.max([np.abs(r[a]).mean(axis=0) for r, a in ff], axis=0)
    Tmax = np.zeros(3)
    for r, a in ff:
        for j in range(3):
            Tmax[j] = max(Tmax[j], _cusum_1(np.where(a, np.abs(r[:, j]) - nu[j], 0.0)).max())
    J = MARGIN * np.maximum(Tmax, nu * 80.0)  # at least 1 s worth of nu
    missed = wrong = wrong_dtc = false_dtc = 0
    det, est_err = [], []
    for key, (r, x) in res.items():
        f = key[2]
        if f is None:
            continue
        k0 = int(round(T0 / 0.0125))
        a = act[key]
        alarms = np.column_stack([_cusum_1(np.where(a, np.abs(r[:, j]) - nu[j], 0.0)) > J[j]
                                  for j in range(3)])
        dtc = first_dtc(alarms)
        wrong_dtc += int(dtc != f)
        false_dtc += int(dtc is not None and dtc != f)  # another fault confirmed: a false isolation
        for j in range(3):
            alarm = alarms[:, j]
            if j in SIGNATURE[f]:
                hit = np.flatnonzero(alarm[k0:])
                if len(hit) == 0:
                    missed += 1
                else:
                    det.append(hit[0] * 0.0125)
            else:
                wrong += int(alarm[-80 * 60:].any())  # still alarmed in the last minute
        jf = list(FAULTS).index(f)
        est_err.append(abs(x[-1, jf] - FAULTS[f]) / abs(FAULTS[f]))
    return {"Q": Q, "tau_r": tau_r, "q": quantile, "skew_c": float(c.skew_c) * TS, "nu": nu, "J": J,
            "mean_abs_r_free": mean_abs, "mean_rule": bool(np.all(nu > mean_abs)), "Tmax_free": Tmax,
            "missed": missed, "wrong": wrong, "wrong_dtc": wrong_dtc, "false_dtc": false_dtc,
            "det_mean": float(np.mean(det)) if det else math.inf,
            "est_err_max": float(np.max(est_err))}


def write(best: dict, seeds: list[int], bus: str | None = None) -> None:
    text = PARAMS.read_text()
    via = f", through the bus with {bus} timing" if bus else ""
    tag = f"tuned by tools/tune_ds4.py (4.1.2 procedure, seeds {seeds[0]}-{seeds[-1]}, both cycles{via})"

    def sub(key, value, unit, origin, section="[observers]"):
        nonlocal text
        pat = re.compile(rf"^{key} = \{{.*\}}$", re.M)
        if not pat.search(text[text.index(section):]):
            raise SystemExit(f"tune_ds4: {key} not found in {section}")
        start = text.index(section)
        head, tail = text[:start], text[start:]
        tail = pat.sub(f'{key} = {{ {value}, unit = "{unit}", origin = "{origin}" }}', tail, count=1)
        text = head + tail

    sub("skew_c", f"value = {best['skew_c']:.4g}", "s",
        "departure: rms timing error of T_em_req against the sensors, as measurement noise of "
        "the observers (docs/ch6.md 'Through the bus'); " + tag)
    sub("Q", f"value = [{', '.join(f'{q:.3g}' for q in best['Q'])}]", "1/sample", tag)
    sub("tau_r", f"value = {best['tau_r']}", "s",
        "departure: lag on r (6.29) before the CUSUM (docs/ch6.md); " + tag)
    for j in range(3):
        # the C residual is 100 x the change of the estimate (% of the parameter)
        sub(f"t{j + 1}", f"nu = {100 * best['nu'][j]:.4g}, J = {100 * best['J'][j]:.4g}", "%",
            f"{tag}: nu = q{best['q']} of fault-free lagged |r|, J = {MARGIN:g} x max fault-free T; "
            "r in % of the parameter", section="[diagnosis.ds4]")
    PARAMS.write_text(text)
    subprocess.run([sys.executable, str(ROOT / "tools" / "gen_ds4_calib.py")], check=True)
    subprocess.run([sys.executable, str(ROOT / "tools" / "gen_calib.py")], check=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="100-102")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--write", action="store_true")
    ap.add_argument("--bus-timing", choices=("real", "burst", "none"), default="none",
                    help="tune on the drives as the ECU samples them from the CAN bus with this "
                         "timing (nodes.plant.sample_drive: frames + the C sampler); none: the "
                         "plant's samples (default)")
    a = ap.parse_args(argv)
    bus = None if a.bus_timing == "none" else a.bus_timing
    seeds = parse_seeds(a.seeds)
    if min(seeds) < 100:
        raise SystemExit("tune_ds4: tuning seeds start at 100 (0-9 are evaluation seeds)")
    CACHE.mkdir(parents=True, exist_ok=True)
    jobs = [(c, s, f, bus) for c in CYCLES for s in seeds for f in (None, *FAULTS)]
    with ProcessPoolExecutor(a.jobs) as ex:
        paths = dict(ex.map(_sim, jobs))
    drives = {k: pd.read_parquet(p) for k, p in paths.items()}
    rows = []
    for sk, Q, tau, q in itertools.product(SKEW_GRID, Q_GRID, TAU_GRID, QUANTILES):
        e = evaluate(drives, (Q, Q, Q), tau, q, sk)
        rows.append(e)
        print(f"skew_c {1e3 * sk:4.1f} ms Q {Q:.0e} tau_r {tau:4.1f} q {q}: "
              f"missed {e['missed']:2d} wrong {e['wrong']:2d} "
              f"wrong DTC {e['wrong_dtc']:2d} (another fault {e['false_dtc']:2d}) "
              f"det {e['det_mean']:6.1f} s  est err max {100 * e['est_err_max']:.1f} %  "
              f"max mean|r|/nu {np.max(e['mean_abs_r_free'] / e['nu']):.2f}", flush=True)
    rows = [e for e in rows if e["mean_rule"]]
    if not rows:
        raise SystemExit("tune_ds4: no candidate nu exceeds the mean |r| of every fault-free tuning drive")
    best = min(rows, key=lambda e: (e["false_dtc"], e["missed"] + e["wrong"] + e["wrong_dtc"],
                                    e["est_err_max"] > 0.05, e["det_mean"]))
    print(f"best: skew_c {1e3 * best['skew_c']:.2f} ms Q {best['Q'][0]:.0e} tau_r {best['tau_r']} "
          f"q {best['q']} nu {best['nu']} J {best['J']} "
          f"max fault-free T {best['Tmax_free']} max fault-free mean |r| {best['mean_abs_r_free']}")
    if a.write:
        write(best, seeds, bus)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
