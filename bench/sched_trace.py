"""Who held the CPU while the floor waited: the kernel's context switches of a HIL run.

:class:`SchedTrace` records ``sched:sched_switch`` on every CPU with ``perf record -a -k
CLOCK_MONOTONIC`` (the clock of time.monotonic(); root or perf_event_paranoid <= -1) for
the run. For each stall of the floor (bench/sched_floor.c, a SCHED_FIFO 90 thread
whose timer was due at ``due`` and which ran only at ``woke``), the switch that finally
put it on its CPU names what ran there before it: its ``prev`` task.

- ``idle`` (pid 0): the guest had nothing to run on that CPU, yet a real-time thread
  whose timer was due did not run: the vCPU itself was not running: the hypervisor's
  time, booked as steal or not;
- another task: it held the CPU past the floor's due time; a user-space task is
  preempted at once by a real-time wake-up, so it was in the kernel (``preempt=none``
  lets kernel code run on to its next rescheduling point), or the hypervisor took the
  vCPU while it ran.

The trace also samples every CPU once a millisecond it runs (``cpu-clock``): a stall
with (nearly) no samples on its CPU is time the vCPU did not run at all — the
hypervisor's, booked as steal or not — marked ``(vCPU off)``; one whose samples lie
mostly in the kernel is guest kernel code, named by its function (``(kernel: SYM)``).
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import tempfile
from collections import Counter
from dataclasses import dataclass

import numpy as np

FLOOR_COMM = "sched_floor"
SAMPLE_NS = 1_000_000  # cpu-clock: one sample per ms a CPU runs (idle included)
_LINE = re.compile(r"\[(\d+)\]\s+([\d.]+):\s+(?:sched:sched_switch:\s+)?prev_comm=(.*?) "
                   r"prev_pid=(-?\d+) .*?==> next_comm=(.*?) next_pid=(-?\d+) ")
_SAMPLE = re.compile(r"\s*(.*?)\s+(-?\d+)\s+\[(\d+)\]\s+([\d.]+):\s+cpu-clock\S*:\s+([0-9a-f]+)\s+(\S+)")


@dataclass
class Switches:
    cpu: np.ndarray
    t: np.ndarray
    prev_pid: np.ndarray
    next_pid: np.ndarray
    prev_comm: list[str]
    next_comm: list[str]
    # cpu-clock samples: where each CPU was, once a millisecond it ran
    s_cpu: np.ndarray = None
    s_t: np.ndarray = None
    s_kernel: np.ndarray = None   # the sample's ip is the kernel's
    s_comm: list = None
    s_sym: list = None


def parse(text, stalls: np.ndarray | None = None) -> Switches:
    """``perf script -F comm,pid,cpu,time,event,ip,sym,trace`` lines (a string or an
    iterable of lines): sched_switch and cpu-clock (either alone is fine). With
    ``stalls`` ((n, 2) intervals, s), only what :func:`holders` needs is kept: the
    switches into the floor and the samples inside a stall (a 30 min trace has millions)."""
    rows, samples = [], []
    lines = text.splitlines() if isinstance(text, str) else text
    if stalls is not None and len(stalls):
        order = np.argsort(stalls[:, 0])
        s0, s1 = stalls[order, 0], np.maximum.accumulate(stalls[order, 1])
    for line in lines:
        m = _LINE.search(line)
        if m:
            if stalls is None or m.group(5) == FLOOR_COMM:
                rows.append(m.groups())
            continue
        m = _SAMPLE.match(line)
        if m:
            if stalls is not None:
                t = float(m.group(4))
                i = np.searchsorted(s0, t) - 1 if len(stalls) else -1
                if i < 0 or s1[i] < t:
                    continue
            samples.append(m.groups())
    z = np.zeros(0)
    if rows:
        cpu, t, pc, pp, nc, npid = zip(*rows)
        sw = Switches(np.array(cpu, dtype=int), np.array(t, dtype=float), np.array(pp, dtype=int),
                      np.array(npid, dtype=int), list(pc), list(nc))
    else:
        sw = Switches(z.astype(int), z, z.astype(int), z.astype(int), [], [])
    if samples:
        comm, _, cpu, t, ip, sym = zip(*samples)
        sw.s_cpu, sw.s_t = np.array(cpu, dtype=int), np.array(t, dtype=float)
        sw.s_kernel = np.array([int(x, 16) >= 0xFFFF800000000000 for x in ip])
        sw.s_comm, sw.s_sym = list(comm), list(sym)
    else:
        sw.s_cpu, sw.s_t, sw.s_kernel, sw.s_comm, sw.s_sym = z.astype(int), z, z.astype(bool), [], []
    return sw


class SchedTrace:
    def __init__(self):
        self.error = None
        self._dir = tempfile.mkdtemp(prefix="hd-sched-")
        self._path = os.path.join(self._dir, "perf.data")
        perf = shutil.which("perf")
        if perf is None:
            self.error = "no perf on PATH"
            self._p = None
            return
        self._p = subprocess.Popen([perf, "record", "-q", "-e", "sched:sched_switch",
                                    "-e", f"cpu-clock/period={SAMPLE_NS}/", "-a",
                                    "-k", "CLOCK_MONOTONIC", "-o", self._path],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

    def stop(self, floor=None, min_ms: float = 1.0) -> Switches | None:
        """End the recording and read it; with the floor's result, keep only what its
        stalls (> min_ms) need."""
        if self._p is None:
            return None
        self._p.send_signal(signal.SIGINT)
        _, err = self._p.communicate()
        stalls = None
        if floor is not None:
            got = [floor.stalls(c, min_ms) for c in floor.due]
            stalls = np.concatenate(got) if got else np.zeros((0, 2))
        try:
            if not os.path.exists(self._path):
                self.error = f"perf record: {err.strip()[-200:] or 'no data'}"
                return None
            p = subprocess.Popen(["perf", "script", "-i", self._path, "-F",
                                  "comm,pid,cpu,time,event,ip,sym,trace"], stdout=subprocess.PIPE,
                                 stderr=subprocess.DEVNULL, text=True)
            sw = parse(p.stdout, stalls)
            p.wait()
            return sw
        finally:
            shutil.rmtree(self._dir, ignore_errors=True)


def holders(sw: Switches, floor, windows: np.ndarray, cpus, hil_tids=(), min_ms: float = 1.0) -> list[str]:
    """Per window (start, end): what held a CPU of ``cpus`` from the floor at the floor's
    worst stall (> min_ms) overlapping the window: 'idle', 'HIL', a task's name, or ''
    (no stall, or no switch into the floor recorded)."""
    out = [""] * len(windows)
    if sw is None or not len(sw.t):
        return out
    is_floor = np.array([c == FLOOR_COMM for c in sw.next_comm])
    hil = set(int(t) for t in hil_tids if t)
    best = np.zeros(len(windows))
    for c in cpus:
        if c not in floor.due:
            continue
        due, woke = floor.due[c], floor.woke[c]
        late = (woke - due) * 1e3
        into = np.flatnonzero(is_floor & (sw.cpu == c))  # the switches that put the floor on c
        ti = sw.t[into]
        for k, (a, b) in enumerate(windows):
            i0, i1 = np.searchsorted(due, a - 0.2), np.searchsorted(due, b, side="right")
            for j in range(i0, i1):
                if woke[j] <= a or late[j] <= min_ms or late[j] <= best[k]:
                    continue
                s = np.searchsorted(ti, due[j])  # the first switch into the floor after it was due
                if s >= len(ti) or ti[s] > woke[j] + 0.001:
                    continue
                e = into[s]
                pid = int(sw.prev_pid[e])
                best[k] = late[j]
                name = "idle" if pid == 0 else "HIL" if pid in hil else sw.prev_comm[e]
                out[k] = name + _ran(sw, c, due[j], woke[j])
    return out


def _ran(sw: Switches, cpu: int, t0: float, t1: float) -> str:
    """What the CPU's cpu-clock samples say of [t0, t1]: '' without samples recorded;
    ' (vCPU off)' when it took fewer than a quarter of the samples that a running CPU
    takes (the vCPU was not running: the hypervisor's, booked as steal or not); else
    ' (kernel: SYM)' / ' (user)' where most of them were."""
    if sw.s_t is None or not len(sw.s_t):
        return ""
    m = (sw.s_cpu == cpu) & (sw.s_t > t0) & (sw.s_t < t1)
    expect = (t1 - t0) * 1e9 / SAMPLE_NS
    got = int(m.sum())
    if got < 0.25 * expect:
        return " (vCPU off)"
    k = np.flatnonzero(m)
    kern = [sw.s_sym[i] for i in k if sw.s_kernel[i]]
    if 2 * len(kern) >= got:
        return f" (kernel: {Counter(kern).most_common(1)[0][0]})"
    return " (user)"


def summary(names: list[str]) -> str:
    got = Counter(n or "not seen" for n in names)
    return ", ".join(f"{n} {k}" for n, k in got.most_common())
