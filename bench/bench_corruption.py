"""Single-value corruption campaign: one bad sample must never make an alarm or a DTC.

For every input signal a system reads, at >= 100 positions spread over each drive (FTP75
and the highway, fault-free, noise on, evaluation seeds), one sample is replaced by:

- ``nan``: not available (a CAN "not available"/"error" value decodes to the same NaN);
- ``range``: far out of its physical range (1e6 in SI units);
- ``spike``: the true value plus a jump no truck signal makes in 12.5 ms (10x the
  signal's largest one-sample change on that drive, at least 50 units).

The drive is diagnosed once; at each position the C state is saved 1 s before the bad
sample, the window [p - 1 s, p + 120 s] is run with the corruption, and compared with
the clean run: counted are windows with an alarm where the clean run had none, windows
with a DTC where the clean run had none, and windows whose normalised test quantities
had not come back to within 0.05 of the clean ones at the end.

Then the faulty drives (each fault of each system at 400 s, Table 4.1 size) are run
with one corrupted sample of each input per kind at 20 positions after the onset: the
confirmed DTC at the end must still be the injected fault alone, for every fault the
clean drive isolates (the others are listed).

    python bench/bench_corruption.py [--positions 100] [--seed 0] [--systems ds1,ds2,ds3]
    python bench/bench_corruption.py --slew     the largest one-sample change of every
                                               input on the tuning drives (params [inputs.slew])
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

KINDS = ("nan", "range", "spike")
TS = 0.0125
PRE, POST = int(1.0 / TS), int(120.0 / TS)


def _inputs(d, df):
    from hybridiag.signals import DIAG_INPUTS

    cols = {c: df[c].to_numpy(dtype=np.float64) for c in DIAG_INPUTS if c in df.columns}
    return cols, d._pack(cols, len(df))


def _corrupt(packed, d, cols, name, k, kind):
    from hybridiag.signals import DIAG_INPUTS

    one = packed[k: k + 1].copy()
    i = DIAG_INPUTS.index(name)
    if kind == "nan":
        one["valid"] &= ~np.uint32(1 << i)
        one[name] = 0.0
    elif kind == "range":
        one[name] = 1e6
    else:
        x = cols[name]
        step = max(50.0, 10.0 * float(np.nanmax(np.abs(np.diff(x)))))
        one[name] = x[k] + step
    return one


class _Run:
    """A Diagnoser with its C state saved and restored as bytes."""

    def __init__(self, system):
        from hybridiag import Diagnoser

        self.d = Diagnoser(system)
        self.size = int(self.d._ffi.sizeof("hd_state"))

    def save(self) -> bytes:
        return bytes(self.d._ffi.buffer(self.d._st, self.size))

    def load(self, b: bytes) -> None:
        self.d._ffi.memmove(self.d._st, b, self.size)

    def run(self, packed):
        return self.d._run_packed(packed)


def fault_free(system, cycle, seed, positions):
    from hybridiag.sim import simulate

    df = simulate(cycle, seed=seed)
    r = _Run(system)
    cols, packed = _inputs(r.d, df)
    n = len(packed)
    ntest = r.d._n
    names = [c for c in cols if c in _used_inputs(system)]
    ks = np.linspace(PRE + 10, n - POST - 10, positions).astype(int)
    bad = {"alarm": 0, "dtc": 0, "not_back": 0, "windows": 0}
    worst = []
    done = 0
    clean_all = r.run(packed)              # the clean drive once
    r = _Run(system)
    for k in ks:
        if k - PRE > done:
            r.run(packed[done: k - PRE])
            done = k - PRE
        saved = r.save()
        lo, hi = k - PRE, min(n, k + POST)
        clean = clean_all[lo:hi]
        for name in names:
            for kind in KINDS:
                r.load(saved)
                w = packed[lo:hi].copy()
                w[k - lo] = _corrupt(packed, r.d, cols, name, k, kind)[0]
                out = r.run(w)
                bad["windows"] += 1
                new_alarm = (out["alarm"] & ~clean["alarm"]) != 0
                if new_alarm.any():
                    bad["alarm"] += 1
                    worst.append((system, cycle, name, kind, round(k * TS, 2), "alarm",
                                  round(float(np.argmax(new_alarm)) * TS - 1.0, 2)))
                if ((out["dtc"] & ~clean["dtc"]) != 0).any():
                    bad["dtc"] += 1
                    worst.append((system, cycle, name, kind, round(k * TS, 2), "dtc", ""))
                if np.abs(out["Tn"][-1, :ntest] - clean["Tn"][-1, :ntest]).max() > 0.05:
                    bad["not_back"] += 1
        r.load(saved)
    return bad, worst


def _used_inputs(system):
    from hybridiag import Diagnoser

    return set(Diagnoser(system).required) | {"clutch_ped", "U_em_ctrl", "T_b_ctrl", "ice_ctrl",
                                              "alpha", "soc_ctrl", "m_f_r", "gear"}


def faulty(system, cycle, seed, positions):
    from hybridiag.sim import simulate

    from hybridiag import Diagnoser

    out = {"runs": 0, "isolated": 0}
    fails = []
    for fault in Diagnoser(system).faults:
        df = simulate(cycle, faults=[f"{fault}@400"], seed=seed)
        d = Diagnoser(system)
        cols, packed = _inputs(d, df)
        n = len(packed)
        bit = 1 << __import__("hybridiag.signals", fromlist=["FAULTS"]).FAULTS.index(fault)
        if int(Diagnoser(system)._run_packed(packed)["dtc"][-1]) != bit:
            out["not_isolated_clean"] = out.get("not_isolated_clean", []) + [fault]
            continue  # not isolated without corruption either (DS3's f_em_ka): nothing to keep
        ks = np.linspace(int(420 / TS), n - 10, positions).astype(int)
        names = [c for c in cols if c in _used_inputs(system)]
        for kind in KINDS:
            for name in names:
                p = packed.copy()
                for k in ks:
                    p[k] = _corrupt(packed, d, cols, name, k, kind)[0]
                res = Diagnoser(system)._run_packed(p)
                out["runs"] += 1
                ok = int(res["dtc"][-1]) == bit
                out["isolated"] += ok
                if not ok:
                    fails.append((system, cycle, fault, name, kind))
    return out, fails


def slew_table(seed: int = 1000) -> None:
    """The largest one-sample change and the range of every input on the tuning drives."""
    from hybridiag.sim import simulate

    from hybridiag.signals import DIAG_INPUTS

    rows: dict[str, list[float]] = {}
    for cycle in ("ftp75", "highway"):
        df = simulate(cycle, seed=seed)
        for c in DIAG_INPUTS:
            x = df[c].to_numpy(float)
            r = rows.setdefault(c, [0.0, np.inf, -np.inf])
            r[0] = max(r[0], float(np.abs(np.diff(x)).max()))
            r[1], r[2] = min(r[1], float(x.min())), max(r[2], float(x.max()))
    for c, (d, lo, hi) in rows.items():
        print(f"{c:12s} largest one-sample change {d:10.4g}   range [{lo:10.4g}, {hi:10.4g}]")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--positions", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--systems", default="ds1,ds2,ds3")
    ap.add_argument("--cycles", default="ftp75,highway")
    ap.add_argument("--no-faulty", action="store_true")
    ap.add_argument("--slew", action="store_true",
                    help="print the inputs' one-sample changes on tuning seed 1000")
    args = ap.parse_args()
    if args.slew:
        slew_table()
        return 0
    t0 = time.process_time()
    total = {"alarm": 0, "dtc": 0, "not_back": 0, "windows": 0}
    worst = []
    for system in args.systems.split(","):
        for cycle in args.cycles.split(","):
            bad, w = fault_free(system, cycle, args.seed, args.positions)
            print(f"{system} {cycle} fault-free: {bad}", flush=True)
            for k in total:
                total[k] += bad[k]
            worst += w
    print(f"fault-free total: {total}")
    for w in worst[:30]:
        print("  ", *w)
    ok = total["alarm"] == 0 and total["dtc"] == 0
    if not args.no_faulty:
        for system in args.systems.split(","):
            for cycle in args.cycles.split(","):
                res, fails = faulty(system, cycle, args.seed, 20)
                skip = res.get("not_isolated_clean", [])
                print(f"{system} {cycle} faulty with corruption: isolated {res['isolated']} of {res['runs']}"
                      + (f" (not isolated without corruption either: {', '.join(skip)})" if skip else ""),
                      flush=True)
                for f in fails[:10]:
                    print("  not isolated:", *f)
                ok = ok and res["isolated"] == res["runs"]
    print(f"CPU {time.process_time() - t0:.0f} s")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
