"""HIL over the virtual bus: a full FTP75 as fast as possible, f_em_R at 400 s on DS1.

One run serves the checks: nothing is lost, the fault is isolated and confirmed, the
verdicts equal sample for sample those of the replay of the log the run recorded, and
the recorded logs open in python-can and `cantools decode`.
"""

from __future__ import annotations

import subprocess
import sys

import can
import numpy as np
import pandas as pd
import pytest

from hybridiag.can import dm1
from hybridiag.can.codec import dbc_path
from hybridiag.can.sampler import Sampler
from hybridiag.nodes.hil import run_hil


def test_full_ftp75_hil_over_the_virtual_bus(tmp_path):
    # one test, so that pytest-xdist runs the 30 s HIL once, not once per worker
    log, out = tmp_path / "bus.log", tmp_path / "verdicts.parquet"
    r = run_hil("ftp75", "ds1", faults=["f_em_R=-0.5@400"], realtime=0.0, log=str(log), out=str(out))
    hil = (r, log, out)
    check_full_ftp75_as_fast_as_possible_loses_nothing(hil)
    check_fault_isolated_and_confirmed_after_onset_only(hil)
    check_verdicts_equal_the_replay_of_the_recorded_log_sample_for_sample(hil)
    check_replay_cli_gives_the_same_verdicts(hil, tmp_path)
    check_recorded_log_opens_in_python_can_and_cantools(hil)
    for suffix in (".blf", ".asc", ".mcap"):
        check_other_log_formats_open(hil, tmp_path, suffix)


def check_full_ftp75_as_fast_as_possible_loses_nothing(hil):
    r, _, _ = hil
    assert r.sent_per_message == r.received_per_message
    assert set(r.sent_per_message) >= {"EEC1", "HD_EM1", "HD_CTRL1"}
    assert all(v == len(r.plant) for v in r.sent_per_message.values())
    assert not any(r.lost.values())
    assert len(r.verdicts) == len(r.plant)
    assert r.sampler_stats["stale_samples"] == {}


def check_fault_isolated_and_confirmed_after_onset_only(hil):
    r, _, _ = hil
    v = r.verdicts
    before = v[v["t"] < 400.0]
    assert (before["diag_ds1"] == "").all() and (before["dtc_ds1"] == "").all()
    assert v["dtc_ds1"].iloc[-1] == "f_em_R"
    tl = dm1.dm1_timeline(r.record)
    assert tl[-1].faults == ("f_em_R",) and tl[-1].amber
    assert any(d.faults == () for d in tl)
    assert min(d.t for d in tl if d.faults) > 400.0


def check_verdicts_equal_the_replay_of_the_recorded_log_sample_for_sample(hil):
    from hybridiag import Diagnoser
    from hybridiag.formats.registry import read_all

    r, log, out = hil
    frames = read_all(log)
    s = Sampler()
    smp = pd.concat([s.feed(frames), s.flush()], ignore_index=True)
    replayed = Diagnoser("ds1").run(smp)
    live = pd.read_parquet(out)
    assert len(live) == len(replayed) == len(r.plant)
    j = live.merge(r.plant[["t"]], on="t", how="inner")
    assert len(j) == len(r.plant)              # joins on the plant's t
    # the file keeps r/T/Tn as float32 (the core's float values, exactly; as replay writes)
    pd.testing.assert_frame_equal(live.reset_index(drop=True), replayed.reset_index(drop=True),
                                  check_dtype=False, check_exact=True)


def check_replay_cli_gives_the_same_verdicts(hil, tmp_path):
    from hybridiag.cli import main

    r, log, out = hil
    rep = tmp_path / "rep.parquet"
    assert main(["replay", str(log), "--system", "ds1", "--out", str(rep), "-q"]) == 0
    a = pd.read_parquet(out)
    b = pd.read_parquet(rep)
    cols = [c for c in a.columns if c in b.columns and c != "t"]
    b = b[b.columns.intersection(a.columns)]
    m = a.merge(b, on="t", suffixes=("", "_rep"))
    assert len(m) == len(a)
    for c in cols:
        assert (m[c].to_numpy() == m[f"{c}_rep"].to_numpy()).all() or \
            np.allclose(m[c], m[f"{c}_rep"], equal_nan=True), c


def check_recorded_log_opens_in_python_can_and_cantools(hil):
    r, log, _ = hil
    first = []
    with can.LogReader(str(log)) as rd:
        for i, m in enumerate(rd):
            first.append(m)
            if i > 2000:
                break
    assert first[0].is_extended_id and first[0].timestamp == pytest.approx(0.00625)
    head = "".join(open(log).readlines()[:400])
    p = subprocess.run([sys.executable, "-m", "cantools", "decode", "--single-line", str(dbc_path())],
                       input=head, capture_output=True, text=True, timeout=60)
    assert p.returncode == 0
    assert "EEC1(w_e_sens" in p.stdout and "HD_DS1_A(Tn_ds1_t1" in p.stdout and "DM1(" in p.stdout
    assert "Unknown" not in p.stdout


def check_other_log_formats_open(hil, tmp_path, suffix):
    from hybridiag.formats.registry import read_all
    from hybridiag.nodes.ecu import write_log

    r, _, _ = hil
    part = r.record[:5000]
    path = tmp_path / f"bus{suffix}"
    write_log(part, str(path))
    if suffix != ".mcap":
        with can.LogReader(str(path)) as rd:
            assert sum(1 for _ in rd) == len(part)
    back = read_all(path)
    assert len(back) == len(part)
    # BLF keeps its start time in milliseconds: compare times from the first frame
    np.testing.assert_allclose(back["t"] - back["t"][0], part["t"] - part["t"][0], atol=2e-6)
    assert (back["data"] == part["data"]).all()


def test_real_timing_hil_node_equals_the_replay_of_its_log_and_isolates(tmp_path):
    # each ECU of the truck on its own clock: the C node and the replay of the log it
    # recorded align the samples the same way, sample for sample
    from hybridiag import Diagnoser
    from hybridiag.formats.registry import read_all

    log, out = tmp_path / "bus.log", tmp_path / "verdicts.parquet"
    r = run_hil("ftp75", "ds1", faults=["f_em_U_sens=-20@60"], duration=120, realtime=0.0,
                log=str(log), out=str(out), bus_timing="real", seed=305)
    assert r.sent_per_message == r.received_per_message
    # EEC1/ETC2 have no counter: their "lost" counts windows a jittering sender left
    # without its frame; the messages with a counter lose nothing
    assert not any(v for m, v in r.lost.items() if m not in ("EEC1", "ETC2"))
    s = Sampler()
    smp = pd.concat([s.feed(read_all(log)), s.flush()], ignore_index=True)
    replayed = Diagnoser("ds1").run(smp)
    live = pd.read_parquet(out)
    n = min(len(live), len(replayed))
    assert n >= len(r.plant) - 2
    # the node's last window closes at the quiet bus, the replay's at the end of the file
    pd.testing.assert_frame_equal(live.iloc[:n - 1].reset_index(drop=True),
                                  replayed.iloc[:n - 1].reset_index(drop=True),
                                  check_dtype=False, check_exact=True)
    v = r.verdicts
    assert not v.loc[v["t"] < 60.0, [c for c in v.columns if c.startswith("alarm_")]].to_numpy().any()
    assert v["dtc_ds1"].iloc[-1] == "f_em_U_sens"
