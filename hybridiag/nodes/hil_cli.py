"""``hybridiag hil``: plant and ECU on one bus."""

from __future__ import annotations

import argparse
import sys

from ..systems import SYSTEMS
from .options import (
    add_bus_arguments,
    add_frames_argument,
    add_plant_arguments,
    add_timing_arguments,
    bus_config,
    check_frames,
    check_paths,
    check_realtime,
    timing_options,
    warn_timing,
)
from .rt import add_rt_argument, check_rt


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--system", default="ds1", choices=SYSTEMS, help="diagnosis system")
    add_plant_arguments(p)
    p.set_defaults(realtime=0.0)
    add_bus_arguments(p)
    add_timing_arguments(p)
    p.add_argument("--log", default=None, metavar="FILE",
                   help="the ECU's record of the bus (.log .asc .blf .mcap)")
    add_frames_argument(p)
    p.add_argument("--out", default=None, metavar="FILE", help="verdicts: .parquet, .csv or .mcap")
    add_rt_argument(p)
    p.add_argument("-q", "--quiet", action="store_true")


def run(args: argparse.Namespace) -> int:
    from ..formats.results import provenance
    from .hil import run_hil

    check_realtime(args.realtime)
    check_rt(args.rt_priority)
    inputs = [args.cycle] if str(args.cycle).lower().endswith(".csv") else []
    check_frames(args.frames, args.log, "--log")
    check_paths(args.out, args.log, inputs)
    given = bus_config(args)
    interface, channel = given.pop("interface", None), given.pop("channel", None)
    faults = ";".join(args.fault) or "none"
    meta = provenance([args.system], source=f"hil {args.cycle}", dbc=None, command="hil",
                      extra={"cycle": args.cycle, "faults": faults, "seed": args.seed,
                             "noise": not args.no_noise})
    mode, kw = timing_options(args)
    warn_timing([args.system], mode)
    r = run_hil(args.cycle, args.system, args.fault, args.seed, args.duration, interface, channel,
                args.realtime, args.log, args.out, noise=not args.no_noise, bus=given,
                ros2=args.frames == "ros2", meta=meta, bus_timing=mode, timing=kw,
                machine=args.machine, rt_priority=args.rt_priority)
    if not args.quiet:
        v = r.verdicts
        dtc = v[f"dtc_{args.system}"].iloc[-1] if len(v) else ""
        print(f"hybridiag hil: {len(v)} samples in {r.wall_s:.1f} s, "
              f"{r.loss_text}, "
              f"confirmed: {dtc or 'none'}", file=sys.stderr)
    return 0 if r.nothing_lost else 1
