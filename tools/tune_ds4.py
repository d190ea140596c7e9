#!/usr/bin/env python3
"""Tune Diagnosis system 4 (chapter 6) by the procedure of 4.1.2, on tuning seeds only.

1. Drives on DS4's TUNING seeds (100-199; the campaign's seeds 0-9 and 600+ are
   evaluation seeds), simulated once with the map machine (cached, --cache): fault-free,
   FTP75 four times back to back (7 499 s) and the highway twice (10 801 s) on each of
   --free-seeds (100-109), as long as the long drives DS4 is judged on; faulty, FTP75 and
   the whole highway (5 400 s) with each chapter 6 fault (-3 %, -3 %, -1 %) at 400 s on
   each of --seeds (100-102).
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
   drives without the right DTC, a right diagnosis named alone for less than 1.5 dwells
   on some drive, an estimate more than 5 % off, mean detection time): a false isolation
   is worse than a late one, and a confirmation at the edge of the dwell is fragile.

    python tools/tune_ds4.py [--seeds 100-102] [--free-seeds 100-109] [--bus-timing real]
                             [--cache DIR] [--simulate-only | --shipped] [--write]

--shipped prints, for the shipped calibration, 4.1.2's checks per fault-free tuning drive
(E{|r|}/nu and max T/J per test) and the faulty drives' counts; the search prints the
same table for the chosen setting.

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
# Faulty drives: each built-in cycle once, whole (FTP75 1 874 s, highway 5 400 s).
# Fault-free drives: as long as the long drives DS4 is judged on (4 x FTP75, the highway
# twice), on more seeds than the faulty ones: the largest fault-free T grows with the
# length of a drive and its tail shows only over many drives (docs/tuning.md "J and the
# length of a drive"; three 2 400 s highway cuts gave a J that 2 of 10 whole fault-free
# highway drives of the evaluation crossed).
FREE = {"4xftp75": ("ftp75", 4), "2xhighway": ("highway", 2)}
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
# "Through the bus"): Ts/sqrt(3) (a request up to one period behind), Ts, 2 Ts; 0 (none)
# isolated 0 of 18 faulty tuning drives through the bus in every setting (docs/ch6.md)
TS = 0.0125
SKEW_GRID = (TS / math.sqrt(3.0), TS, 2 * TS)
# samples a single fault must be diagnosed alone to become a DTC: diagnosis.ds4.debounce (30 s)
DEBOUNCE = 2400
# a setting whose right single fault is named alone for less than this many dwells on
# some faulty tuning drive ranks below one that is not: on the highway f_em_R is
# confirmed at one transient only ("Slow on the highway", docs/ch6.md), and at 1.23
# dwells on the tuning drives one of ten evaluation drives (seed 619, now spent) missed
# the dwell by 0.2 s
DWELL_MARGIN = 1.5
COLS = ["t", "T_em_req", "w_em_sens", "U_b_sens_a", "T_em_sens", "I_b_sens"]


def parse_seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",")]


def repeated(name: str, times: int) -> pd.DataFrame:
    """The cycle ``name`` driven ``times`` times back to back, 1 s apart at each joint
    (bench/bench_long_drives.py's drives)."""
    from hybridiag.sim import load_cycle

    c = load_cycle(name)
    period = float(c["time_s"].iloc[-1] - c["time_s"].iloc[0]) + 1.0
    parts = [c.assign(time_s=c["time_s"] - c["time_s"].iloc[0] + i * period) for i in range(times)]
    return pd.concat(parts, ignore_index=True)


def _sim(job):
    drive, seed, fault, bus, cache = job
    via = "" if bus is None else f"_bus{bus}"
    path = Path(cache) / f"{drive}_{seed}_{fault or 'none'}{via}.parquet"
    if not path.exists():
        from hybridiag.sim.simulate import simulate

        cycle = repeated(*FREE[drive]) if drive in FREE else drive
        faults = [f"{fault}={FAULTS[fault]}@{T0}"] if fault else []
        d = simulate(cycle, faults=faults, seed=seed, machine="map")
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


def _runs(alarms: np.ndarray):
    """(starts, lengths, who) of the runs of the single fault named by Table 6.1's
    isolation (who: index into FAULTS, -1 while no single fault is named)."""
    names = list(FAULTS)
    cand = np.ones((len(alarms), 3), dtype=bool)
    for f_i, f in enumerate(names):
        for j in range(3):
            if j not in SIGNATURE[f]:
                cand[:, f_i] &= ~alarms[:, j]  # an alarmed test outside f's signature rules f out
    cand &= alarms.any(axis=1)[:, None]
    alone = cand.sum(axis=1) == 1
    who = np.where(alone, np.argmax(cand, axis=1), -1)  # the single fault named, or -1
    starts = np.flatnonzero(np.r_[True, who[1:] != who[:-1]])
    lengths = np.diff(np.r_[starts, len(who)])
    return starts, lengths, who[starts]


def first_dtc(alarms: np.ndarray):
    """The first fault confirmed by Table 6.1 isolation and the debounce, or None: the
    first run of one fault named alone DEBOUNCE samples long."""
    for n, w in zip(*_runs(alarms)[1:]):
        if w >= 0 and n >= DEBOUNCE:
            return list(FAULTS)[w]
    return None


def dwell_margin(alarms: np.ndarray, fault: str) -> float:
    """The longest run of ``fault`` named alone, in units of the dwell (>= 1: confirmed)."""
    _, lengths, who = _runs(alarms)
    mine = lengths[who == list(FAULTS).index(fault)]
    return float(mine.max()) / DEBOUNCE if mine.size else 0.0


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


_RUNS: dict = {}  # (Q, tau_r, skew_c) -> observer residuals and estimates of every drive


def evaluate(drives: dict, Q: tuple, tau_r: float, quantile: float | None, skew_c: float | None = None,
             nu: np.ndarray | None = None, J: np.ndarray | None = None):
    """One setting over every tuning drive; nu and J from the fault-free drives unless
    given (in units of the estimate: the C residual is 100 x these)."""
    from hybridiag.observers import run_observers

    c = calib(Q, tau_r, None, skew_c)
    key = (tuple(Q), tau_r, skew_c)
    if key not in _RUNS:
        _RUNS.clear()  # one setting's residuals at a time: the long drives are large
        _RUNS[key] = ({k: run_observers(df, calib=c) for k, df in drives.items()},
                      {k: active(df, c) for k, df in drives.items()})
    res, act = _RUNS[key]
    ff = [(k, r, act[k]) for k, (r, x) in res.items() if k[2] is None]
    if nu is None:
        allff = np.concatenate([r[a] for _, r, a in ff])
        nu = np.quantile(np.abs(allff), quantile, axis=0)
    # 4.1.2: E{s} = E{|r|} - nu < 0, as a mean per fault-free tuning drive
    means = {k[:2]: np.abs(r[a]).mean(axis=0) for k, r, a in ff}
    mean_abs = np.max(list(means.values()), axis=0)
    tmax = {k[:2]: np.array([_cusum_1(np.where(a, np.abs(r[:, j]) - nu[j], 0.0)).max() for j in range(3)])
            for k, r, a in ff}
    Tmax = np.max(list(tmax.values()), axis=0)
    if J is None:
        J = MARGIN * np.maximum(Tmax, nu * 80.0)  # at least 1 s worth of nu
    missed = wrong = wrong_dtc = false_dtc = 0
    det, est_err, margin = [], [], {}
    for key, (r, x) in res.items():
        f = key[2]
        if f is None:
            continue
        k0 = int(round(T0 / 0.0125))
        a = act[key]
        alarms = np.column_stack([_cusum_1(np.where(a, np.abs(r[:, j]) - nu[j], 0.0)) > J[j]
                                  for j in range(3)])
        dtc = first_dtc(alarms)
        margin[key] = dwell_margin(alarms, f)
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
            "per_drive": {k: (means[k], tmax[k]) for k in means}, "margin": margin,
            "missed": missed, "wrong": wrong, "wrong_dtc": wrong_dtc, "false_dtc": false_dtc,
            "det_mean": float(np.mean(det)) if det else math.inf,
            "est_err_max": float(np.max(est_err)) if est_err else 0.0}


