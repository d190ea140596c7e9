"""The two-process loopback bus (hybridiag.can.loopback) and the HIL with the plant in its
own process: the same frames with the same stamps, nothing lost at either end, the same
verdicts as the in-process HIL."""

from __future__ import annotations

import os
import time

import can
import numpy as np
import pytest

from hybridiag.can import frames as fr
from hybridiag.can.bus import carries_bus_time, frame_io
from hybridiag.can.loopback import CHUNK, LoopbackBus, socket_pair


def _frames(n: int, t0: float = 10.0) -> np.ndarray:
    f = fr.empty(n)
    f["t"] = t0 + np.arange(n) * 1.25e-4
    f["id"] = 0x18F00400 + (np.arange(n) % 7)
    f["ext"] = 1
    f["dlc"] = 8
    f["data"] = (np.arange(n * 8) % 251).reshape(n, 8)
    return f


def _pair():
    a, b = socket_pair()
    return LoopbackBus(a), LoopbackBus(b)


def _take(bus: LoopbackBus, n: int, timeout: float = 5.0) -> np.ndarray:
    parts, got, end = [], 0, time.monotonic() + timeout
    while got < n and time.monotonic() < end:
        f = frame_io(bus).recv(0.05)
        parts.append(f)
        got += len(f)
    return np.concatenate(parts) if parts else fr.empty(0)


def test_frames_cross_whole_with_their_stamps_in_order():
    a, b = _pair()
    try:
        assert carries_bus_time(a) and frame_io(a) is a.io
        sent = [_frames(9), _frames(1, 20.0), _frames(3 * CHUNK + 5, 30.0)]
        for f in sent:
            frame_io(a).send(f)
        got = _take(b, sum(len(f) for f in sent))
        assert got.tobytes() == np.concatenate(sent).tobytes()
        assert not len(frame_io(b).recv(0.0))
    finally:
        a.shutdown()
        b.shutdown()


def test_python_can_messages_both_ways():
    a, b = _pair()
    try:
        m = can.Message(timestamp=1.5, arbitration_id=0x18FEF100, is_extended_id=True, data=b"\x01\x02\x03")
        a.send(m)
        r = b.recv(timeout=1.0)
        assert r is not None and r.arbitration_id == m.arbitration_id and r.data == m.data
        assert r.timestamp == 1.5 and r.is_extended_id
        assert b.recv(timeout=0.0) is None
        frame_io(b).send(_frames(4))
        got = [a.recv(timeout=1.0) for _ in range(4)]
        assert [g.timestamp for g in got] == _frames(4)["t"].tolist()
    finally:
        a.shutdown()
        b.shutdown()


def test_a_peer_that_closed_with_our_frames_unread_still_delivers_its_last():
    """AF_UNIX reports ECONNRESET once when the peer closes with data of ours unread; the
    datagrams it sent before closing are still there and must not be lost."""
    a, b = _pair()
    frame_io(b).send(_frames(5))          # never read by a
    frame_io(a).send(_frames(9, 50.0))    # a's last frames, then a goes
    a.shutdown()
    got = _take(b, 9, timeout=1.0)
    assert got.tobytes() == _frames(9, 50.0).tobytes()
    t = time.monotonic()
    assert not len(frame_io(b).recv(0.05)) and b.io.closed
    assert time.monotonic() - t >= 0.04   # an idle bus, not a busy loop
    assert frame_io(b).send(_frames(2)) == 2  # nobody listens: the frames go nowhere, no error
    b.shutdown()


def test_drain_empties_what_a_paced_sender_never_reads():
    a, b = _pair()
    try:
        for _ in range(50):
            frame_io(a).send(_frames(5))
        time.sleep(0.05)
        assert b.io.drain() == 250
        assert not len(frame_io(b).recv(0.0))
    finally:
        a.shutdown()
        b.shutdown()


def test_across_fork():
    a, b = socket_pair()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        try:
            a.close()
            bus = LoopbackBus(b)
            for k in range(20):
                frame_io(bus).send(_frames(9, float(k)))
            bus.shutdown()
        finally:
            os._exit(0)
    b.close()
    bus = LoopbackBus(a)
    got = _take(bus, 180)
    os.waitpid(pid, 0)
    bus.shutdown()
    assert got.tobytes() == np.concatenate([_frames(9, float(k)) for k in range(20)]).tobytes()


def test_hil_with_the_plant_in_its_own_process_gives_the_same_verdicts():
    from hybridiag.nodes.hil import run_hil

    one = run_hil("ftp75", "ds1", faults=["f_em_R=-0.5@5"], duration=15, realtime=0.0)
    two = run_hil("ftp75", "ds1", faults=["f_em_R=-0.5@5"], duration=15, realtime=0.0, plant_process=True)
    assert two.nothing_lost and two.sent_per_message == one.sent_per_message
    assert two.verdicts.equals(one.verdicts)
    assert two.record.tobytes() == one.record.tobytes()


def test_paced_hil_with_a_plant_process_keeps_its_schedule_and_reports_cpu():
    from hybridiag.nodes.hil import run_hil

    r = run_hil("ftp75", "ds1", duration=1.0, realtime=1.0, plant_process=True, trace=True)
    assert r.nothing_lost and len(r.verdicts) == 81
    assert len(r.due_times) == len(r.send_times) == 81
    due = np.array(r.due_times)
    assert np.allclose(np.diff(due), 0.0125, atol=1e-6)  # the absolute schedule
    assert (np.array(r.send_times) >= due).all()
    assert r.plant_cpu_s > 0 and r.process_cpu_s > 0 and r.ecu_loop_cpu_s >= r.ecu_cpu_s > 0
    # the threads a bench's probe reads: the ECU's loop here, the plant the forked child
    assert r.ecu_tid not in (0, os.getpid()) and r.plant_tid not in (0, os.getpid(), r.ecu_tid)


def test_plant_process_refuses_a_real_interface():
    from hybridiag.errors import HybridiagError
    from hybridiag.nodes.hil import run_hil

    with pytest.raises(HybridiagError, match="only on the virtual bus"):
        run_hil("ftp75", "ds1", duration=0.1, interface="socketcan", channel="vcan9", plant_process=True)


def test_a_failing_plant_process_is_one_line(monkeypatch):
    from hybridiag.errors import HybridiagError
    from hybridiag.nodes import hil

    class Broken:
        def __init__(self, *a, **kw):
            raise ValueError("boom")

    monkeypatch.setattr(hil, "PlantNode", Broken)  # the forked child inherits it
    with pytest.raises(HybridiagError, match=r"^plant process failed: ValueError: boom$"):
        hil.run_hil("ftp75", "ds1", duration=0.5, realtime=1.0, plant_process=True)
