"""Fault size estimates of the chapter 4 systems over the evaluation campaign: ds1, ds2,
ds3 and ds2i, FTP75 and the highway drive, evaluation seeds 0-9, each fault at 400 s with
its Table 4.1 size (the campaign of bench_campaign.py with ds2i). Prints the Markdown
table of docs/sizes.md and the README, and writes the rows to out/campaign_sizes.csv.

About 10 minutes on 2 cores; run it under nice.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pandas as pd

from hybridiag.campaign import size_markdown
from hybridiag.cli import main as cli

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    out = ROOT / "out" / "campaign_sizes.csv"
    out.parent.mkdir(exist_ok=True)
    t = time.perf_counter()
    rc = cli(["campaign", "--systems", "ds1,ds2,ds3,ds2i", "--cycle", "ftp75,highway", "--seeds", "10",
              "--jobs", "2", "--quiet", "--out", str(out)])
    if rc:
        return rc
    table = pd.read_csv(out, keep_default_na=False, na_values=[""])
    print(f"\n{len(table)} runs in {time.perf_counter() - t:.0f} s wall\n")
    print(size_markdown(table))
    free = table[table.fault == "none"]
    print(f"\nfault-free runs with a false alarm: {int((free.false_alarms > 0).sum())} of {len(free)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
