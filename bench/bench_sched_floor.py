"""The scheduling floor of this machine: how late a SCHED_FIFO thread that does nothing
else wakes on a 12.5 ms grid, per CPU, and how much CPU the hypervisor stole meanwhile.

    python bench/bench_sched_floor.py [--seconds 60] [--cpus 0,1] [--priority 90]

One process per CPU (bench/sched_floor.c, built here with the system's cc): pinned,
mlockall, SCHED_FIFO, clock_nanosleep(TIMER_ABSTIME) on CLOCK_MONOTONIC, so one late
wake-up does not shift the next. A wake-up more than a period late is a missed period
of the machine itself: nothing in our code can meet a deadline the kernel does not
wake it for. Beside it, /proc/stat's steal time (the time the hypervisor ran other
guests on our vCPUs) is sampled once a second per CPU.

bench/bench_hil.py runs this floor concurrently (``--floor``) and counts how many of
its own late verdicts overlap a stall of the floor. As a module: :class:`Floor`.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "sched_floor.c"
PERIOD_S = 0.0125
STALL_MS = 1.0  # a wake-up this late is a stall of the machine (the floor's p99.9 is ~0.1 ms)


def build_tool(source: Path, out_dir: str) -> str:
    """Compile one of bench/'s C tools (sched_floor.c, hil_probe.c) into out_dir; the
    binary's path."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise SystemExit(f"{source.stem}: no C compiler (cc/gcc) on PATH")
    exe = os.path.join(out_dir, source.stem)
    subprocess.run([cc, "-O2", "-std=gnu11", "-Wall", "-Wextra", "-Werror", str(source), "-o", exe],
                   check=True)
    return exe


def build(out_dir: str) -> str:
    """Compile sched_floor.c into out_dir; the binary's path."""
    return build_tool(SOURCE, out_dir)


def read_steal() -> dict[str, int]:
    """Steal ticks (USER_HZ) per /proc/stat line: 'cpu' (all) and 'cpu0', 'cpu1', ..."""
    out = {}
    try:
        with open("/proc/stat") as f:
            for line in f:
                if not line.startswith("cpu"):
                    break
                p = line.split()
                out[p[0]] = int(p[8]) if len(p) > 8 else 0
    except OSError:
        pass
    return out