def write(best: dict, seeds: list[int], free_seeds: list[int], bus: str | None = None) -> None:
    text = PARAMS.read_text()
    via = f", through the bus with {bus} timing" if bus else ""
    tag = (f"tuned by tools/tune_ds4.py (4.1.2 procedure, fault-free 4xFTP75 + 2xhighway seeds "
           f"{free_seeds[0]}-{free_seeds[-1]}, faulty FTP75 + highway seeds {seeds[0]}-{seeds[-1]}{via})")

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
            f"{tag}: nu = q{best['q']} of fault-free lagged |r| (E|r| < nu on every fault-free "
            f"drive), J = {MARGIN:g} x max fault-free T; r in % of the parameter", section="[diagnosis.ds4]")
    PARAMS.write_text(text)
    subprocess.run([sys.executable, str(ROOT / "tools" / "gen_ds4_calib.py")], check=True)
    subprocess.run([sys.executable, str(ROOT / "tools" / "gen_calib.py")], check=True)


def rank(e: dict) -> tuple:
    """Step 4's order: DTCs of another fault; missed + wrong alarms + drives without the
    right DTC; a confirmation with less than DWELL_MARGIN dwells to spare on some faulty
    drive; an estimate more than 5 % off; the mean detection time."""
    return (e["false_dtc"], e["missed"] + e["wrong"] + e["wrong_dtc"],
            min(e["margin"].values()) < DWELL_MARGIN, e["est_err_max"] > 0.05, e["det_mean"])


