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
   campaign), as long as the long drives judged (FREE_DRIVES: 4 x FTP75, 2 x highway):
   the distribution of |r| over the samples where the CUSUM updates gives
   candidate offsets nu_q = quantile_q(|r|) for q in QUANTILES. A quantile is not a
   mean: 4.1.2's rule E{s} = E{|r|} - nu < 0 is checked as a mean per tuning drive, and
   a candidate with E{|r|} >= nu on any fault-free tuning drive is rejected (else T
   climbs on every long fault-free drive, only slower or faster). The regime rule checks
   it per vehicle-speed bin too (SPEED_EDGES; bins with MIN_BIN_S of data): a test that
   reads w_gb_sens gets the minimum speed v_min from which every bin is checked and holds
   (nu and v_min iterated to a fixed point, the core rerun with the new v_min until none
   changes); any other test must hold in every checked bin.
2. For each candidate, J(nu) = MARGIN x the largest T of the fault-free tuning drives
   (never below J_FLOOR_S seconds' worth of nu), so no fault-free tuning drive alarms.
3. Faulty drives (every fault of the system at 400 s, tuning seeds): rank candidates
   by (signature faults this test misses, non-signature faults it alarms on, mean
   detection time of its signature faults) and keep the best.
The residuals do not depend on nu and J, so the drives are simulated and diagnosed
once; each candidate is one more pass of the C core with that calibration.

    python tools/tune_cusum.py [--systems ds1,ds2,ds3] [--seeds 1000-1009] [--bus-timing real]
                               [--free-drives 4xftp75,2xhighway] [--cache DIR] [--tests t7]
                               [--fast] [--write]

--bus-timing real|burst tunes on what the ECU samples from the bus (the plant's frames
with that timing through the C sampler), not on the plant's own samples: with real
timing the senders' skew is part of every fault-free residual.

--write puts the chosen values (nu, J and [diagnosis.v_min]) into
hybridiag/data/params.toml (with their origin) and regenerates the C calibration;
docs/tuning.md records a run. --tests t7 tunes (and writes) only the named tests; the
others keep params.toml's values while the candidates are tried.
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
# Fault-free tuning drives as long as the long drives the tests are judged on (4 x FTP75
# = 7 500 s; the highway twice = 10 800 s): the largest excursion of T grows with the
# length of the drive, and J is set from it. "Nx<cycle>" = the cycle N times back to back.
FREE_DRIVES = ("4xftp75", "2xhighway")
# The regime rule: vehicle-speed bins (m/s) in which E{|r|} < nu must hold, and the
# CUSUM-active fault-free tuning time a bin needs to be checked at all.
SPEED_EDGES = (0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 12.0, 15.0, 20.0, 25.0, 30.0,
               40.0)
MIN_BIN_S = 60.0


def parse_seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",")]


def drive_cycle(name: str):
    """The cycle of a named drive: 'ftp75', 'highway' or 'Nx<cycle>', the cycle N times
    back to back, 1 s apart at each joint (each from standstill to standstill)."""
    n, sep, cycle = name.partition("x")
    if not sep or not n.isdigit():
        return name
    from hybridiag.sim import load_cycle

    c = load_cycle(cycle)
    period = float(c["time_s"].iloc[-1] - c["time_s"].iloc[0]) + 1.0
    parts = [c.assign(time_s=c["time_s"] - c["time_s"].iloc[0] + i * period) for i in range(int(n))]
    return pd.concat(parts, ignore_index=True)


