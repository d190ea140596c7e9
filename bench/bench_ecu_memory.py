"""What a live ECU node keeps in memory per hour of bus.

    python bench/bench_ecu_memory.py [--durations 60 180] [--system ds1] [--keep]

Feeds :class:`hybridiag.nodes.ecu.EcuRunner` one sample's frames per receive (a live
bus at 80 Hz, as fast as possible) through a stand-in for the bus's frame I/O, and
measures, at the end of the loop and before the files are written, the Python memory
still allocated by hybridiag's code since the loop began (tracemalloc) and the process's
RSS growth. Two drives of different length give the growth per hour of bus. ``--keep``
is the Python API's default (the whole history in memory: ``EcuRunner(keep=True)``);
without it the node runs as ``hybridiag ecu`` does (``--log``/``--out`` given: the record
and the verdicts go to their spill files as they come).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import tracemalloc

import numpy as np


class SampleFeed:
    """Frame I/O stand-in: each receive returns one sample's frames; sends are dropped."""

    def __init__(self, frames: np.ndarray, stop: threading.Event, at_end):
        # (the batches are not kept here: numpy would keep each one's buffer export,
        # taken by the C node, alive with it)
        self.frames, self.k, self.stop, self.at_end = frames, 0, stop, at_end

    def recv(self, timeout: float, max_batch: int) -> np.ndarray:  # noqa: ARG002
        if self.k >= len(self.frames):
            self.at_end()
            self.stop.set()
            return self.frames[:0].reshape(-1)
        f = self.frames[self.k].copy()
        self.k += 1
        return f

    def send(self, frames: np.ndarray) -> None:
        pass


def rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def measure(frames: np.ndarray, system: str, keep: bool, outdir: str, virtual: bool = True,
            trace: bool = True) -> dict:
    """tracemalloc's count (trace=True) or the RSS growth alone (tracemalloc's own
    bookkeeping would inflate the RSS)."""
    import can

    from hybridiag.nodes.ecu import EcuNode, EcuRunner

    node = EcuNode(system, keep_verdicts=keep)
    bus = can.Bus(interface="virtual", channel=f"hd-mem-{os.getpid()}-{id(frames)}")
    stop = threading.Event()
    kw = {"keep": keep} if hasattr(EcuRunner, "RECORD_CHUNK") else {}
    runner = EcuRunner(node, bus, log_path=os.path.join(outdir, "bus.log"),
                       out_path=os.path.join(outdir, "v.parquet"), stop=stop, **kw)
    got: dict = {}

    def at_end():
        import gc

        gc.collect()  # what is still reachable, not garbage awaiting a collection
        if trace:
            snap = tracemalloc.take_snapshot().filter_traces(
                [tracemalloc.Filter(True, "*hybridiag*")])
            got["traced"] = sum(s.size for s in snap.statistics("filename")) - got["traced0"]
        got["rss"] = rss_bytes() - got["rss0"]

    runner.io = SampleFeed(frames, stop, at_end)
    runner._virtual = virtual
    if trace:
        tracemalloc.start(1)
        snap0 = tracemalloc.take_snapshot().filter_traces([tracemalloc.Filter(True, "*hybridiag*")])
        got["traced0"] = sum(s.size for s in snap0.statistics("filename"))
    got["rss0"] = rss_bytes()
    runner.run()
    if trace:
        tracemalloc.stop()
    bus.shutdown()
    if runner.error is not None:
        raise runner.error
    got["samples"] = node.stats.samples
    return got


def _rss_in_fresh_process(duration: float, system: str, keep: bool) -> int:
    """RSS growth of an untraced run in a process of its own (in this one the traced run's
    freed memory would be reused and hide the growth)."""
    import subprocess

    code = (f"import sys, tempfile; sys.path.insert(0, {os.path.dirname(__file__)!r}); "
            f"import bench_ecu_memory as b; from hybridiag.nodes.plant import simulate_frames; "
            f"_, f = simulate_frames('ftp75', [], seed=81, duration={duration!r}); "
            f"d = tempfile.mkdtemp(); "
            f"print(b.measure(f, {system!r}, {keep!r}, d, trace=False)['rss'])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return int(out.stdout.split()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", type=float, nargs=2, default=[60.0, 180.0])
    ap.add_argument("--system", default="ds1")
    ap.add_argument("--keep", action="store_true")
    a = ap.parse_args(argv)
    from hybridiag.nodes.plant import simulate_frames

    res = []
    for d in a.durations:
        _, f = simulate_frames("ftp75", [], seed=81, duration=d)
        with tempfile.TemporaryDirectory() as tmp:
            r = measure(f, a.system, a.keep, tmp)
        r["rss"] = _rss_in_fresh_process(d, a.system, a.keep)
        res.append((d, r))
        print(f"  {d:.0f} s: {r['samples']} samples, hybridiag-traced {r['traced'] / 1e6:.3f} MB, "
              f"RSS +{r['rss'] / 1e6:.1f} MB (untraced run)", flush=True)
    (d1, r1), (d2, r2) = res
    per_h = 3600.0 / (d2 - d1)
    print(f"bench_ecu_memory: {a.system}, keep={a.keep}: growth "
          f"{(r2['traced'] - r1['traced']) * per_h / 1e6:.1f} MB per hour of bus (traced), "
          f"{(r2['rss'] - r1['rss']) * per_h / 1e6:.1f} MB per hour (RSS, untraced run)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
