#!/usr/bin/env python3
"""The sampler's schedule rule (csrc/hd_sampler.h "Schedule") on buses that keep time:
it must leave their samples and verdicts alone.

For each cycle, seed and fault, a drive is simulated once, its frames made with real bus
timing (jitter, drift, phases, optionally frame loss) and with bursts, and sampled by the
C sampler with the rule (the default) and without it (no cycle times); every system is
diagnosed on both. Printed per run: frames off schedule, samples invalid for it, and
whether every sample and every verdict is the same.

    bench/bench_schedule_rule.py [--cycles ftp75,highway] [--seeds 500-501] [--duration 600]
                                 [--faults none,f_em_R] [--loss 0.01]

Use seeds that neither tuning (100+, 1000+) nor the evaluation (0-9) uses.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from hybridiag.sim import simulate  # noqa: E402

from hybridiag import Diagnoser  # noqa: E402
from hybridiag.can.sampler import Sampler  # noqa: E402
from hybridiag.nodes.plant import encode_drive  # noqa: E402

SYSTEMS = ("ds1", "ds2", "ds3")


def _seeds(s: str) -> list[int]:
    a, _, b = s.partition("-")
    return list(range(int(a), int(b or a) + 1))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", default="ftp75,highway")
    ap.add_argument("--seeds", default="500-501")
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--faults", default="none,f_em_R")
    ap.add_argument("--loss", type=float, default=0.01)
    a = ap.parse_args()
    bad = 0
    for cycle in a.cycles.split(","):
        for seed in _seeds(a.seeds):
            for fault in a.faults.split(","):
                faults = [] if fault == "none" else [f"{fault}@{a.duration / 2:g}"]
                df = simulate(cycle, faults=faults, seed=seed, noise=True, duration=a.duration)
                for mode in ("real", "burst"):
                    kw = {"loss": a.loss} if mode == "real" else {}
                    frames = encode_drive(df, seed=seed, bus_timing=mode, **kw).reshape(-1)
                    frames = frames[np.argsort(frames["t"], kind="stable")]
                    tabs, stats = [], []
                    for rule in (True, False):
                        s = Sampler(schedule=rule)
                        tabs.append(pd.concat([s.feed(frames), s.flush()], ignore_index=True))
                        stats.append(s.stats)
                    same_samples = tabs[0].equals(tabs[1])
                    same_verdicts = True
                    for sys_ in SYSTEMS:
                        r = [Diagnoser(sys_).run(t) for t in tabs]
                        same_verdicts &= r[0].equals(r[1])
                    ok = same_samples and same_verdicts and stats[0].off_schedule_samples == 0
                    bad += not ok
                    print(f"{cycle} seed {seed} {fault} {mode}{' loss ' + str(a.loss) if kw else ''}: "
                          f"{len(tabs[0])} samples, {stats[0].off_schedule_frames} frames off schedule, "
                          f"{stats[0].off_schedule_samples} samples invalid for it; samples "
                          f"{'identical' if same_samples else 'DIFFER'}, verdicts "
                          f"{'identical' if same_verdicts else 'DIFFER'}", flush=True)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