def _simulate(args):
    from hybridiag.sim import Fault, simulate

    from hybridiag import params

    cycle, fault, seed, noise_power, bus_timing, cache = args
    key = (cycle, fault, seed)
    path = None
    if cache is not None:  # a drive depends on the plant, its seed and the bus timing only
        path = Path(cache) / f"{cycle}_{fault}_{seed}_{bus_timing or 'none'}_{noise_power}.parquet"
        if path.exists():
            return key, str(path)
    p = params.load()
    if noise_power is not None:  # one noise power on every sensor (5.4.2 uses 0.01)
        p["sensors"]["noise_power"] = {k: noise_power for k in p["sensors"]["noise_power"]}
    t0 = float(p["faults"]["size"]["t_onset"])
    faults = [] if fault == "none" else [Fault(fault, float(p["faults"]["size"][fault]), t0)]
    df = through_bus(simulate(drive_cycle(cycle), faults=faults, seed=seed, noise=True, params=p),
                     seed, bus_timing)
    if path is None:
        return key, df
    df.to_parquet(path)
    return key, str(path)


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


def cusum_active(v: pd.DataFrame, system: str, test: str, holdoff_n: int,
                 also: np.ndarray | None = None) -> np.ndarray:
    """Samples where the CUSUM updates: the residual is valid (and ``also``, a further
    validity condition) and not in the hold-off."""
    valid = v[f"valid_{system}_{test}"].to_numpy(dtype=bool)
    if also is not None:
        valid = valid & also
    if (system, test) not in DYNAMIC:
        return valid
    # samples since the test last became valid; the first holdoff_n of each run are held
    idx = np.arange(valid.size)
    start = np.where(valid & ~np.concatenate(([False], valid[:-1])), idx, 0)
    start = np.maximum.accumulate(start)
    return valid & (idx - start >= holdoff_n)


def tuned(system: str, cusum: dict[str, tuple[float, float]], v_min: dict[str, float] | None = None):
    """A Diagnoser whose CUSUM offsets and thresholds are overridden, {test: (nu, J)}, and
    whose regime validity is {test: v_min in m/s} (every other test: none)."""
    from hybridiag import params
    from hybridiag.runtime import Diagnoser

    calib: dict = {"cusum": {t: {"nu": nu, "J": J} for t, (nu, J) in cusum.items()}}
    if v_min is not None:
        ch = params.load()["chassis"]
        k = float(ch["u_f"]) / float(ch["r_w"])
        calib["w_gb_min"] = {t: k * v_min.get(t, 0.0) for t in Diagnoser(system).tests}
    return Diagnoser(system, calib=calib)


def vehicle_speed(df: pd.DataFrame) -> np.ndarray:
    """v = r_w w_gb,sens / u_f (m/s), the speed the regime rule bins by (the C core's
    condition reads the same sensor through the lag of Fig 4.5)."""
    from hybridiag import params

    ch = params.load()["chassis"]
    return np.abs(df["w_gb_sens"].to_numpy(dtype=float)) * float(ch["r_w"]) / float(ch["u_f"])


def regime_table(rs: list[np.ndarray], vs: list[np.ndarray]) -> list[tuple[float, float, int, float]]:
    """(v_lo, v_hi, samples, E{|r|}) per speed bin of SPEED_EDGES, pooled over drives."""
    edges = np.asarray(SPEED_EDGES)
    n = np.zeros(edges.size - 1, dtype=np.int64)
    tot = np.zeros(edges.size - 1)
    for r, v in zip(rs, vs):
        b = np.clip(np.digitize(v, edges) - 1, 0, edges.size - 2)
        n += np.bincount(b, minlength=edges.size - 1)
        tot += np.bincount(b, weights=r, minlength=edges.size - 1)
    return [(float(edges[i]), float(edges[i + 1]), int(n[i]), float(tot[i] / n[i]) if n[i] else math.nan)
            for i in range(edges.size - 1)]


def regime_v_min(table, nu: float, min_n: int, may_limit: bool) -> float | None:
    """The regime rule: the lowest speed from which every bin up to the highest checked
    one has enough tuning data (min_n samples) and E{|r|} < nu. None when the rule fails
    where a lower speed limit cannot help: at the highest checked bin, or anywhere for a
    test without a speed limit (``may_limit`` False: it does not read w_gb_sens)."""
    checked = [i for i, b in enumerate(table) if b[2] >= min_n]
    if not checked:
        return None
    if not may_limit:
        ok = all(table[i][3] < nu for i in checked)
        return 0.0 if ok else None
    i = checked[-1]
    if not table[i][3] < nu:
        return None
    while i > 0 and table[i - 1][2] >= min_n and table[i - 1][3] < nu:
        i -= 1
    return table[i][0]


