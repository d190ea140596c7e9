"""``hybridiag demo``: the main job in one go, on the embedded default (virtual) bus.

A HIL run (plant and ECU nodes on python-can's in-process virtual bus, as fast as the
bus carries without loss): FTP75, DS1, f_em_R = -0.5 from 400 s. The verdict timeline
is printed as it happens (test alarms and diagnosis changes, one line each), then the
isolated fault with its DTC (SPN/FMI), the thesis-style figure and the recorded log.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
import pandas as pd

from .errors import InputError
from .systems import SYSTEMS


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cycle", default="ftp75", help="driving cycle (default ftp75)")
    p.add_argument("--system", default="ds1", choices=list(SYSTEMS),
                   help="diagnosis system (default ds1)")
    p.add_argument("--fault", default="f_em_R=-0.5@400", help="injected fault (default f_em_R=-0.5@400)")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="only the first S s of the cycle")
    p.add_argument("--outdir", default=os.path.join("out", "demo"),
                   help="where the figure, log and verdicts go (default out/demo)")


class Timeline:
    """Prints alarm and diagnosis changes of a verdict stream, one line each."""

    def __init__(self, system: str, stream=sys.stdout):
        self.system = system
        self.stream = stream
        self._prev: dict[str, object] = {}
        self.lines = 0

    def __call__(self, v: pd.DataFrame) -> None:
        s = self.system
        cols = [c for c in v.columns if c.startswith(f"alarm_{s}_")] + [f"diag_{s}", f"dtc_{s}"]
        events = []
        for order, c in enumerate(cols):
            x = v[c].to_numpy()
            prev = self._prev.get(c, False if c.startswith("alarm_") else "")
            chg = np.flatnonzero(np.concatenate([[x[0] != prev], x[1:] != x[:-1]]))
            events += [(int(i), order, c) for i in chg]
            self._prev[c] = x[-1]
        for i, _, c in sorted(events):
            self._emit(float(v["t"].iloc[i]), c, v[c].iloc[i], v, i)

    def _emit(self, t: float, col: str, val, v: pd.DataFrame, i: int) -> None:
        s = self.system
        if col.startswith("alarm_"):
            test = col[len(f"alarm_{s}_"):]
            tn = float(v[f"Tn_{s}_{test}"].iloc[i])
            msg = f"test {test} {'ALARM' if val else 'clear'} (Tn = {tn:.2f})"
        elif col.startswith("diag_"):
            msg = (f"diagnosis: {val or '(no fault)'}" if val != "?"
                   else "diagnosis: ? (no single fault explains the alarms)")
        else:
            msg = f"confirmed DTC: {val or '(none)'}"
        print(f"  t = {t:8.2f} s  {msg}", file=self.stream, flush=True)
        self.lines += 1


def run(args: argparse.Namespace) -> int:
    from .can import dm1
    from .nodes.hil import run_hil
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
          "virtual CAN bus, as fast as possible")
    tl = Timeline(args.system)
    t0 = time.monotonic()
    r = run_hil(args.cycle, args.system, [args.fault], args.seed, args.duration, "virtual", None, 0.0,
                log, out, on_verdicts=tl)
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
