"""``hybridiag plant``: the truck simulator as a CAN bus node."""

from __future__ import annotations

import argparse
import sys

from .options import (
    add_bus_arguments,
    add_plant_arguments,
    add_timing_arguments,
    bus_config,
    check_realtime,
    timing_options,
    warn_timing,
)
from .rt import add_rt_argument, check_rt


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_plant_arguments(p)
    add_bus_arguments(p)
    add_timing_arguments(p)
    p.add_argument("--window", type=int, default=None, metavar="N",
                   help="samples in flight ahead of the ECU's verdicts (default 256 at --realtime 0, "
                        "else 0 = no flow control)")
    add_rt_argument(p)
    p.add_argument("-q", "--quiet", action="store_true")


def run(args: argparse.Namespace) -> int:
    from ..can.bus import open_bus, warn_if_alone
    from .plant import PlantNode, simulate_frames

    check_realtime(args.realtime)
    check_rt(args.rt_priority)
    mode, kw = timing_options(args)
    from ..systems import all_specs

    warn_timing([s.name for s in all_specs() if s.machine == (args.machine or "dc")], mode)
    df, frames = simulate_frames(args.cycle, args.fault, args.seed, args.duration, noise=not args.no_noise,
                                 bus_timing=mode, machine=args.machine, **kw)
    bus = open_bus(**bus_config(args))
    if not args.quiet:
        warn_if_alone(bus, "plant")
    try:
        st = PlantNode(frames, bus, realtime=args.realtime, window=args.window,
                        rt_priority=args.rt_priority).run()
    finally:
        bus.shutdown()
    if not args.quiet:
        print(f"hybridiag plant: {st.samples} samples, {st.frames_sent} frames in {st.wall_s:.1f} s, "
              f"{st.deadline_misses} deadline misses", file=sys.stderr)
    return 0