def page_T(v: pd.DataFrame, system: str, test: str, holdoff_n: int, nu: float,
           also: np.ndarray | None = None) -> np.ndarray:
    """The CUSUM test quantity of (4.1)-(4.2) from a run's residuals, in numpy: T_k =
    max(0, T_k-1 + |r_k| - nu) over the samples where the CUSUM updates, held elsewhere,
    by Lindley's form T_k = S_k - min(0, min_j<=k S_j) of the partial sums S. The same
    recursion as hd_cusum_update in double instead of the core's float (--fast)."""
    r = np.abs(v[f"r_{system}_{test}"].to_numpy(dtype=float))
    act = cusum_active(v, system, test, holdoff_n, also) & np.isfinite(r)
    S = np.cumsum(np.where(act, np.minimum(r, 1e30) - nu, 0.0))
    return S - np.minimum(np.minimum.accumulate(S), 0.0)


def first_alarm_after(v: pd.DataFrame, system: str, test: str, t0: float) -> float:
    t = v["t"].to_numpy()
    a = v[f"alarm_{system}_{test}"].to_numpy(dtype=bool) & (t >= t0)
    i = np.flatnonzero(a)
    return float(t[i[0]] - t0) if i.size else math.inf


def _frame(x) -> pd.DataFrame:
    return pd.read_parquet(x) if isinstance(x, str) else x


def _slim(v: pd.DataFrame, system: str, tests: list[str]) -> pd.DataFrame:
    """The columns a candidate needs from a run: t, r and valid of each tuned test."""
    cols = ["t"] + [f"{c}_{system}_{t}" for t in tests for c in ("r", "valid")]
    return v[[c for c in cols if c in v.columns]].copy()


def shipped_v_min(system: str) -> dict[str, float]:
    """params.toml's regime validity of each test of the system, m/s (0: none)."""
    from hybridiag import params

    vm = params.load()["diagnosis"].get("v_min", {})
    from hybridiag.runtime import Diagnoser

    return {t: float(vm[f"{system}_{t}"]) if f"{system}_{t}" in vm else 0.0
            for t in Diagnoser(system).tests}


def _reps(key) -> tuple[str, int]:
    """(cycle, repetitions) of a drive name 'Nx<cycle>' or '<cycle>'."""
    n, sep, cycle = key[0].partition("x")
    return (cycle, int(n)) if sep and n.isdigit() else (key[0], 1)


def _candidates(rs: list[np.ndarray]) -> list[float]:
    r = np.concatenate(rs) if rs else np.zeros(0)
    qs = [float(np.quantile(r, q)) if r.size else 0.0 for q in QUANTILES]
    return qs + [qs[-1] * k for k in STRETCH]


