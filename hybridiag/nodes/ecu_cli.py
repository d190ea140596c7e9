"""``hybridiag ecu``: the diagnosis ECU node on a CAN bus, until SIGINT/SIGTERM."""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from ..errors import InputError
from ..systems import SYSTEMS
from ..validate import in_range
from .options import add_bus_arguments, add_frames_argument, bus_config, check_frames, check_paths
from .rt import add_rt_argument, check_rt


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--system", required=True, choices=SYSTEMS, help="diagnosis system")
    add_bus_arguments(p)
    p.add_argument("--out", default=None, metavar="FILE", help="verdicts: .parquet, .csv or .mcap")
    p.add_argument("--log", default=None, metavar="FILE",
                   help="record of the bus as sampled: .log (candump), .asc, .blf, .trc, .mcap")
    add_frames_argument(p)
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="a signal older than this is unavailable (default 5 x 12.5 ms)")
    p.add_argument("--idle-stop", type=float, default=None, metavar="S",
                   help="stop once no frame has come for S seconds, counted from the start too "
                        "(default: run until stopped)")
    add_rt_argument(p)
    p.add_argument("--no-schedule", action="store_true",
                   help="do not check the input frames against their DBC cycle times (for a lockstep "
                        "plant, `hybridiag plant --realtime 0`, whose frames keep no sender schedule)")
    p.add_argument("-q", "--quiet", action="store_true", help="no summary line at the end")


def run(args: argparse.Namespace) -> int:
    from ..can.bus import open_bus, warn_if_alone
    from ..formats.results import provenance
    from .ecu import EcuNode, EcuRunner

    for path, what in ((args.out, "--out"), (args.log, "--log")):
        if path is not None and not str(path).strip():
            raise InputError(f"{what} needs a file name")
    check_frames(args.frames, args.log, "--log")
    check_paths(args.out, args.log)
    if args.timeout is not None:
        in_range(args.timeout, "--timeout", 0.0, 60.0, lo_open=True, unit="s")
    if args.idle_stop is not None:
        in_range(args.idle_stop, "--idle-stop", 0.0, 1e6, lo_open=True, unit="s")
    check_rt(args.rt_priority)
    given = bus_config(args)
    # nothing that grows with the drive stays in memory: the record and the verdicts
    # are spooled beside their files as they come (EcuRunner keep=False)
    node = EcuNode(args.system, timeout=args.timeout, schedule=not args.no_schedule,
                   keep_verdicts=False)
    bus = open_bus(**given)
    stop = threading.Event()

    def _stop(signum, frame):  # noqa: ARG001
        stop.set()

    main_thread = threading.current_thread() is threading.main_thread()
    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)} if main_thread else {}
    runner = EcuRunner(node, bus, log_path=args.log, out_path=args.out, stop=stop,
                       idle_stop=args.idle_stop, rt_priority=args.rt_priority, keep=False)
    runner.ros2 = args.frames == "ros2"
    runner.meta = provenance([args.system], source=f"bus {bus.channel_info}", dbc=None, command="ecu")
    if not args.quiet:
        print(f"hybridiag ecu: {args.system} listening on {bus.channel_info}", file=sys.stderr, flush=True)
        warn_if_alone(bus, "ecu")
    try:
        runner.run()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        bus.shutdown()
    if runner.error is not None:
        raise runner.error
    if not args.quiet:
        st = node.sampler.stats
        print(f"hybridiag ecu: {node.stats.samples} samples, {st.frames_used} frames used, "
              f"{st.unknown_ids} unknown ids, {st.bad_dlc} bad DLC, {st.bad_checksum} bad checksum, "
              f"{st.error_frames} error frames, {sum(st.lost.values())} lost, "
              f"{node.stats.dm1_sent} DM1, {node.stats.dm11_received} DM11, "
              f"{node.stats.overruns} overruns, {node.stats.late_verdicts} late verdicts, "
              f"{st.off_schedule_frames} frames off schedule ({st.off_schedule_samples} samples invalid), "
              f"{runner.stamps_backward} stamps out of order", file=sys.stderr)
        lat = runner.latency
        if lat.n:
            print(f"hybridiag ecu: frames -> verdict sent (wall) p50 {lat.quantile(0.5) * 1e3:.3f} ms, "
                  f"p99 {lat.quantile(0.99) * 1e3:.3f} ms, max {lat.max * 1e3:.3f} ms over {lat.n} batches",
                  file=sys.stderr)
    return 0
