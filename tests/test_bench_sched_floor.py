"""bench/bench_sched_floor.py: the floor builds, runs on a grid and is stopped early; a late
verdict is put on the machine only when its window overlaps a stall of the floor."""

from __future__ import annotations

import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import bench_sched_floor as bsf  # noqa: E402


def test_overlapping_windows_and_stalls():
    stalls = np.array([[1.0, 1.2], [5.0, 5.01], [2.0, 3.0]])
    win = np.array([[0.0, 0.9], [0.9, 1.05], [1.1, 1.15], [3.0, 4.0], [2.9, 3.1], [4.0, 6.0], [6.0, 7.0]])
    assert bsf.overlapping(win, stalls).tolist() == [False, True, True, False, True, True, False]
    assert not bsf.overlapping(win, np.zeros((0, 2))).any()


@pytest.mark.skipif(not (shutil.which("cc") or shutil.which("gcc")), reason="no C compiler")
def test_floor_runs_on_its_grid_and_stops_early():
    cpu = min(os.sched_getaffinity(0))
    f = bsf.Floor(60.0, cpus=[cpu], priority=0, period_s=0.005)  # priority 0: no SCHED_FIFO needed
    time.sleep(0.3)
    r = f.stop()
    assert not r.errors, r.errors
    due, woke = r.due[cpu], r.woke[cpu]
    assert 20 <= len(due) < 12000 and (woke >= due).all()
    assert np.allclose(np.diff(due), 0.005, atol=1e-9)
    w = r.window(float(due[5]), float(due[10]))
    assert len(w.due[cpu]) == 6
    assert any(line.startswith(f"floor cpu{cpu}:") for line in r.lines())