def tune_system(system: str, drives: dict, Ts: float, holdoff_n: int,
                only: list[str] | None = None, fast: bool = False, max_rounds: int = 4) -> dict[str, dict]:
    from hybridiag.runtime import Diagnoser
    from hybridiag.systems import all_specs

    d0 = Diagnoser(system)
    tests = [t for t in d0.tests if only is None or t in only]
    spec = next(s for s in all_specs() if s.name == system)
    may_limit = {t.name: "w_gb_sens" in t.needs for t in spec.tests}
    sig = d0.signature
    free = [k for k in drives if k[1] == "none"]
    faulty = [k for k in drives if k[1] in d0.faults]
    labels = [f"q{q:g}" for q in QUANTILES] + [f"{k:g}x q{QUANTILES[-1]:g}" for k in STRETCH]
    speed = {k: vehicle_speed(_frame(drives[k])) for k in free + faulty}
    min_n = int(round(MIN_BIN_S / Ts))
    above_memo: dict[float, dict] = {}

    def above(vq: float) -> dict:
        """{drive: speed >= vq}, shared by the tests and candidates that need it"""
        if vq not in above_memo:
            above_memo[vq] = {k: speed[k] >= vq for k in speed}
        return above_memo[vq]

    # the regime validity: start with none for the tuned tests; a round runs the core with
    # the current v_min, and the next round takes the v_min the chosen candidates need
    v_cur = shipped_v_min(system)
    for t in tests:
        v_cur[t] = 0.0
    for rnd in range(max_rounds):
        base = {k: _slim(tuned(system, {}, v_cur).run(_frame(drives[k])), system, tests) for k in free}
        fbase = ({k: _slim(tuned(system, {}, v_cur).run(_frame(drives[k])), system, tests) for k in faulty}
                 if fast else {})
        # 1. per test and candidate: nu, the v_min the regime rule needs at that nu, the mean rule
        cand: dict[str, list] = {t: [] for t in tests}
        for t in tests:
            rabs = {k: np.abs(base[k][f"r_{system}_{t}"].to_numpy(dtype=float)) for k in free}
            memo: dict[float, tuple] = {}

            def at(vq: float, t=t, rabs=rabs, memo=memo, base=base):
                """(samples where the CUSUM updates with v_min = vq, candidates, regime table)"""
                if vq not in memo:
                    lim = {k: None if vq == v_cur[t] else above(vq)[k] for k in free}
                    fin = {k: cusum_active(base[k], system, t, holdoff_n, lim[k]) & np.isfinite(rabs[k])
                           for k in free}
                    rs = [rabs[k][fin[k]] for k in free]
                    memo[vq] = (fin, _candidates(rs), regime_table(rs, [speed[k][fin[k]] for k in free]))
                return memo[vq]

            for qi in range(len(labels)):
                vq, nu, ok = v_cur[t], 0.0, True
                for _ in range(len(SPEED_EDGES)):
                    fin, cs, table = at(vq)
                    nu = max(cs[qi], 1e-6)
                    vn = regime_v_min(table, nu, min_n, may_limit[t])
                    if vn is None:
                        ok = False
                        break
                    if vn <= vq:
                        break
                    vq = vn
                means = [float(np.mean(rabs[k][fin[k]])) for k in free if fin[k].any()]
                mean = max(means, default=0.0)
                # 4.1.2: E{s} = E{|r|} - nu < 0 on every tuning drive, and in every regime
                also_all = {k: None if vq == v_cur[t] else above(vq)[k] for k in free + faulty}
                cand[t].append({"ok": ok and nu > mean, "nu": nu, "v_min": vq, "table": table, "mean": mean,
                                "also": also_all})
        # 2.-3. per candidate index: J from the fault-free drives, then the faulty drives
        scores: dict[str, list[tuple]] = {t: [] for t in tests}
        for qi, q in enumerate(labels):
            c = {t: cand[t][qi] for t in tests}
            nus = {t: c[t]["nu"] for t in tests}
            vq = {**v_cur, **{t: c[t]["v_min"] for t in tests}}
            Tmax = {t: 0.0 for t in tests}
            grow: dict[str, dict[str, list[float]]] = {t: {} for t in tests}
            for k in free:
                cyc, n = _reps(k)
                if fast:
                    Ts_k = {t: page_T(base[k], system, t, holdoff_n, nus[t], c[t]["also"][k]) for t in tests}
                    tt = base[k]["t"].to_numpy()
                else:
                    v = tuned(system, {t: (nus[t], 1e12) for t in tests}, vq).run(_frame(drives[k]))
                    Ts_k = {t: v[f"T_{system}_{t}"].to_numpy(dtype=float) for t in tests}
                    tt = v["t"].to_numpy()
                for t in tests:
                    Tk = np.nan_to_num(Ts_k[t], nan=0.0)
                    Tmax[t] = max(Tmax[t], float(Tk.max()))
                    # the largest T within the first m of the n repetitions (m = 1..n)
                    edges = np.linspace(tt[0], tt[-1], n + 1)[1:]
                    pm = [float(Tk[tt <= e].max()) for e in edges]
                    g = grow[t].setdefault(cyc, [0.0] * n)
                    grow[t][cyc] = [max(a, b) for a, b in zip(g + [0.0] * (n - len(g)), pm)]
            Js = {t: max(MARGIN * Tmax[t], J_FLOOR_S / Ts * nus[t]) for t in tests}
            miss = {t: 0 for t in tests}
            leak = {t: 0 for t in tests}
            delays: dict[str, list[float]] = {t: [] for t in tests}
            for key in faulty:
                fault = key[1]
                if fast:
                    v = fbase[key]
                    tt = v["t"].to_numpy()
                    for t in tests:
                        Tk = page_T(v, system, t, holdoff_n, nus[t], c[t]["also"][key])
                        i = np.flatnonzero((Tk > Js[t]) & (tt >= 400.0))
                        v[f"alarm_{system}_{t}"] = False
                        if i.size:
                            v.loc[v.index[i[0]], f"alarm_{system}_{t}"] = True
                else:
                    v = tuned(system, {t: (nus[t], Js[t]) for t in tests}, vq).run(_frame(drives[key]))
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
                if not c[t]["ok"]:
                    continue
                mean = float(np.mean(delays[t])) if delays[t] else math.inf
                scores[t].append((miss[t], leak[t], mean, q, nus[t], Js[t], Tmax[t], c[t], grow[t]))
        chosen = {}
        for t in tests:
            if not scores[t]:
                raise SystemExit(f"{system} {t}: no candidate nu passes the mean rule on every fault-free "
                                 "tuning drive and in every speed regime")
            miss, leak, mean, q, nu, J, Tmax, c, grow = min(scores[t], key=lambda s: (s[0], s[1], s[2]))
            chosen[t] = {"nu": nu, "J": J, "nu_from": q, "v_min": c["v_min"], "miss": miss, "leak": leak,
                         "mean_delay": mean, "Tmax_free": Tmax, "mean_abs_r_free": c["mean"],
                         "regime": c["table"], "Tmax_by_reps": grow}
        changed = [t for t in tests if chosen[t]["v_min"] != v_cur[t]]
        print(f"{system} round {rnd + 1}: v_min " + ", ".join(f"{t} {chosen[t]['v_min']:g}" for t in tests)
              + (f" (changed: {', '.join(changed)})" if changed else " (settled)"), flush=True)
        if not changed:
            return chosen
        for t in changed:
            v_cur[t] = chosen[t]["v_min"]
    raise SystemExit(f"{system}: the regime validity did not settle in {max_rounds} rounds")


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def _write_v_min(text: str, system: str, test: str, v_min: float, seeds: list[int], drives: str,
                 via: str) -> str:
    """Set [diagnosis.v_min] <system>_<test> (the table must exist in params.toml)."""
    origin = (f"tuned: regime rule of tools/tune_cusum.py (seeds {seeds[0]}-{seeds[-1]}, fault-free "
              f"{drives}{via}): the lowest speed from which every speed bin up to the highest checked one "
              f"holds >= {MIN_BIN_S:g} s "
              "of CUSUM-active tuning data with E{|r|} < nu; 0 = every checked bin from standstill holds")
    line = f'{system}_{test} = {{ value = {float(v_min)!r}, unit = "m/s", origin = "{origin}" }}'
    head = re.search(r"^\[diagnosis\.v_min\]\n", text, re.M)
    if head is None:
        raise SystemExit(f"{PARAMS} has no [diagnosis.v_min] table")
    end = re.search(r"^\[", text[head.end():], re.M)
    stop = head.end() + (end.start() if end else len(text) - head.end())
    body = text[head.end():stop]
    pat = re.compile(rf"^{system}_{test} = \{{[^\n]*\}}\n", re.M)
    if pat.search(body):
        body = pat.sub(lambda m: line + "\n", body, count=1)
    else:
        body = body.rstrip("\n") + ("\n" if body.strip() else "") + line + "\n\n"
    return text[:head.end()] + body + text[stop:]


