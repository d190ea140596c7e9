"""``hybridiag fleet LOGS... --system ds1|ds2|ds3|all --out DIR`` on a Dask cluster.

Prints where the work goes (and the dashboard link), a progress bar, the vehicle table,
the failed logs (one line each) and where the tables and the figure are. Exit status 0
when every log gave verdicts, 1 when some failed, 2 when all did (or on bad options).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from hybridiag.errors import InputError
from hybridiag.replay.cli import add_system_arguments
from hybridiag.replay.pipeline import DEFAULT_CHUNK, MAX_GAP_RANGE, MAX_GAP_S
from hybridiag.validate import count, in_range


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("logs", nargs="+", metavar="LOGS",
                   help="a directory (LOGS/<vehicle>/...), a quoted glob, a manifest CSV "
                        "(columns path, vehicle[, dbc][, start]) or log files")
    add_system_arguments(p)
    p.add_argument("--out", required=True, metavar="DIR",
                   help="the Parquet dataset (vehicle=<id>/day=<date>/...) and _summary/")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="a running Dask scheduler (default: $DASK_SCHEDULER_ADDRESS, else a "
                        "local cluster on 127.0.0.1)")
    p.add_argument("--timeout", type=float, default=10.0, metavar="S",
                   help="how long to try reaching the scheduler (default 10 s)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of the local cluster (default: the cores)")
    p.add_argument("--no-dashboard", action="store_true", help="local cluster without the dashboard")
    p.add_argument("--redo", action="store_true", help="replay every log again, done or not")
    p.add_argument("--chunk", type=int, default=DEFAULT_CHUNK, metavar="FRAMES",
                   help=f"frames per chunk inside a task (memory bound; default {DEFAULT_CHUNK})")
    p.add_argument("--max-gap", type=float, default=MAX_GAP_S, metavar="S",
                   help=f"a time jump longer than this restarts the replay (default {MAX_GAP_S:g} s)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    import pandas as pd

    from hybridiag.replay.cli import resolve_systems

    from .cluster import connect, scheduler_address
    from .logs import discover
    from .run import run_fleet
    from .store import Store
    from .summary import vehicle_table, write_all
    from .task import FleetOptions

    if args.workers is not None:
        count(args.workers, "--workers", 1, 1024)
    in_range(args.timeout, "--timeout", 0.0, 3600.0, lo_open=True, unit="s")
    if args.chunk < 1000:
        raise InputError(f"--chunk must be >= 1000 frames, got {args.chunk}")
    in_range(args.max_gap, "--max-gap", MAX_GAP_RANGE[0], MAX_GAP_RANGE[1], unit="s")
    systems = resolve_systems(args)
    entries = discover(args.logs)
    opt = FleetOptions(systems, args.chunk, args.max_gap)
    addr = scheduler_address(args.scheduler)
    if addr and args.workers is not None:
        raise InputError("--workers is for the local cluster; the scheduler at "
                         f"{addr} has its own workers")
    Store(args.out).open(systems)  # a directory that cannot take this run fails before any work
    vehicles = len({e.vehicle for e in entries})
    with connect(addr, args.workers, dashboard=not args.no_dashboard, timeout=args.timeout) as client:
        n_workers = len(client.scheduler_info().get("workers", {}))
        where = f"scheduler {addr}" if addr else f"local cluster {client.scheduler.address}"
        print(f"fleet: {len(entries)} logs of {vehicles} vehicle(s) on {where}, "
              f"{n_workers} worker(s)", file=sys.stderr)
        if client.dashboard_link and (addr or not args.no_dashboard):
            print(f"fleet: dashboard {client.dashboard_link}", file=sys.stderr, flush=True)
        t_run = time.perf_counter()
        res = run_fleet(entries, args.out, opt, client, redo=args.redo, progress=not args.quiet)
        t_run = time.perf_counter() - t_run
    paths = write_all(res.records, systems, os.path.join(args.out, "_summary"))
    vt = vehicle_table(res.records, systems)
    with pd.option_context("display.width", 200, "display.max_columns", 30):
        cols = [c for c in ["vehicle", "logs", "failed", "frames", "hours", "lost_frames", "faults",
                            "first_alarm", "first_alarm_test", "first_dtc", "dtc_events"]
                + [f"invalid_{s}" for s in systems] if c in vt.columns]
        print(vt[cols].to_string(index=False, float_format=lambda x: f"{x:.3g}"))
    frames = sum(r.get("frames", 0) for r in res.records if not r.get("error"))
    print(f"\n{res.replayed} replayed in {t_run:.2f} s, {res.skipped} already done, {len(res.failed)} failed"
          + (f", {res.interrupted} attempt(s) lost with a worker and run again" if res.interrupted else ""))
    print(f"dataset -> {args.out} ({frames} frames)")
    for name, p in paths.items():
        print(f"{name} -> {p}")
    for r in res.failed:
        print(f"hybridiag: error: {r['error']}", file=sys.stderr)
    if not res.failed:
        return 0
    return 2 if len(res.failed) == len(entries) else 1
