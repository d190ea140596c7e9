"""A user's own DBC: the signals each system needs are checked before the replay; a
system that would run invalid is refused with the list; a signal map renames."""

from __future__ import annotations

import pandas as pd
import pytest

from hybridiag.can.codec import Codec, dbc_path
from hybridiag.cli import main
from hybridiag.formats.writers import write_frames
from hybridiag.signals import SENSORS


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    from hybridiag.sim import simulate

    d = tmp_path_factory.mktemp("dbc")
    df = simulate("ftp75", faults=["f_b_U_sens_a@20"], seed=4, noise=True, duration=60)
    log = d / "d.mcap"
    write_frames(Codec.default().encode(df), log)
    renamed = d / "mine.dbc"
    renamed.write_text(dbc_path().read_text().replace("U_b_sens_a", "BattVoltA"))
    return log, renamed


def _cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return rc, out, err


def test_a_missing_signal_refuses_the_system_with_the_list(drive, capsys, tmp_path):
    log, dbc = drive
    rc, out, err = _cli(capsys, "replay", log, "--dbc", dbc, "--system", "ds3", "--out",
                        tmp_path / "r.parquet", "-q")
    assert rc == 2 and out == ""
    assert len(err.strip().splitlines()) == 1
    assert "ds3" in err and "U_b_sens_a (tests t1, t4)" in err and "BattVoltA" in err
    assert not (tmp_path / "r.parquet").exists()


def test_a_system_that_does_not_need_it_still_runs(drive, capsys):
    log, dbc = drive
    rc, out, err = _cli(capsys, "replay", log, "--dbc", dbc, "--system", "ds1", "-q")
    assert rc == 0, err


def test_the_signal_map_gives_the_verdicts_of_the_packaged_dbc(drive, capsys, tmp_path):
    log, dbc = drive
    m = tmp_path / "map.toml"
    m.write_text('[signals]\nU_b_sens_a = "BattVoltA"\n')
    a, b = tmp_path / "mapped.parquet", tmp_path / "packaged.parquet"
    rc, _, err = _cli(capsys, "replay", log, "--dbc", dbc, "--signal-map", m, "--system", "ds3",
                      "--out", a, "-q")
    assert rc == 0, err
    assert _cli(capsys, "replay", log, "--system", "ds3", "--out", b, "-q")[0] == 0
    got, ref = pd.read_parquet(a), pd.read_parquet(b)
    pd.testing.assert_frame_equal(got, ref, check_exact=True)
    assert ref["valid_ds3_t1"].mean() > 0.9 and ref["alarm_ds3_t1"].any()  # the fault is seen


@pytest.mark.parametrize("text,msg", [
    ('[signals]\nnot_a_signal = "X"\n', "not a signal of the vocabulary"),
    ("signals = 3\n", "needs a [signals] table"),
    ("[signals\n", "not TOML"),
    ('[signals]\nU_b_sens_a = "X"\nU_b_sens_b = "X"\n', "mapped twice"),
])
def test_bad_signal_maps_are_one_line(drive, capsys, tmp_path, text, msg):
    log, dbc = drive
    m = tmp_path / "map.toml"
    m.write_text(text)
    rc, _, err = _cli(capsys, "replay", log, "--dbc", dbc, "--signal-map", m, "-q")
    assert rc == 2 and msg in err and len(err.strip().splitlines()) == 1


def test_needs_agree_with_the_thesis_transcription():
    """The needs the check uses (hybridiag.systems, from which the C table is generated)
    against the thesis's sensors per test, transcribed apart in the same declaration."""
    from hybridiag.systems import spec

    checked = 0
    for system in ("ds1", "ds2", "ds3"):
        for t in spec(system).tests:
            if not t.thesis:  # a test beyond the thesis (DS3 T7) has no transcription
                assert t.what.startswith("beyond the thesis"), (system, t.name)
                continue
            assert {s for s in t.needs if s in SENSORS} == set(t.thesis["sensors"]), (system, t.name)
            checked += 1
    assert checked == 4 + 4 + 6  # Tables 4.3, 4.5, 4.7
