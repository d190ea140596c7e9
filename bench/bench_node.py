"""The ECU node's own work per sample: frames -> verdict frames through the C node.

    python bench/bench_node.py [--duration 120] [--system ds1]

Feeds a simulated drive to ``EcuNode.handle`` one sample's frames at a time (what the
bus runner does at 80 Hz) and reports the wall time of each call (p50/p99/max, ms) and
the CPU per sample; then the whole log in one call (``hd_node_run`` over every frame),
which is the C path alone. No bus, no second thread: the HIL bench (bench_hil.py) adds
those.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--system", default="ds1")
    ap.add_argument("--cycle", default="ftp75")
    a = ap.parse_args(argv)
    from hybridiag.nodes.ecu import EcuNode
    from hybridiag.nodes.plant import simulate_frames

    _, f = simulate_frames(a.cycle, ["f_em_R=-0.5@30"], seed=21, duration=a.duration)
    node = EcuNode(a.system)
    lat = np.empty(len(f))
    c0 = time.process_time()
    for k in range(len(f)):
        t0 = time.perf_counter()
        node.handle(f[k])
        lat[k] = time.perf_counter() - t0
    cpu = time.process_time() - c0
    n = node.stats.samples
    ms = lat * 1e3
    print(f"bench_node: {a.cycle} {a.duration:.0f} s, {a.system}, {n} samples, one sample's frames per call")
    print(f"  EcuNode.handle [ms]: p50 {np.percentile(ms, 50):.3f}  p99 {np.percentile(ms, 99):.3f}  "
          f"max {ms.max():.3f}; CPU per sample {1e3 * cpu / max(n, 1):.3f} ms")
    whole = EcuNode(a.system, keep_verdicts=False)
    flat = f.reshape(-1)
    t0 = time.perf_counter()
    whole.handle(flat)
    dt = time.perf_counter() - t0
    print(f"  whole log in one call: {len(flat)} frames, {whole.stats.samples} samples in {dt * 1e3:.1f} ms "
          f"= {1e6 * dt / max(whole.stats.samples, 1):.2f} us per sample (C node incl. packing)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
