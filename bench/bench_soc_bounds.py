"""The plant's SoC under every fault, both cycles: the range of SoC and soc_ctrl (2.8).

    python bench/bench_soc_bounds.py [--seed 50] [--jobs 2]

Each fault at 400 s with its Table 4.1 size (f_em_k with the map machine, the others with
the DC machine), plus a fault-free drive, on FTP75 and the whole highway drive. Measures;
the bound itself is tested in tests/test_sim_bounds.py.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor


def _one(job):
    from hybridiag.sim import simulate

    cycle, fault, seed = job
    machine = "map" if fault == "f_em_k" else "dc"
    d = simulate(cycle, faults=[] if fault == "none" else [f"{fault}@400"], seed=seed, machine=machine)
    full = d.t[d.soc >= 1.0]
    return job, (float(d.soc.min()), float(d.soc.max()), float(d.soc_ctrl.min()), float(d.soc_ctrl.max()),
                 float(full.iloc[0]) if len(full) else None)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=50)
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    from hybridiag.signals import FAULTS

    jobs = [(c, f, a.seed) for c in ("ftp75", "highway") for f in ("none",) + tuple(FAULTS)]
    t0 = time.time()
    print("| cycle | fault | SoC min | SoC max | soc_ctrl min | soc_ctrl max | SoC = 1 from [s] |\n"
          "|---|---|---|---|---|---|---|")
    worst = (1.0, 0.0)
    with ProcessPoolExecutor(a.jobs) as ex:
        for (c, f, _), (lo, hi, elo, ehi, full) in ex.map(_one, jobs):
            worst = (min(worst[0], lo, elo), max(worst[1], hi, ehi))
            print(f"| {c} | {f} | {lo:.4f} | {hi:.4f} | {elo:.4f} | {ehi:.4f} | "
                  f"{'-' if full is None else f'{full:.1f}'} |", flush=True)
    print(f"\nseed {a.seed}: SoC and soc_ctrl within [{worst[0]:.4f}, {worst[1]:.4f}] "
          f"over {len(jobs)} drives, "
          f"{time.time() - t0:.0f} s wall")
    return 0 if worst[0] >= 0.0 and worst[1] <= 1.0 else 1


if __name__ == "__main__":
    sys.exit(main())
