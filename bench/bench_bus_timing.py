#!/usr/bin/env python3
"""Fault-free drives through the bus: what the senders' timing does to DS1-DS3.

For each cycle and seed, a fault-free drive is simulated once, its CAN frames are made
with each bus timing (real: one sender per ECU on its own clock, nodes.plant.encode_drive;
burst: every sample's frames together) and sampled by the C sampler with and without
alignment (csrc/hd_sampler.h "Alignment"); every system is diagnosed on each. Printed
per run: max Tn of every test, alarm onsets and the final DTC.

    bench/bench_bus_timing.py [--cycles ftp75,highway] [--seeds 300-305] [--modes real,real-zoh,burst]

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

MODES = {"real": ("real", True), "real-zoh": ("real", False), "burst": ("burst", True),
         "burst-zoh": ("burst", False)}


def seeds_of(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",")]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", default="ftp75,highway")
    ap.add_argument("--seeds", default="300-305")
    ap.add_argument("--systems", default="ds1,ds2,ds3")
    ap.add_argument("--modes", default="real,real-zoh,burst")
    a = ap.parse_args(argv)
    systems = a.systems.split(",")
    rows = []
    for cycle in a.cycles.split(","):
        for seed in seeds_of(a.seeds):
            df = simulate(cycle, seed=seed, noise=True)
            for mode in a.modes.split(","):
                timing, align = MODES[mode]
                f = encode_drive(df, seed, bus_timing=timing).reshape(-1)
                s = Sampler(align=align)
                tab = pd.concat([s.feed(f), s.flush()], ignore_index=True)
                line = [f"{cycle:8s} {seed:4d} {mode:9s}"]
                for sy in systems:
                    v = Diagnoser(sy).run(tab)
                    tn = {c.rsplit("_", 1)[1]: float(np.nanmax(v[c].to_numpy()))
                          for c in v.columns if c.startswith("Tn_")}
                    onsets = sum(int(np.count_nonzero(np.diff(v[c].to_numpy().astype(np.int8)) == 1)
                                     + bool(v[c].iloc[0])) for c in v.columns if c.startswith("alarm_"))
                    dtc = str(v[f"dtc_{sy}"].iloc[-1])
                    rows.append({"cycle": cycle, "seed": seed, "mode": mode, "system": sy,
                                 "max_Tn": max(tn.values()), "alarms": onsets, "dtc": dtc,
                                 **{f"Tn_{t}": x for t, x in tn.items()}})
                    line.append(f"{sy}: " + " ".join(f"{t}={x:.2f}" for t, x in tn.items())
                                + f" alarms={onsets} dtc={dtc!r}")
                print("  ".join(line), flush=True)
    t = pd.DataFrame(rows)
    print("\nper mode and system: largest max Tn, runs with an alarm, runs with a DTC")
    g = t.groupby(["mode", "system"], sort=False)
    print(g.agg(max_Tn=("max_Tn", "max"), runs=("seed", "size"),
                alarmed=("alarms", lambda x: int((x > 0).sum())),
                dtc=("dtc", lambda x: int((x != "").sum()))).to_string())
    return 0


if __name__ == "__main__":
    sys.exit(main())
