"""`hybridiag campaign` end to end on a short drive, and its bad-input errors."""

import pandas as pd

from hybridiag.campaign import COLUMNS
from hybridiag.cli import main


def test_short_campaign_isolates_a_sensor_fault(tmp_path, capsys):
    out = tmp_path / "c.csv"
    rc = main(["campaign", "--cycle", "ftp75", "--systems", "ds1", "--faults", "f_em_U_sens",
               "--duration", "460", "--seeds", "1", "--seed-base", "7", "--jobs", "1", "--quiet",
               "--out", str(out)])
    assert rc == 0
    t = pd.read_csv(out, keep_default_na=False)
    assert list(t.columns) == COLUMNS
    assert set(t.fault) == {"f_em_U_sens", "none"}
    row = t[t.fault == "f_em_U_sens"].iloc[0]
    assert row.detected and row.isolated and row.diagnosis == "f_em_U_sens"
    assert 0 <= float(row.t_detect) <= float(row.t_isolate) < 60
    free = t[t.fault == "none"].iloc[0]
    assert free.false_alarms == 0 and free.diagnosis == ""
    assert "wrote 2 rows" in capsys.readouterr().out


def test_bad_options_are_one_line_errors(tmp_path, capsys):
    cases = [
        ["--cycle", "mars"], ["--systems", "ds9"], ["--faults", "f_nope"], ["--seeds", "0"],
        ["--duration", "-5"], ["--out", str(tmp_path / "x.xlsx")], ["--out", "/nonexistent/dir/x.csv"],
    ]
    for extra in cases:
        args = ["campaign", "--out", str(tmp_path / "c.csv"), *extra]
        # later options win in argparse, so the bad --out replaces the good one
        assert main(args) == 2, extra
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("hybridiag: error:"), (extra, err)


def test_a_campaign_through_the_bus_with_real_timing_isolates_and_raises_no_false_alarm(tmp_path):
    # the drives go as CAN frames, each ECU on its own clock, through the C sampler
    out = tmp_path / "c.csv"
    rc = main(["campaign", "--cycle", "ftp75", "--systems", "ds1,ds2", "--faults", "f_em_U_sens",
               "--duration", "460", "--seeds", "1", "--seed-base", "301", "--jobs", "1", "--quiet",
               "--bus-timing", "real", "--out", str(out)])
    assert rc == 0
    t = pd.read_csv(out, keep_default_na=False)
    assert (t[t.fault == "none"].false_alarms == 0).all()
    assert (t[t.fault == "none"].diagnosis == "").all()
    row = t[(t.fault == "f_em_U_sens") & (t.system == "ds1")].iloc[0]
    assert row.isolated and 0 <= float(row.t_isolate) < 60