@dataclass
class FloorResult:
    period_s: float
    due: dict[int, np.ndarray]        # per CPU: due times, monotonic s
    woke: dict[int, np.ndarray]       # per CPU: wake-up times, monotonic s
    steal_t: np.ndarray               # monotonic s of each /proc/stat sample
    steal: dict[str, np.ndarray]      # per /proc/stat line: steal ticks at each sample
    errors: list[str] = field(default_factory=list)
    cpu_s: dict[int, float] = field(default_factory=dict)  # per CPU: the floor process's CPU time

    def window(self, t0: float, t1: float) -> FloorResult:
        """The wake-ups due in [t0, t1] and the steal samples around it (monotonic s)."""
        keep = {c: (d >= t0) & (d <= t1) for c, d in self.due.items()}
        i0 = max(0, int(np.searchsorted(self.steal_t, t0, side="right")) - 1)
        i1 = min(len(self.steal_t), int(np.searchsorted(self.steal_t, t1, side="left")) + 1)
        return FloorResult(self.period_s, {c: d[keep[c]] for c, d in self.due.items()},
                           {c: w[keep[c]] for c, w in self.woke.items()}, self.steal_t[i0:i1],
                           {n: s[i0:i1] for n, s in self.steal.items()}, self.errors, {})

    def late_ms(self, cpu: int) -> np.ndarray:
        return (self.woke[cpu] - self.due[cpu]) * 1e3

    def stalls(self, cpu: int, min_ms: float = STALL_MS) -> np.ndarray:
        """(due, woke) of the wake-ups later than min_ms: the intervals the machine kept a
        SCHED_FIFO thread on that CPU from running."""
        late = self.late_ms(cpu) > min_ms
        return np.stack([self.due[cpu][late], self.woke[cpu][late]], axis=1)

    def steal_ms(self, line: str = "cpu") -> float:
        s = self.steal.get(line)
        if s is None or len(s) < 2:
            return float("nan")
        return float(s[-1] - s[0]) * 1e3 / os.sysconf("SC_CLK_TCK")

    def steal_max_ms_per_s(self, line: str) -> float:
        s = self.steal.get(line)
        if s is None or len(s) < 2:
            return float("nan")
        d = np.diff(s) * 1e3 / os.sysconf("SC_CLK_TCK") / np.maximum(np.diff(self.steal_t), 1e-9)
        return float(d.max())

    def lines(self) -> list[str]:
        out = []
        wall = float(self.steal_t[-1] - self.steal_t[0]) if len(self.steal_t) > 1 else float("nan")
        per_ms = self.period_s * 1e3
        for cpu in sorted(self.due):
            lat = self.late_ms(cpu)
            if not len(lat):
                continue
            big = np.sort(lat)[::-1][:5]
            out.append(f"floor cpu{cpu}: {len(lat)} wake-ups every {per_ms:g} ms, late [ms] "
                       f"p50 {np.percentile(lat, 50):.3f}  p99 {np.percentile(lat, 99):.3f}  "
                       f"p99.9 {np.percentile(lat, 99.9):.3f}  max {lat.max():.3f}; "
                       f"> {STALL_MS:g} ms: {int(np.count_nonzero(lat > STALL_MS))}, "
                       f"> {per_ms:g} ms (missed periods): {int(np.count_nonzero(lat > per_ms))}; "
                       f"worst {', '.join(f'{x:.1f}' for x in big)}")
            if cpu in self.cpu_s:  # the kernel's own cost of one timed wake-up on this machine
                out.append(f"  CPU per wake-up of the floor on cpu{cpu}: "
                           f"{1e6 * self.cpu_s[cpu] / len(self.due[cpu]):.0f} us")
            line = f"cpu{cpu}"
            out.append(f"  steal cpu{cpu}: {self.steal_ms(line):.0f} ms in {wall:.0f} s "
                       f"({100 * self.steal_ms(line) / 1e3 / wall:.2f} %), worst second "
                       f"{self.steal_max_ms_per_s(line):.0f} ms")
        cpus = sorted(c for c in self.due if len(self.due[c]))
        if len(cpus) > 1:  # a stall on every CPU at once is the whole VM held, not a task
            base = self.stalls(cpus[0])
            both = overlapping(base, np.concatenate([self.stalls(c) for c in cpus[1:]]))
            out.append(f"  stalls (> {STALL_MS:g} ms) of cpu{cpus[0]} while another CPU's floor was "
                       f"stalled too: {int(both.sum())} of {len(base)}")
        out.append(f"  steal all CPUs: {self.steal_ms('cpu'):.0f} ms in {wall:.0f} s")
        out += [f"  floor error: {e}" for e in self.errors]
        return out


