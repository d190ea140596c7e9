"""Simulator speed: `hybridiag sim --cycle ftp75 --out x.parquet` (1874 s, noise on),
CPU time of the whole child process (user + system, from resource.getrusage), and its
ratio to real time; requirement <= 3.75 s (>= 500x real time). Also the in-process
time of simulate() alone and of the highway drive, and the convergence figures.

    .venv/bin/python bench/bench_sim.py
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time


def child_cpu(args: list[str]) -> float:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(args, check=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "x.parquet")
        cmd = [sys.executable, "-m", "hybridiag", "sim", "--cycle", "ftp75", "--out", out]
        child_cpu(cmd)  # warm the file cache
        runs = [child_cpu(cmd) for _ in range(3)]
    best = min(runs)
    listed = ", ".join(f"{r:.2f}" for r in runs)
    print(f"hybridiag sim --cycle ftp75 --out x.parquet: CPU {best:.2f} s (runs {listed}),"
          f" {1874.0 / best:.0f}x real time (requirement <= 3.75 s, >= 500x)")

    import numpy as np
    from hybridiag.sim import simulate

    for cyc, T in (("ftp75", 1874.0), ("highway", 5400.0)):
        t = time.process_time()
        d = simulate(cyc)
        c = time.process_time() - t
        rms = float(np.sqrt(((d.v - d.v_ref) ** 2).mean()))
        km = d.s.iloc[-1] / 1000
        l100 = d.m_f_r.iloc[-1] / 0.835 / km * 100
        L = d.attrs["energy"]
        e_in = L["fuel"] + L["battery_chem"]
        e_out = sum(v for k, v in L.items() if k not in ("fuel", "battery_chem", "battery_chem_abs"))
        bal = (e_in - e_out) / (L["fuel"] + L["battery_chem_abs"])
        print(f"simulate('{cyc}'): CPU {c:.2f} s in process, {T / c:.0f}x real time; speed RMS {rms:.3f} m/s,"
              f" {km:.2f} km, {l100:.1f} l/100 km, SoC {d.soc.min():.3f}..{d.soc.max():.3f},"
              f" energy balance {bal * 100:+.3f} % of throughput")

    for cyc, dur in (("ftp75", None), ("highway", None)):
        f = []
        for n in (1, 2):
            d = simulate(cyc, noise=False, substeps=n, duration=dur)
            rms = {f"RMS {c}": float(np.sqrt((d[c] ** 2).mean())) for c in ("T_e", "T_em", "T_b_ctrl")}
            f.append({"distance": d.s.iloc[-1], "fuel": d.m_f_r.iloc[-1], "final SoC": d.soc.iloc[-1],
                      "SoC change": d.soc.iloc[0] - d.soc.iloc[-1], **rms})
        rel = ", ".join(f"{k} {abs(f[0][k] - f[1][k]) / abs(f[1][k]) * 100:.3f} %" for k in f[0])
        print(f"convergence {cyc} (substeps 1 vs 2): {rel}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
