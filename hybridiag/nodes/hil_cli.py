"""``hybridiag hil``: plant and ECU on one bus."""

from __future__ import annotations

import argparse
import sys

from ..systems import SYSTEMS
from .options import add_bus_arguments, add_plant_arguments, check_paths, check_realtime


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--system", default="ds1", choices=SYSTEMS, help="diagnosis system")
    add_plant_arguments(p)
    p.set_defaults(realtime=0.0)
    add_bus_arguments(p)
    p.add_argument("--log", default=None, metavar="FILE",
                   help="the ECU's record of the bus (.log .asc .blf .mcap)")
    p.add_argument("--out", default=None, metavar="FILE", help="verdicts: .parquet, .csv or .mcap")
    p.add_argument("-q", "--quiet", action="store_true")


def run(args: argparse.Namespace) -> int:
    from .hil import run_hil

    check_realtime(args.realtime)
    check_paths(args.out, args.log)
    r = run_hil(args.cycle, args.system, args.fault, args.seed, args.duration, args.interface or "virtual",
                args.channel, args.realtime, args.log, args.out, noise=not args.no_noise,
                machine=args.machine)
    if not args.quiet:
        v = r.verdicts
        dtc = v[f"dtc_{args.system}"].iloc[-1] if len(v) else ""
        print(f"hybridiag hil: {len(v)} samples in {r.wall_s:.1f} s, "
              f"{r.loss_text}, "
              f"confirmed: {dtc or 'none'}", file=sys.stderr)
    return 0 if r.nothing_lost else 1
