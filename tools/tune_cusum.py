"""Tune the CUSUM offsets nu and thresholds J by the thesis's procedure (4.1.2).

    "The first step to decide the design parameters is to study the residual in the
     fault free case. The offset parameter nu is set to be large enough to ensure that
     E{s(t)} < 0 ... After nu is decided, T is studied. The threshold J is set to
     achieve a system that does not alarm when the system is fault free. Tests are
     carried out where faults are induced ... If the diagnosis system lacks in
     performance, the parameters are modified. The fault free case is then analyzed
     again till a satisfactory performance is achieved."

As code, per test:
1. Fault-free drives on the TUNING seeds (never the evaluation seeds 0..9 of the
   campaign): the distribution of |r| over the samples where the CUSUM updates gives
   candidate offsets nu_q = quantile_q(|r|) for q in QUANTILES. A quantile is not a
   mean: 4.1.2's rule E{s} = E{|r|} - nu < 0 is checked as a mean per tuning drive, and
   a candidate with E{|r|} >= nu on any fault-free tuning drive is rejected (else T
   climbs on every long fault-free drive, only slower or faster).
2. For each candidate, J(nu) = MARGIN x the largest T of the fault-free tuning drives
   (never below J_FLOOR_S seconds' worth of nu), so no fault-free tuning drive alarms.
3. Faulty drives (every fault of the system at 400 s, tuning seeds): rank candidates
   by (signature faults this test misses, non-signature faults it alarms on, mean
   detection time of its signature faults) and keep the best.
The residuals do not depend on nu and J, so the drives are simulated and diagnosed
once; each candidate is one more pass of the C core with that calibration.

    python tools/tune_cusum.py [--systems ds1,ds2,ds3] [--seeds 1000-1009] [--bus-timing real]
                               [--tests t7] [--fast] [--write]

--bus-timing real|burst tunes on what the ECU samples from the bus (the plant's frames
with that timing through the C sampler), not on the plant's own samples: with real
timing the senders' skew is part of every fault-free residual.

--write puts the chosen values into hybridiag/data/params.toml (with their origin) and
regenerates the C calibration; docs/tuning.md records a run. --tests t7 tunes (and writes)
only the named tests; the others keep params.toml's values while the candidates are tried.
"""

from __future__ import annotations

import argparse
import math
import re
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
PARAMS = ROOT / "hybridiag" / "data" / "params.toml"
QUANTILES = (0.6, 0.8, 0.9, 0.95, 0.98, 0.99, 0.995, 0.999)
# beyond the largest quantile: offsets for residuals whose fault-free tail is model error
STRETCH = (1.5, 2.5)
MARGIN = 2.0
J_FLOOR_S = 1.0
CYCLES = ("ftp75", "highway")


def parse_seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",")]


def _simulate(args):
    from hybridiag.sim import Fault, simulate

    from hybridiag import params

    cycle, fault, seed, noise_power, bus_timing = args
    p = params.load()
    if noise_power is not None:  # one noise power on every sensor (5.4.2 uses 0.01)
        p["sensors"]["noise_power"] = {k: noise_power for k in p["sensors"]["noise_power"]}
    t0 = float(p["faults"]["size"]["t_onset"])
    faults = [] if fault == "none" else [Fault(fault, float(p["faults"]["size"][fault]), t0)]
    df = simulate(cycle, faults=faults, seed=seed, noise=True, params=p)
    return (cycle, fault, seed), through_bus(df, seed, bus_timing)


def through_bus(df: pd.DataFrame, seed: int, bus_timing: str | None) -> pd.DataFrame:
    """The drive as the ECU samples it from the bus with the given timing (senders on
    their own clocks from ``seed`` for 'real'); None: the plant's own samples, no bus."""
    if bus_timing is None:
        return df
    from hybridiag.nodes.plant import sample_drive

    return sample_drive(df, seed, bus_timing)


# Tests built on (4.7): their CUSUM waits cusum_holdoff seconds after becoming valid.
def _dynamic() -> set[tuple[str, str]]:
    from hybridiag.systems import all_specs

    return {(s.name, t.name) for s in all_specs() for t in s.tests if "dynamic" in t.flags}


DYNAMIC = _dynamic()


def cusum_active(v: pd.DataFrame, system: str, test: str, holdoff_n: int) -> np.ndarray:
    """Samples where the CUSUM updates: the residual is valid and not in the hold-off."""
    valid = v[f"valid_{system}_{test}"].to_numpy(dtype=bool)
    if (system, test) not in DYNAMIC:
        return valid
    # samples since the test last became valid; the first holdoff_n of each run are held
    idx = np.arange(valid.size)
    start = np.where(valid & ~np.concatenate(([False], valid[:-1])), idx, 0)
    start = np.maximum.accumulate(start)
    return valid & (idx - start >= holdoff_n)


def tuned(system: str, cusum: dict[str, tuple[float, float]]):
    """A Diagnoser whose CUSUM offsets and thresholds are overridden: {test: (nu, J)}."""
    from hybridiag.runtime import Diagnoser

    return Diagnoser(system, calib={"cusum": {t: {"nu": nu, "J": J} for t, (nu, J) in cusum.items()}})


