"""HIL timing on the virtual bus with 80 Hz pacing: deadline misses and the latency from
a sample's frames to its verdict frames (p50/p99).

    python bench/bench_hil.py [--duration 60] [--realtime 1.0] [--system ds1]

The plant sends sample k at k*Ts/realtime wall seconds; the latency of sample k is the
wall time from the plant sending its frames to the ECU node sending its verdict frames
(decode + sample + C step + encode + send, in one Python process, two threads). A
deadline miss is a verdict later than one period (12.5 ms / realtime) after its frames,
or a plant sample sent more than a period late.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--realtime", type=float, default=1.0)
    ap.add_argument("--system", default="ds1")
    ap.add_argument("--cycle", default="ftp75")
    ap.add_argument("--fast-duration", type=float, default=600.0,
                    help="also run this many seconds as fast as possible (0 = skip)")
    a = ap.parse_args(argv)
    from hybridiag.can.codec import TS
    from hybridiag.nodes.hil import run_hil

    r = run_hil(a.cycle, a.system, faults=["f_em_R=-0.5@30"], duration=a.duration, realtime=a.realtime)
    n = min(len(r.send_times), len(r.verdict_times))
    lat = (np.array(r.verdict_times[:n]) - np.array(r.send_times[:n])) * 1e3
    period_ms = TS * 1e3 / (a.realtime or 1.0)
    late = int(np.count_nonzero(lat > period_ms))
    print(f"bench_hil: {a.cycle} {a.duration:.0f} s, {a.system}, realtime {a.realtime}, virtual bus")
    print(f"  samples {n}, nothing lost: {r.nothing_lost}, wall {r.wall_s:.1f} s")
    p50, p99 = np.percentile(lat, 50), np.percentile(lat, 99)
    print(f"  latency frames -> verdict [ms]: p50 {p50:.2f}  p99 {p99:.2f}  max {lat.max():.2f}")
    print(f"  deadline misses: verdict later than {period_ms:.1f} ms: {late} "
          f"({100 * late / max(n, 1):.2f} %), plant late by > 1 period: {r.deadline_misses}")
    if a.fast_duration:
        f = run_hil(a.cycle, a.system, faults=["f_em_R=-0.5@30"], duration=a.fast_duration, realtime=0.0)
        k = len(f.verdicts)
        sent = sum(f.sent_per_message.values())
        print(f"  as fast as possible, {a.fast_duration:.0f} s of driving: {k} samples, {sent} plant frames "
              f"in {f.wall_s:.1f} s wall (incl. simulation): {k / f.wall_s:.0f} samples/s, "
              f"{a.fast_duration / f.wall_s:.0f}x real time, nothing lost: {f.nothing_lost}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
