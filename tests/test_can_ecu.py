"""The ECU node: bad input on the bus, DM11, and CLI errors."""

from __future__ import annotations

import threading
import time

import numpy as np
import pandas as pd
import pytest

from hybridiag.can import dm1, j1939
from hybridiag.can import frames as fr
from hybridiag.can.bus import frames_to_messages, open_bus, send_all
from hybridiag.can.codec import TS, Codec, checksum
from hybridiag.nodes.ecu import EcuNode, EcuRunner


def _plant(duration, faults=(), seed=1):
    from hybridiag.sim import simulate

    df = simulate("ftp75", faults=faults, seed=seed, duration=duration)
    return df, Codec.default().encode(df)


def _bad_stream(frames):
    """The plant's frames with every kind of bad input mixed in."""
    c = Codec.default()
    rng = np.random.default_rng(7)
    t = frames["t"]
    em = c.by_name["HD_EM1"]
    keep = ~((frames["id"] == em.frame_id) & (t > 60.0) & (t < 80.0))   # a message that stops
    f = frames[keep].copy()
    n_dlc = 0
    spd = np.flatnonzero(f["id"] == c.by_name["HD_SPD1"].frame_id)[1000:1010]
    f["dlc"][spd] = 6                                                  # wrong DLC
    n_dlc += len(spd)
    extra = []
    unknown = fr.empty(50)                                              # unknown ids, spread out
    unknown["t"] = np.linspace(1, 100, 50)
    unknown["id"] = rng.integers(0, 2**29, 50) | 0x00FE0000
    unknown["id"] &= ~np.uint32(0x00010000)                           # keep them off our PGNs
    unknown["ext"] = 1
    unknown["dlc"] = 8
    extra.append(unknown)
    garbage = fr.empty(200)                                             # garbage on our own ids
    garbage["t"] = np.linspace(2, 110, 200) + 0.001
    pl = c.plant_messages()
    prop = [m for m in pl if m.crc is not None]
    garbage["id"] = [prop[i % len(prop)].frame_id for i in range(200)]
    garbage["ext"] = 1
    garbage["dlc"] = 8
    garbage["data"] = rng.integers(0, 256, (200, 8))
    u = garbage["data"].copy().view("<u8").reshape(-1)
    for i in range(200):   # a garbage frame whose checksum happens to fit would be a value: make it fail
        m = prop[i % len(prop)]
        good = int(checksum(u[i:i + 1], m.pgn)[0])
        nib = (int(u[i]) >> 60) & 0xF
        if nib == good:
            garbage["data"][i][7] ^= 0x10
    extra.append(garbage)
    err = fr.empty(20)
    err["t"] = np.linspace(3, 90, 20)
    err["flags"] = fr.FLAG_ERROR
    extra.append(err)
    burst = fr.empty(10_000)                                            # a burst at one instant
    burst["t"] = 100.0 + 0.001
    burst["id"] = 0x18FEF1AA
    burst["ext"] = 1
    burst["dlc"] = 8
    extra.append(burst)
    allf = np.concatenate([f] + extra)
    allf = allf[np.argsort(allf["t"], kind="stable")]
    return allf, {"dlc": n_dlc, "garbage": 200, "error": 20, "unknown": 50 + 10_000}


@pytest.fixture(scope="module")
def bad_run():
    df, frames = _plant(140.0)
    stream, counts = _bad_stream(frames)
    chan = f"hd-test-bad-{time.monotonic_ns()}"
    ecu_bus = open_bus("virtual", chan)
    tx = open_bus("virtual", chan)
    node = EcuNode("ds1")
    stop = threading.Event()
    runner = EcuRunner(node, ecu_bus, stop=stop)
    th = threading.Thread(target=runner.run, daemon=True)
    th.start()
    try:
        for i in range(0, len(stream), 2000):
            send_all(tx, frames_to_messages(stream[i:i + 2000]))
        deadline = time.monotonic() + 60
        while runner.received < len(stream) and time.monotonic() < deadline:
            time.sleep(0.02)
        alive = th.is_alive()
    finally:
        stop.set()
        th.join(10)
        tx.shutdown()
        ecu_bus.shutdown()
    return df, node, runner, counts, alive


def test_ecu_keeps_running_and_counts_bad_input(bad_run):
    df, node, runner, counts, alive = bad_run
    assert alive and runner.error is None
    st = node.sampler.stats
    assert st.bad_dlc == counts["dlc"]
    assert st.bad_checksum == counts["garbage"]
    assert st.error_frames == counts["error"]
    assert st.unknown_ids == counts["unknown"]
    assert st.lost["HD_EM1"] == pytest.approx(20.0 / TS, abs=2)
    assert st.lost["HD_SPD1"] == counts["dlc"]
    assert len(node.verdict_table()) == len(df)


def test_missing_data_invalidates_and_never_alarms(bad_run):
    df, node, runner, counts, alive = bad_run
    v = node.verdict_table()
    gap = (v["t"] > 60.0 + 6 * TS) & (v["t"] < 80.0)
    before = (v["t"] > 30.0) & (v["t"] < 60.0)
    valid = [c for c in v.columns if c.startswith("valid_")]
    lost_tests = [c for c in valid if v.loc[before, c].mean() > 0.3 and not v.loc[gap, c].any()]
    assert lost_tests, "no test became invalid while HD_EM1 was missing"
    span = node.sampler.stats.stale_spans["I_em_sens"]
    assert len(span) == 1 and 60.0 < span[0][0] < 60.2 and 79.8 < span[0][1] < 80.0
    alarms = [c for c in v.columns if c.startswith("alarm_")]
    assert not v[alarms].to_numpy().any()
    assert (v["dtc_ds1"] == "").all()