def page_T(v: pd.DataFrame, system: str, test: str, holdoff_n: int, nu: float) -> np.ndarray:
    """The CUSUM test quantity of (4.1)-(4.2) from a run's residuals, in numpy: T_k =
    max(0, T_k-1 + |r_k| - nu) over the samples where the CUSUM updates, held elsewhere,
    by Lindley's form T_k = S_k - min(0, min_j<=k S_j) of the partial sums S. The same
    recursion as hd_cusum_update in double instead of the core's float (--fast)."""
    r = np.abs(v[f"r_{system}_{test}"].to_numpy(dtype=float))
    act = cusum_active(v, system, test, holdoff_n) & np.isfinite(r)
    S = np.cumsum(np.where(act, np.minimum(r, 1e30) - nu, 0.0))
    return S - np.minimum(np.minimum.accumulate(S), 0.0)


def first_alarm_after(v: pd.DataFrame, system: str, test: str, t0: float) -> float:
    t = v["t"].to_numpy()
    a = v[f"alarm_{system}_{test}"].to_numpy(dtype=bool) & (t >= t0)
    i = np.flatnonzero(a)
    return float(t[i[0]] - t0) if i.size else math.inf


def tune_system(system: str, drives: dict, Ts: float, holdoff_n: int,
                only: list[str] | None = None, fast: bool = False) -> dict[str, dict]:
    from hybridiag.runtime import Diagnoser

    d0 = Diagnoser(system)
    tests = [t for t in d0.tests if only is None or t in only]
    sig = d0.signature
    free = {k: df for k, df in drives.items() if k[1] == "none"}
    faulty = {k: df for k, df in drives.items() if k[1] in d0.faults}

    # 1. candidate offsets from the fault-free residuals
    base = {k: Diagnoser(system).run(df) for k, df in free.items()}
    fbase = {k: Diagnoser(system).run(df) for k, df in faulty.items()} if fast else {}
    cands: dict[str, list[float]] = {}
    means: dict[str, float] = {}  # the largest mean |r| of a fault-free tuning drive
    for test in tests:
        rs = [np.abs(v[f"r_{system}_{test}"].to_numpy())[cusum_active(v, system, test, holdoff_n)]
              for v in base.values()]
        r = np.concatenate(rs) if rs else np.zeros(0)
        r = r[np.isfinite(r)]
        qs = [float(np.quantile(r, q)) if r.size else 0.0 for q in QUANTILES]
        cands[test] = qs + [qs[-1] * k for k in STRETCH]
        means[test] = max((float(np.mean(x[np.isfinite(x)])) for x in rs if np.isfinite(x).any()),
                          default=0.0)

    # 2.-3. per candidate index: J from the fault-free drives, then the faulty drives
    scores: dict[str, list[tuple]] = {t: [] for t in tests}
    labels = [f"q{q:g}" for q in QUANTILES] + [f"{k:g}x q{QUANTILES[-1]:g}" for k in STRETCH]
    for qi, q in enumerate(labels):
        nus = {t: max(cands[t][qi], 1e-6) for t in tests}
        probe = {t: (nus[t], 1e12) for t in tests}  # the largest J hd_calib accepts: never reached
        Tmax = {t: 0.0 for t in tests}
        for k, df in free.items():
            if fast:
                for t in tests:
                    Tmax[t] = max(Tmax[t], float(page_T(base[k], system, t, holdoff_n, nus[t]).max()))
                continue
            v = tuned(system, probe).run(df)
            for t in tests:
                Tmax[t] = max(Tmax[t], float(np.nanmax(v[f"T_{system}_{t}"].to_numpy())))
        Js = {t: max(MARGIN * Tmax[t], J_FLOOR_S / Ts * nus[t]) for t in tests}
        cal = {t: (nus[t], Js[t]) for t in tests}
        miss = {t: 0 for t in tests}
        leak = {t: 0 for t in tests}
        delays: dict[str, list[float]] = {t: [] for t in tests}
        for key, df in faulty.items():
            fault = key[1]
            if fast:
                v = fbase[key]
                tt = v["t"].to_numpy()
                for t in tests:
                    i = np.flatnonzero((page_T(v, system, t, holdoff_n, nus[t]) > Js[t]) & (tt >= 400.0))
                    v[f"alarm_{system}_{t}"] = False
                    if i.size:
                        v.loc[v.index[i[0]], f"alarm_{system}_{t}"] = True
            else:
                v = tuned(system, cal).run(df)
            for t in tests:
                ta = first_alarm_after(v, system, t, 400.0)
                if sig.loc[t, fault]:
                    if math.isinf(ta):
                        miss[t] += 1
                    else:
                        delays[t].append(ta)
                elif math.isfinite(ta):
                    leak[t] += 1
        for t in tests:
            if not nus[t] > means[t]:  # 4.1.2: E{s} = E{|r|} - nu < 0 on every tuning drive
                continue
            mean = float(np.mean(delays[t])) if delays[t] else math.inf
            scores[t].append((miss[t], leak[t], mean, q, nus[t], Js[t], Tmax[t]))

    chosen = {}
    for t in tests:
        if not scores[t]:
            raise SystemExit(f"{system} {t}: no candidate nu exceeds the mean |r| {means[t]:.4g} "
                             "of every fault-free tuning drive")
        best = min(scores[t], key=lambda s: (s[0], s[1], s[2]))
        miss, leak, mean, q, nu, J, Tmax = best
        chosen[t] = {"nu": nu, "J": J, "nu_from": q, "miss": miss, "leak": leak, "mean_delay": mean,
                     "Tmax_free": Tmax, "mean_abs_r_free": means[t]}
    return chosen


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def write_params(results: dict[str, dict[str, dict]], seeds: list[int], bus: str | None = None) -> None:
    text = PARAMS.read_text()
    via = f", through the bus with {bus} timing" if bus else ""
    for system, tests in results.items():
        for test, c in tests.items():
            origin = (f"retuned 4.1.2 (tools/tune_cusum.py, seeds {seeds[0]}-{seeds[-1]}, both cycles{via}): "
                      f"nu = {c['nu_from']} of fault-free |r|, J = {MARGIN:g} x max fault-free T")
            pat = re.compile(rf"(\[diagnosis\.{system}\][^\[]*?^){test} = \{{[^\n]*\}}", re.M | re.S)
            unit = re.search(rf"\[diagnosis\.{system}\][^\[]*?^{test} = \{{[^\n]*unit = \"([^\"]*)\"",
                             text, re.M | re.S)
            u = unit.group(1) if unit else "-"
            nu, J = _fmt(c["nu"]), _fmt(c["J"])
            line = f'{test} = {{ nu = {nu}, J = {J}, unit = "{u}", origin = "{origin}" }}'
            text, n = pat.subn(lambda m, line=line: m.group(1) + line, text, count=1)
            if n != 1:
                raise SystemExit(f"cannot find {system}.{test} in {PARAMS}")
    PARAMS.write_text(text)
    subprocess.run([sys.executable, str(ROOT / "tools" / "gen_calib.py")], check=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--systems", default="ds1,ds2,ds3")
    ap.add_argument("--seeds", default="1000-1009", help="fault-free tuning seeds (never 0-9)")
    ap.add_argument("--faulty-seeds", default="1000")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--tests", default=None, help="only these tests (comma list), e.g. t7")
    ap.add_argument("--fast", action="store_true",
                    help="one core pass per drive; each candidate's CUSUM in numpy (page_T)")
    ap.add_argument("--write", action="store_true")
    ap.add_argument("--bus-timing", choices=("real", "burst", "none"), default="none",
                    help="tune on residuals of drives that went through the CAN bus with this timing "
                         "(nodes.plant.encode_drive + the C sampler), as the ECU sees them; none: the "
                         "plant's samples (default)")
    ap.add_argument("--noise-power", type=float, default=None,
                    help="one noise power on every sensor (5.4.2: 0.01) instead of params.toml's")
    a = ap.parse_args(argv)
    if a.write and a.noise_power is not None:
        raise SystemExit("--write keeps the calibration of params.toml's noise: not with --noise-power")
    from hybridiag import params
    from hybridiag.runtime import Diagnoser

    systems = a.systems.split(",")
    seeds, fseeds = parse_seeds(a.seeds), parse_seeds(a.faulty_seeds)
    if set(seeds + fseeds) & set(range(10)):
        raise SystemExit("tuning seeds must not overlap the evaluation seeds 0-9")
    faults = sorted({f for s in systems for f in Diagnoser(s).faults})
    bus = None if a.bus_timing == "none" else a.bus_timing
    work = [(c, "none", s, a.noise_power, bus) for c in CYCLES for s in seeds]
    work += [(c, f, s, a.noise_power, bus) for c in CYCLES for f in faults for s in fseeds]
    print(f"simulating {len(work)} tuning drives ...", flush=True)
    with ProcessPoolExecutor(a.jobs) as ex:
        drives = dict(ex.map(_simulate, work))
    p = params.load()
    Ts = float(p["timing"]["Ts"])
    holdoff_n = int(round(float(p["diagnosis"]["cusum_holdoff"]) / Ts))
    results = {}
    for system in systems:
        only = a.tests.split(",") if a.tests else None
        missing = sorted(set(only or ()) - set(Diagnoser(system).tests))
        if missing:
            raise SystemExit(f"{system} has no test(s) {', '.join(missing)}")
        results[system] = tune_system(system, drives, Ts, holdoff_n, only, a.fast)
        rows = [{"test": t, **c} for t, c in results[system].items()]
        print(f"\n{system}:\n" + pd.DataFrame(rows).to_string(index=False), flush=True)
    if a.write:
        write_params(results, seeds, bus)
        print(f"\nwrote {PARAMS.relative_to(ROOT)} and regenerated the calibration")
    return 0


if __name__ == "__main__":
    sys.exit(main())
