"""The full campaign of the README: ds1-ds3, FTP75 and highway, evaluation seeds 0-9.

About 10 minutes on 2 cores. Prints the Markdown table that the README carries and
writes the rows to out/campaign.csv (figures of seed 0 under out/campaign_fig/).

    bench/bench_campaign.py [--bus-timing none|burst|real]

With --bus-timing the drives go as CAN frames with that timing through the C sampler,
as the ECU node sees them (rows to out/campaign_<timing>.csv, no figures).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pandas as pd

from hybridiag.campaign import THESIS_OUTCOMES, markdown
from hybridiag.cli import main as cli

ROOT = Path(__file__).resolve().parent.parent


def main(argv: list[str]) -> int:
    bus = "none"
    if argv[:1] == ["--bus-timing"] and len(argv) == 2 and argv[1] in ("none", "burst", "real"):
        bus = argv[1]
    elif argv:
        print(__doc__.strip().splitlines()[-4].strip())
        return 2
    out = ROOT / "out" / ("campaign.csv" if bus == "none" else f"campaign_{bus}.csv")
    out.parent.mkdir(exist_ok=True)
    t = time.perf_counter()
    extra = (["--plot", str(ROOT / "out" / "campaign_fig")] if bus == "none" else ["--bus-timing", bus])
    rc = cli(["campaign", "--cycle", "ftp75,highway", "--seeds", "10", "--jobs", "2", "--quiet",
              *extra, "--out", str(out)])
    if rc:
        return rc
    table = pd.read_csv(out, keep_default_na=False, na_values=[""])
    print(f"\n{len(table)} runs in {time.perf_counter() - t:.0f} s wall\n")
    print(markdown(table))
    print("\nThesis (4.7): " + "; ".join(f"{k.upper()}: {v}" for k, v in THESIS_OUTCOMES.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