class Floor:
    """The floor processes and the steal sampler, running until :meth:`wait`."""

    def __init__(self, seconds: float, cpus=(0, 1), priority: int = 90, period_s: float = PERIOD_S,
                 start: float | None = None):
        self.period_s = period_s
        self.count = max(1, int(round(seconds / period_s)))
        self._dir = tempfile.mkdtemp(prefix="hd-floor-")
        exe = build(self._dir)
        t0 = start if start is not None else time.monotonic() + 0.2
        self.start = t0
        self._procs = {}
        for cpu in cpus:
            path = os.path.join(self._dir, f"cpu{cpu}.bin")
            self._procs[int(cpu)] = (subprocess.Popen(
                [exe, str(int(period_s * 1e9)), str(self.count), str(priority), str(cpu), path,
                 str(int(t0 * 1e9))], stderr=subprocess.PIPE, text=True), path)
        # the steal sampler is a process of its own, not a thread: a thread of the bench's
        # process would hold the GIL at normal priority while the HIL's ECU thread waits
        self._steal_path = os.path.join(self._dir, "steal.txt")
        self._steal0 = (time.monotonic(), read_steal())
        self._sampler = subprocess.Popen([sys.executable, "-c", _SAMPLER, self._steal_path])

    def stop(self) -> FloorResult:
        """End the floor now (SIGTERM: each process writes its wake-ups so far)."""
        for p, _ in self._procs.values():
            if p.poll() is None:
                p.terminate()
        return self.wait()

    def wait(self) -> FloorResult:
        due, woke, errors, cpu_s = {}, {}, [], {}
        for cpu, (p, path) in self._procs.items():
            _, err = p.communicate()
            if p.returncode not in (0, -15):
                errors.append(f"cpu{cpu}: exit {p.returncode}: {err.strip()}")
                continue
            for line in err.strip().splitlines():
                if line.startswith("cpu_us "):
                    cpu_s[cpu] = int(line.split()[1]) * 1e-6
                else:
                    errors.append(f"cpu{cpu}: {line}")
            rec = np.fromfile(path, dtype=np.int64).reshape(-1, 2)
            due[cpu], woke[cpu] = rec[:, 0] * 1e-9, rec[:, 1] * 1e-9
        self._sampler.terminate()
        self._sampler.wait()
        steal = [self._steal0]
        with open(self._steal_path) if os.path.exists(self._steal_path) else open(os.devnull) as f:
            for line in f:
                p = line.split()
                steal.append((float(p[0]), {k: int(v) for k, v in (x.split("=") for x in p[1:])}))
        steal.append((time.monotonic(), read_steal()))
        shutil.rmtree(self._dir, ignore_errors=True)
        names = sorted(set().union(*(s for _, s in steal)))
        return FloorResult(self.period_s, due, woke, np.array([t for t, _ in steal]),
                           {n: np.array([s.get(n, 0) for _, s in steal]) for n in names}, errors,
                           cpu_s)


def overlapping(windows: np.ndarray, stalls: np.ndarray) -> np.ndarray:
    """Per window (start, end): does it overlap any stall (start, end)? Both (n, 2), s."""
    if not len(windows) or not len(stalls):
        return np.zeros(len(windows), dtype=bool)
    order = np.argsort(stalls[:, 0])
    s0, s1 = stalls[order, 0], np.maximum.accumulate(stalls[order, 1])
    # the last stall starting before a window ends; it overlaps if it ends after the window starts
    i = np.searchsorted(s0, windows[:, 1], side="left") - 1
    return (i >= 0) & (s1[np.maximum(i, 0)] > windows[:, 0])


# the steal sampler's process: one line per second (monotonic s, name=ticks ...) until SIGTERM
_SAMPLER = """
import signal, sys, threading, time
stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *_: stop.set())
with open(sys.argv[1], "w", buffering=1) as out:
    while True:
        with open("/proc/stat") as f:
            cells = [line.split() for line in f if line.startswith("cpu")]
        line = " ".join(c[0] + "=" + c[8] for c in cells if len(c) > 8)
        out.write(repr(time.monotonic()) + " " + line + "\\n")
        if stop.wait(1.0):
            break
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--cpus", default=",".join(str(c) for c in sorted(os.sched_getaffinity(0))))
    ap.add_argument("--priority", type=int, default=90, help="SCHED_FIFO priority (0 = normal)")
    ap.add_argument("--period-ms", type=float, default=PERIOD_S * 1e3)
    a = ap.parse_args(argv)
    load0 = os.getloadavg()
    f = Floor(a.seconds, [int(c) for c in a.cpus.split(",")], a.priority, a.period_ms * 1e-3)
    r = f.wait()
    load1 = os.getloadavg()
    print(f"bench_sched_floor: {a.seconds:.0f} s, SCHED_FIFO {a.priority or 'off'}, "
          f"load average before {load0[0]:.2f}, after {load1[0]:.2f} ({os.cpu_count()} cores)")
    for line in r.lines():
        print("  " + line)
    return 1 if r.errors and not r.due else 0


if __name__ == "__main__":
    sys.exit(main())
