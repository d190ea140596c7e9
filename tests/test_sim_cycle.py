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