def write_params(results: dict[str, dict[str, dict]], seeds: list[int], bus: str | None = None,
                 free: tuple[str, ...] = FREE_DRIVES) -> None:
    from hybridiag.systems import all_specs

    text = PARAMS.read_text()
    via = f", through the bus with {bus} timing" if bus else ""
    drives = " + ".join(free)
    reads_w_gb = {(s.name, t.name) for s in all_specs() for t in s.tests if "w_gb_sens" in t.needs}
    for system, tests in results.items():
        for test, c in tests.items():
            origin = (f"retuned 4.1.2 (tools/tune_cusum.py, seeds {seeds[0]}-{seeds[-1]}, fault-free "
                      f"{drives}{via}): "
                      f"nu = {c['nu_from']} of fault-free |r|, J = {MARGIN:g} x max fault-free T")
            if (system, test) in reads_w_gb:
                text = _write_v_min(text, system, test, c["v_min"], seeds, drives, via)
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
    ap.add_argument("--free-drives", default=",".join(FREE_DRIVES),
                    help="fault-free tuning drives: ftp75, highway or Nx<cycle> (the cycle N times)")
    ap.add_argument("--cache", default=None,
                    help="directory for the simulated drives (parquet; delete it when the plant changes)")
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
    free = tuple(a.free_drives.split(","))
    if {_reps((d,))[0] for d in free} - set(CYCLES):
        raise SystemExit(f"--free-drives: tuning drives are made of {' and '.join(CYCLES)} only")
    if a.cache:
        Path(a.cache).mkdir(parents=True, exist_ok=True)
    work = [(c, "none", s, a.noise_power, bus, a.cache) for c in free for s in seeds]
    work += [(c, f, s, a.noise_power, bus, a.cache) for c in CYCLES for f in faults for s in fseeds]
    print(f"simulating {len(work)} tuning drives ...", flush=True)
    with ProcessPoolExecutor(a.jobs) as ex:
        drives = dict(ex.map(_simulate, work))
    p = params.load()
    Ts = float(p["timing"]["Ts"])
    holdoff_n = int(round(float(p["diagnosis"]["cusum_holdoff"]) / Ts))
    results = {}
    only = a.tests.split(",") if a.tests else None
    for system in systems:
        missing = sorted(set(only or ()) - set(Diagnoser(system).tests))
        if missing:
            raise SystemExit(f"{system} has no test(s) {', '.join(missing)}")
    with ProcessPoolExecutor(min(a.jobs, len(systems))) as ex:  # one system per worker
        futs = {s: ex.submit(tune_system, s, drives, Ts, holdoff_n, only, a.fast) for s in systems}
    for system in systems:
        results[system] = futs[system].result()
        rows = [{"test": t, **{k: x for k, x in c.items() if k not in ("regime", "Tmax_by_reps")}}
                for t, c in results[system].items()]
        print(f"\n{system}:\n" + pd.DataFrame(rows).to_string(index=False), flush=True)
        for t, c in results[system].items():
            bins = " ".join(f"{lo:g}-{hi:g}:{m / c['nu']:.2f}({n * Ts:.0f}s)"
                            for lo, hi, n, m in c["regime"] if n)
            grow = "; ".join(f"{cyc} " + ", ".join(f"{i + 1}x {x:.4g}" for i, x in enumerate(xs))
                             for cyc, xs in c["Tmax_by_reps"].items())
            print(f"  {t} E{{|r|}}/nu per speed bin [m/s] (CUSUM-active time): {bins}")
            print(f"  {t} max fault-free T by drive length: {grow}", flush=True)
    if a.write:
        write_params(results, seeds, bus, free)
        print(f"\nwrote {PARAMS.relative_to(ROOT)} and regenerated the calibration")
    return 0


if __name__ == "__main__":
    sys.exit(main())
