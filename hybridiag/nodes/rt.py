"""The receive/step thread of a node as an ECU task runs it: real-time priority, and no
garbage-collector pause in the loop.

``realtime_thread(priority)`` puts the calling thread under SCHED_FIFO at ``priority``
(1-99; Linux, root or CAP_SYS_NICE / an RLIMIT_RTPRIO allowance): other processes on the
machine then cannot delay it, only interrupts and higher real-time threads can. When the
system refuses, one line on stderr says so and the thread runs on as before. The
kernel's real-time throttling (``kernel.sched_rt_runtime_us``, 95 % by default) keeps a
runaway thread from freezing the machine; the node's loop blocks on the bus anyway.

``normal_thread()`` returns it to the normal scheduler (writing files is no real-time
work). ``quiet_gc()`` moves every object alive at the start of the loop to the
collector's permanent generation (``gc.freeze``): the imported modules, the DBC, the
simulated drive are never scanned again, so the collections that the loop's short-lived
objects trigger stay short (a full collection over the imported packages takes tens of
ms).
"""

from __future__ import annotations

import gc
import os
import sys


def realtime_thread(priority: int | None) -> bool:
    """SCHED_FIFO for the calling thread; False (and one line on stderr) if refused."""
    if not priority:
        return False
    if not hasattr(os, "sched_setscheduler"):
        print("hybridiag: warning: --rt-priority: no SCHED_FIFO on this system; running without",
              file=sys.stderr)
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))  # 0: this thread
    except (PermissionError, OSError) as e:
        print(f"hybridiag: warning: --rt-priority {priority}: {e.strerror or e} (needs root or "
              f"CAP_SYS_NICE); running without", file=sys.stderr)
        return False
    return True


def normal_thread() -> None:
    """Back to SCHED_OTHER (writing the record and the verdicts is no real-time work)."""
    if hasattr(os, "sched_setscheduler") and os.sched_getscheduler(0) == os.SCHED_FIFO:
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass


def quiet_gc() -> None:
    gc.collect()
    gc.freeze()


def add_rt_argument(p) -> None:
    p.add_argument("--rt-priority", type=int, default=None, metavar="N",
                   help="run the receive/step thread under SCHED_FIFO at priority N (1-99), as "
                        "an ECU runs its 12.5 ms task; needs root or CAP_SYS_NICE (default: off)")


def check_rt(priority: int | None) -> None:
    from ..errors import InputError

    if priority is not None and not 1 <= priority <= 99:
        raise InputError(f"--rt-priority must be 1..99, got {priority}")
