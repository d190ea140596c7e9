"""--rt-priority: SCHED_FIFO for a node's loop thread, refused in one line, back to normal."""

from __future__ import annotations

import os
import threading

import pytest

from hybridiag.errors import InputError
from hybridiag.nodes import rt


def test_priority_range_is_checked():
    for bad in (0, 100, -1):
        with pytest.raises(InputError, match="1..99"):
            rt.check_rt(bad)
    rt.check_rt(None)
    rt.check_rt(50)


def test_refused_is_one_line_and_runs_on(monkeypatch, capsys):
    def refuse(*_a):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    assert rt.realtime_thread(10) is False
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--rt-priority 10" in err[0] and "running without" in err[0]
    assert rt.realtime_thread(None) is False


def test_fifo_for_the_calling_thread_only_and_back():
    got = {}

    def body():
        got["rt"] = rt.realtime_thread(5)
        got["policy"] = os.sched_getscheduler(0)
        rt.normal_thread()
        got["after"] = os.sched_getscheduler(0)

    main_policy = os.sched_getscheduler(0)
    th = threading.Thread(target=body)
    th.start()
    th.join()
    if not got["rt"]:
        pytest.skip("SCHED_FIFO not permitted here (needs root or CAP_SYS_NICE)")
    assert got["policy"] == os.SCHED_FIFO and got["after"] == os.SCHED_OTHER
    assert os.sched_getscheduler(0) == main_policy  # the test's own thread untouched


def test_ecu_cli_refuses_a_bad_priority(capsys):
    from hybridiag.cli import main

    assert main(["ecu", "--system", "ds1", "--rt-priority", "0"]) == 2
    assert "--rt-priority must be 1..99" in capsys.readouterr().err


def test_sleep_until_is_absolute():
    import time

    t = time.monotonic()
    rt.sleep_until(t - 1.0)                      # passed: returns at once
    assert time.monotonic() - t < 0.05
    due = time.monotonic() + 0.03
    rt.sleep_until(due)
    assert time.monotonic() >= due


def test_lock_memory_in_a_process_of_its_own():
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-c", "from hybridiag.nodes.rt import lock_memory; "
                        "print(lock_memory())"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0
    out, err = p.stdout.strip(), p.stderr.strip()
    assert out in ("True", "False")
    assert (out == "True") == (not err)  # refused: one line says so
    assert len(err.splitlines()) <= 1