def drive_table(e: dict) -> str:
    """4.1.2's two fault-free checks per tuning drive at one setting: E{|r|}/nu (the mean
    rule, below 1) and the largest T / J (below 1, 1/MARGIN at the drive that set J)."""
    lines = ["| drive | seed | E{|r|}/nu T1, T2, T3 | max T/J T1, T2, T3 |", "|---|---|---|---|"]
    for (drive, seed), (m, t) in sorted(e["per_drive"].items()):
        lines.append(f"| {drive} | {seed} | {', '.join(f'{x:.2f}' for x in m / e['nu'])} | "
                     f"{', '.join(f'{x:.2f}' for x in t / e['J'])} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="100-102", help="seeds of the faulty drives")
    ap.add_argument("--free-seeds", default="100-109",
                    help="seeds of the fault-free drives (4 x FTP75 and the highway twice)")
    ap.add_argument("--cache", default=str(CACHE), help="directory of the simulated drives")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--write", action="store_true")
    ap.add_argument("--simulate-only", action="store_true", help="fill the cache and stop")
    ap.add_argument("--shipped", action="store_true",
                    help="no search: the per-drive checks of the shipped calibration")
    ap.add_argument("--bus-timing", choices=("real", "burst", "none"), default="none",
                    help="tune on the drives as the ECU samples them from the CAN bus with this "
                         "timing (nodes.plant.sample_drive: frames + the C sampler); none: the "
                         "plant's samples (default)")
    a = ap.parse_args(argv)
    bus = None if a.bus_timing == "none" else a.bus_timing
    seeds, free_seeds = parse_seeds(a.seeds), parse_seeds(a.free_seeds)
    if min(seeds + free_seeds) < 100 or max(seeds + free_seeds) > 199:
        raise SystemExit("tune_ds4: DS4's tuning seeds are 100-199 (0-9 and 600+ are evaluation seeds)")
    Path(a.cache).mkdir(parents=True, exist_ok=True)
    jobs = [(d, s, None, bus, a.cache) for d in FREE for s in free_seeds]
    jobs += [(c, s, f, bus, a.cache) for c in CYCLES for s in seeds for f in FAULTS]
    with ProcessPoolExecutor(a.jobs) as ex:
        paths = dict(ex.map(_sim, jobs))
    if a.simulate_only:
        return 0
    drives = {k: pd.read_parquet(p) for k, p in paths.items()}
    if a.shipped:
        from hybridiag.params import load

        d4, obs = load()["diagnosis"]["ds4"], load()["observers"]
        e = evaluate(drives, tuple(obs["Q"]), obs["tau_r"], None, obs["skew_c"],
                     nu=np.array([d4[f"t{j + 1}"]["nu"] for j in range(3)]) / 100.0,
                     J=np.array([d4[f"t{j + 1}"]["J"] for j in range(3)]) / 100.0)
        print(drive_table(e))
        print(f"faulty drives: missed {e['missed']} wrong {e['wrong']} wrong DTC {e['wrong_dtc']} "
              f"(another fault {e['false_dtc']}) det {e['det_mean']:.1f} s")
        print("longest run of the right single fault / dwell: " + ", ".join(
            f"{c} {s} {f} {m:.2f}" for (c, s, f), m in sorted(e["margin"].items())))
        return 0
    rows = []
    for sk, Q, tau, q in itertools.product(SKEW_GRID, Q_GRID, TAU_GRID, QUANTILES):
        e = evaluate(drives, (Q, Q, Q), tau, q, sk)
        rows.append(e)
        print(f"skew_c {1e3 * sk:4.1f} ms Q {Q:.0e} tau_r {tau:4.1f} q {q}: "
              f"missed {e['missed']:2d} wrong {e['wrong']:2d} "
              f"wrong DTC {e['wrong_dtc']:2d} (another fault {e['false_dtc']:2d}) "
              f"det {e['det_mean']:6.1f} s  est err max {100 * e['est_err_max']:.1f} %  "
              f"max mean|r|/nu {np.max(e['mean_abs_r_free'] / e['nu']):.2f}  "
              f"dwell margin {min(e['margin'].values()):.2f}", flush=True)
    rows = [e for e in rows if e["mean_rule"]]
    if not rows:
        raise SystemExit("tune_ds4: no candidate nu exceeds the mean |r| of every fault-free tuning drive")
    best = min(rows, key=rank)
    print(f"best: skew_c {1e3 * best['skew_c']:.2f} ms Q {best['Q'][0]:.0e} tau_r {best['tau_r']} "
          f"q {best['q']} nu {best['nu']} J {best['J']} "
          f"max fault-free T {best['Tmax_free']} max fault-free mean |r| {best['mean_abs_r_free']}")
    print(drive_table(best))
    if a.write:
        write(best, seeds, free_seeds, bus)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