def test_dm11_clears_the_dtc_and_dm1_follows():
    df, frames = _plant(150.0, faults=["f_em_R=-0.5@30"])
    c = Codec.default()
    rq = c.by_name["RQST"]
    t_clear = 80.0 + 0.001
    req = c.frames_of(rq, c.pack(rq, {"RQST_PGN": np.array([j1939.PGN_DM11])}, n=1), np.array([t_clear]))
    stream = np.concatenate([frames, req])
    stream = stream[np.argsort(stream["t"], kind="stable")]
    node = EcuNode("ds1")
    out = []
    for i in range(0, len(stream), 997):
        out.append(node.handle(stream[i:i + 997]))
    out.append(node.flush())
    sent = np.concatenate(out)
    v = node.verdict_table()
    assert node.stats.dm11_received == 1
    assert (v.loc[(v["t"] > 60) & (v["t"] < 80), "dtc_ds1"] == "f_em_R").all()
    right_after = v[(v["t"] > t_clear) & (v["t"] < t_clear + 0.2)]
    assert (right_after["dtc_ds1"] == "").all()
    assert v["dtc_ds1"].iloc[-1] == "f_em_R"          # the fault is still there: confirmed again
    tl = dm1.dm1_timeline(sent)
    cleared = [d for d in tl if abs(d.t - t_clear) < 0.01]
    assert cleared and cleared[0].faults == () and not cleared[0].amber
    assert tl[-1].faults == ("f_em_R",)


def test_verdict_frames_decode_back_to_the_verdicts():
    df, frames = _plant(20.0)
    node = EcuNode("ds2")
    sent = np.concatenate([node.handle(frames), node.flush()])
    v = node.verdict_table()
    c = Codec.default()
    got = c.decode_table(sent, "HD_DS2_A")
    assert len(got) == len(v)
    np.testing.assert_allclose(got["Tn_ds2_t1"], np.minimum(v["Tn_ds2_t1"], 16.063), atol=5e-4)
    assert (got["valid_ds2_t2"].to_numpy() == v["valid_ds2_t2"].to_numpy()).all()
    assert (got["t"].to_numpy() > v["t"].to_numpy() + TS / 2).all()


def test_ecu_cli_bad_options_are_one_line_errors(capsys):
    from hybridiag.cli import main

    assert main(["ecu", "--system", "ds1", "--interface", "nonexistent_if", "--idle-stop", "0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot open CAN bus" in err[0]
    assert main(["ecu", "--system", "ds1", "--interface", "udp_multicast"]) == 2
    assert main(["ecu", "--system", "ds1", "--out", "x.xlsx", "--idle-stop", "0.1",
                 "--interface", "virtual", "--channel", "hd-cli-test"]) == 2
    assert "unknown format" in capsys.readouterr().err
    assert main(["hil", "--log", "x.txt"]) == 2


def test_ecu_cli_runs_and_flushes_on_idle(tmp_path):
    from hybridiag.cli import main

    df, frames = _plant(5.0)
    chan = f"hd-cli-{time.monotonic_ns()}"
    out, log = tmp_path / "v.csv", tmp_path / "b.log"
    tx = open_bus("virtual", chan)
    res = {}
    th = threading.Thread(target=lambda: res.setdefault("rc", main(
        ["ecu", "--system", "ds3", "--interface", "virtual", "--channel", chan, "--out", str(out),
         "--log", str(log), "--idle-stop", "3", "-q"])))  # idle counts from the start: > the sleep
    th.start()
    time.sleep(0.5)
    send_all(tx, frames_to_messages(frames))
    th.join(30)
    tx.shutdown()
    assert res["rc"] == 0
    v = pd.read_csv(out)
    assert len(v) == len(df) and "Tn_ds3_t6" in v.columns
    assert sum(1 for _ in open(log)) > len(frames)


def test_bus_options_follow_python_can_environment(monkeypatch):
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "hd-env-test")
    bus = open_bus()
    try:
        assert "hd-env-test" in str(bus.channel_info)
    finally:
        bus.shutdown()


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_ecu_cli_stops_cleanly_on_signals_and_writes_its_files(tmp_path, sig):
    import signal
    import subprocess
    import sys

    out, log = tmp_path / "v.parquet", tmp_path / "b.log"
    p = subprocess.Popen([sys.executable, "-m", "hybridiag", "ecu", "--system", "ds2",
                          "--interface", "virtual",
                          "--out", str(out), "--log", str(log)], stderr=subprocess.PIPE, text=True)
    line = p.stderr.readline()
    assert "listening" in line
    p.send_signal(getattr(signal, sig))
    err = p.communicate(timeout=30)[1]
    assert p.returncode == 0, err
    assert "Traceback" not in err and "0 samples" in err
    assert list(pd.read_parquet(out).columns)[:2] == ["t", "r_ds2_t1"]
    assert log.exists()
