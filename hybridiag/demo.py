"""``hybridiag demo``: the main job in one go, on the embedded default (virtual) bus.

A HIL run (plant and ECU nodes on python-can's in-process virtual bus, as fast as the
bus carries without loss): FTP75, DS1, f_em_R = -0.5 from 400 s. The verdict timeline
is printed as it happens (test alarms and diagnosis changes, one line each), then the
isolated fault with its DTC (SPN/FMI), the thesis-style figure and the recorded log.
"""

from __future__ import annotations

import argparse
import os
import time

from .errors import InputError
from .replay.timeline import Timeline
from .systems import SYSTEMS


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cycle", default="ftp75", help="driving cycle (default ftp75)")
    p.add_argument("--system", default="ds1", choices=list(SYSTEMS),
                   help="diagnosis system (default ds1)")
    p.add_argument("--fault", default="f_em_R=-0.5@400", help="injected fault (default f_em_R=-0.5@400)")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="only the first S s of the cycle")
    from .nodes.options import add_timing_arguments

    add_timing_arguments(p)
    p.add_argument("--outdir", default=os.path.join("out", "demo"),
                   help="where the figure, log and verdicts go (default out/demo)")


def run(args: argparse.Namespace) -> int:
    from .can import dm1
    from .nodes.hil import run_hil
    from .nodes.options import timing_options, warn_timing
    from .plots import plot_test_quantities

    try:
        os.makedirs(args.outdir, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create {args.outdir}: {e.strerror}") from None
    log = os.path.join(args.outdir, "bus.log")
    out = os.path.join(args.outdir, "verdicts.parquet")
    fig = os.path.join(args.outdir, f"tn_{args.system}.png")
    fault_name = args.fault.split("=")[0].split("@")[0]
    print(f"hybridiag demo: {args.cycle}, {args.system}, fault {args.fault}, seed {args.seed}, "
          f"virtual CAN bus ({args.bus_timing} timing), as fast as possible")
    tl = Timeline(args.system)
    t0 = time.monotonic()
    mode, kw = timing_options(args)
    warn_timing([args.system], mode)
    r = run_hil(args.cycle, args.system, [args.fault], args.seed, args.duration, "virtual", None, 0.0,
                log, out, on_verdicts=tl, bus_timing=mode, timing=kw)
    wall = time.monotonic() - t0
    v = r.verdicts
    s = args.system
    sim_s = float(v["t"].iloc[-1] - v["t"].iloc[0]) if len(v) else 0.0
    print(f"{len(v)} samples ({sim_s:.0f} s of driving) in {wall:.1f} s, "
          f"{sum(r.sent_per_message.values())} plant frames, "
          f"{r.loss_text}")
    confirmed = dm1.faults_of(v[f"dtc_{s}"].iloc[-1]) if len(v) else ()
    onset = _onset(args.fault)
    if confirmed:
        for f in confirmed:
            spn, fmi = dm1.FAULT_DTC[f]
            first = v.loc[v[f"dtc_{s}"].str.contains(f, regex=False), "t"].iloc[0]
            delay = f" ({first - onset:.1f} s after the onset)" if onset is not None else ""
            print(f"isolated fault: {f} -> DTC SPN {spn} FMI {fmi}, confirmed at t = {first:.2f} s{delay}")
    else:
        print("isolated fault: none confirmed")
    if fault_name not in confirmed:
        print(f"note: the injected fault {fault_name} was not the one confirmed")
    plot_test_quantities(v, s, fig, fault=fault_name, t0=onset,
                         title=f"{s.upper()} on {args.cycle}, fault {args.fault}, seed {args.seed} "
                               "(HIL over virtual CAN)")
    print(f"figure: {fig}")
    print(f"CAN log (the ECU's record of the bus): {log}")
    print(f"verdicts: {out}")
    return 0


def _onset(fault: str) -> float | None:
    if "@" in fault:
        try:
            return float(fault.rsplit("@", 1)[1])
        except ValueError:
            return None
    return None
