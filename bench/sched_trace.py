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
  vCPU while it ran: the trace cannot tell these apart, the task's name is given.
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
_LINE = re.compile(r"\[(\d+)\]\s+([\d.]+):\s+prev_comm=(.*?) prev_pid=(-?\d+) .*?==> "
                   r"next_comm=(.*?) next_pid=(-?\d+) ")


@dataclass
class Switches:
    cpu: np.ndarray
    t: np.ndarray
    prev_pid: np.ndarray
    next_pid: np.ndarray
    prev_comm: list[str]
    next_comm: list[str]


def parse(text: str) -> Switches:
    """``perf script -F cpu,time,trace`` lines of sched_switch."""
    rows = [m.groups() for m in map(_LINE.match, text.splitlines()) if m]
    if not rows:
        z = np.zeros(0)
        return Switches(z.astype(int), z, z.astype(int), z.astype(int), [], [])
    cpu, t, pc, pp, nc, npid = zip(*rows)
    return Switches(np.array(cpu, dtype=int), np.array(t, dtype=float), np.array(pp, dtype=int),
                    np.array(npid, dtype=int), list(pc), list(nc))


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
        self._p = subprocess.Popen([perf, "record", "-q", "-e", "sched:sched_switch", "-a",
                                    "-k", "CLOCK_MONOTONIC", "-o", self._path],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

    def stop(self) -> Switches | None:
        if self._p is None:
            return None
        self._p.send_signal(signal.SIGINT)
        _, err = self._p.communicate()
        try:
            if not os.path.exists(self._path):
                self.error = f"perf record: {err.strip()[-200:] or 'no data'}"
                return None
            out = subprocess.run(["perf", "script", "-i", self._path, "-F", "cpu,time,trace"],
                                 capture_output=True, text=True)
            return parse(out.stdout)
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
                out[k] = "idle" if pid == 0 else "HIL" if pid in hil else sw.prev_comm[e]
    return out


def summary(names: list[str]) -> str:
    got = Counter(n or "not seen" for n in names)
    return ", ".join(f"{n} {k}" for n, k in got.most_common())
