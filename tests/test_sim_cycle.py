"""Cycles: built-ins, CSV headers, and one clear InputError per malformed file."""

import pandas as pd
import pytest
from hybridiag.sim import load_cycle

from hybridiag.errors import InputError


def test_builtin_cycles():
    f = load_cycle("ftp75")
    assert list(f.columns) == ["time_s", "speed_mps", "grade"]
    assert f.time_s.iloc[-1] == 1874 and (f.grade == 0).all()
    h = load_cycle("highway")
    assert h.time_s.iloc[-1] == 5400 and h.grade.abs().max() > 0.01


def test_t_v_grade_headers(tmp_path):
    p = tmp_path / "c.csv"
    p.write_text("t,v,grade\n0,0,0\n10,5,0.01\n")
    c = load_cycle(p)
    assert c.speed_mps.tolist() == [0.0, 5.0] and c.grade.tolist() == [0.0, 0.01]
    assert load_cycle(pd.DataFrame({"time_s": [0, 1], "speed_mps": [0, 1]})).grade.tolist() == [0, 0]


@pytest.mark.parametrize("text,msg", [
    ("time_s,grade\n0,0\n1,0\n", "missing column speed_mps"),
    ("speed_mps\n0\n1\n", "missing column time_s"),
    ("time_s,speed_mps\n0,0\n1,fast\n", "not numeric"),
    ("time_s,speed_mps\n0,0\n2,1\n1,1\n", "not strictly increasing"),
    ("time_s,speed_mps\n0,0\n0,1\n", "not strictly increasing"),
    ("time_s,speed_mps\n0,0\n1,-1\n", "negative speed"),
    ("", "empty"),
    ("time_s,speed_mps\n", "no data rows"),
    ("time_s,speed_mps\n0,0\n", "at least two rows"),
    ("time_s,speed_mps,grade\n0,0,0\n1,1,5\n", "grade"),
])
def test_malformed_csv_names_the_problem(tmp_path, text, msg):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(InputError, match=msg):
        load_cycle(p)


def test_missing_file_and_bad_type():
    with pytest.raises(InputError, match="no such file"):
        load_cycle("/nonexistent/cycle.csv")
    with pytest.raises(InputError):
        load_cycle(42)


def test_held_out_cycles():
    """longhaul and wltc are built-in names; longhaul continues highway's trip without
    sharing a sample (highway ends at 5400 s of its own time)."""
    from hybridiag.sim.cycle import BUILTIN, TUNING

    assert set(TUNING) < set(BUILTIN) and {"longhaul", "wltc"} <= set(BUILTIN) - set(TUNING)
    lh = load_cycle("longhaul")
    assert list(lh.columns) == ["time_s", "speed_mps", "grade"]
    assert lh.time_s.iloc[0] == 0 and lh.time_s.iloc[-1] == 43386 and (lh.time_s.diff().dropna() == 1).all()
    assert lh.grade.abs().max() > 0.01 and lh.speed_mps.max() > 30
    assert (lh.speed_mps.iloc[:36000] > 0).sum() > 7 * 3600  # the first 10 h: 7 h of driving
    h = load_cycle("highway")
    # the next second of the same trip: close to highway's last speed, not equal to its rows
    assert abs(lh.speed_mps.iloc[0] - h.speed_mps.iloc[-1]) < 0.5
    assert not (lh.speed_mps.iloc[:5400].to_numpy() == h.speed_mps.to_numpy()[:5400]).all()
    w = load_cycle("wltc")
    assert w.time_s.iloc[-1] == 1800 and (w.grade == 0).all() and abs(w.speed_mps.max() * 3.6 - 131.3) < 0.1


def test_unknown_name_lists_the_built_ins():
    with pytest.raises(InputError, match="built-in cycles: ftp75, highway, longhaul, wltc"):
        load_cycle("nedc")


def test_campaign_takes_a_held_out_cycle(tmp_path):
    import argparse

    from hybridiag.campaign import add_arguments, run

    ap = argparse.ArgumentParser()
    add_arguments(ap)
    with pytest.raises(InputError, match="choose from ftp75, highway, longhaul, wltc"):
        run(ap.parse_args(["--cycle", "nedc", "--out", str(tmp_path / "c.csv")]))
