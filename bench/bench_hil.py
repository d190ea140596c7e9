"""HIL timing on the virtual bus with 80 Hz pacing: missed periods and the latency from a
sample's frames to its verdict frames (p50/p99/p99.9/max), where it comes from, and the
ECU's CPU per sample.

    python bench/bench_hil.py [--duration 60] [--system ds1] [--rt-priority 50]
                              [--affinity 1] [--gc freeze|off] [--fast-duration 600]

The plant sends sample k at k*Ts/realtime wall seconds; the latency of sample k is the
wall time from the plant having sent its frames to the ECU node having sent its verdict
frames (one Python process, two threads: the plant's and the ECU's receive/step thread).
It is split per batch the ECU read: bus (plant sent -> the ECU's read returned: the
virtual bus's queue, the thread's wake-up, the GIL), node (the C node on the batch:
sampler, hd_step, packing, the numpy around it) and send (python-can send of the verdict
frames). A missed period is a verdict later than one period (12.5 ms / realtime) after
its frames, or a plant sample sent more than a period late.

``--rt-priority N`` runs both threads under SCHED_FIFO (hybridiag.nodes.rt; as ``hybridiag
ecu/plant/hil --rt-priority``), ``--affinity CPUS`` pins the process, ``--gc off``
disables the collector for the run (the nodes freeze the objects alive at their start in
any case). The machine's load average is printed before and after: the cores are shared.
"""

from __future__ import annotations

import argparse
import gc
import os
import resource
import sys
import time

import numpy as np


def _pct(x: np.ndarray, qs=(50, 99, 99.9)) -> str:
    if not len(x):
        return "n/a"
    return "  ".join(f"p{q:g} {np.percentile(x, q):.3f}" for q in qs) + f"  max {x.max():.3f}"


def _load() -> str:
    a, b, c = os.getloadavg()
    return f"{a:.2f} {b:.2f} {c:.2f} (1/5/15 min, {os.cpu_count()} cores)"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--realtime", type=float, default=1.0)
    ap.add_argument("--system", default="ds1")
    ap.add_argument("--cycle", default="ftp75")
    ap.add_argument("--rt-priority", type=int, default=None, metavar="N",
                    help="SCHED_FIFO priority of the plant and ECU threads (default off)")
    ap.add_argument("--affinity", default=None, metavar="CPUS", help="pin the process, e.g. 1 or 0,1")
    ap.add_argument("--gc", choices=("freeze", "off"), default="freeze",
                    help="freeze: the nodes freeze what is alive at their start (default); "
                         "off: also disable the collector for the run")
    ap.add_argument("--fast-duration", type=float, default=600.0,
                    help="also run this many seconds as fast as possible (0 = skip)")
    a = ap.parse_args(argv)
    from hybridiag.can.codec import TS
    from hybridiag.nodes.hil import run_hil

    if a.affinity:
        os.sched_setaffinity(0, {int(c) for c in a.affinity.split(",")})
    load0 = _load()
    if a.gc == "off":
        gc.disable()
    ru0 = resource.getrusage(resource.RUSAGE_SELF)
    r = run_hil(a.cycle, a.system, faults=["f_em_R=-0.5@30"], duration=a.duration, realtime=a.realtime,
                rt_priority=a.rt_priority, trace=True)
    ru1 = resource.getrusage(resource.RUSAGE_SELF)
    gc.enable()
    load1 = _load()
    n = min(len(r.send_times), len(r.verdict_times))
    send = np.array(r.send_times[:n])
    lat = (np.array(r.verdict_times[:n]) - send) * 1e3
    period_ms = TS * 1e3 / (a.realtime or 1.0)
    late = int(np.count_nonzero(lat > period_ms))
    st = r.ecu_stats
    alarms = int(r.verdicts.filter(like="alarm_").to_numpy().any(axis=1).sum())
    print(f"bench_hil: {a.cycle} {a.duration:.0f} s, {a.system}, realtime {a.realtime}, virtual bus, "
          f"rt-priority {a.rt_priority or 'off'}, affinity {a.affinity or 'all'}, gc {a.gc}")
    print(f"  load average before {load0}; after {load1}")
    print(f"  samples {n}, {r.loss_text}, wall {r.wall_s:.1f} s")
    print(f"  latency frames -> verdict [ms]: {_pct(lat)}")
    print(f"  missed periods: verdict later than {period_ms:.1f} ms: {late} "
          f"({100 * late / max(n, 1):.3f} %), plant sample sent > 1 period late: {r.deadline_misses}")
    tr = np.array(r.ecu_trace or [], dtype=np.float64).reshape(-1, 5)
    if len(tr):
        per = np.repeat(np.arange(len(tr)), tr[:, 3].astype(np.int64))[:n]  # batch of each sample
        m = len(per)
        bus = (tr[per, 0] - send[:m]) * 1e3
        node = (tr[per, 1] - tr[per, 0]) * 1e3
        snd = (tr[per, 2] - tr[per, 1]) * 1e3
        print(f"  where [ms]: bus (sent -> read returned) {_pct(bus)}")
        print(f"              node (C node on the batch)  {_pct(node)}")
        print(f"              send (verdict frames)       {_pct(snd)}")
        worst = np.argsort(lat[:m])[-5:][::-1]
        print("  five worst: " + "; ".join(f"{lat[k]:.2f} = bus {bus[k]:.2f} + node {node[k]:.2f} + "
                                          f"send {snd[k]:.2f}" for k in worst))
    cpu = (ru1.ru_utime + ru1.ru_stime) - (ru0.ru_utime + ru0.ru_stime)
    print(f"  CPU per sample: ECU thread (receive + C node + send) "
          f"{1e3 * r.ecu_cpu_s / max(st.samples, 1):.3f} ms; "
          f"whole process incl. plant and simulation {1e3 * cpu / max(n, 1):.3f} ms")
    print(f"  node: overruns {st.overruns}, late verdicts {st.late_verdicts}, alarms {alarms} samples, "
          f"DTC {r.verdicts[f'dtc_{a.system}'].iloc[-1] if len(r.verdicts) else ''!r}")
    if a.fast_duration:
        t0 = time.monotonic()
        f = run_hil(a.cycle, a.system, faults=["f_em_R=-0.5@30"], duration=a.fast_duration, realtime=0.0)
        k = len(f.verdicts)
        sent = sum(f.sent_per_message.values())
        print(f"  as fast as possible, {a.fast_duration:.0f} s of driving: {k} samples, {sent} plant frames "
              f"in {f.wall_s:.1f} s wall (incl. simulation): {k / f.wall_s:.0f} samples/s, "
              f"{a.fast_duration / f.wall_s:.0f}x real time, {f.loss_text} ({time.monotonic() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
