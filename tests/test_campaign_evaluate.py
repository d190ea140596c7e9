"""Campaign row semantics on hand-made verdict tables (no simulator needed)."""

import math

import numpy as np
import pandas as pd

from hybridiag.campaign import evaluate

SIG = pd.DataFrame({"f_a": [1, 1], "f_b": [0, 1]}, index=["t1", "t2"]).astype(bool)


def verdicts(alarm1, alarm2, dtc):
    n = len(dtc)
    return pd.DataFrame({
        "t": np.arange(n, dtype=float),
        "alarm_dsx_t1": np.array(alarm1, bool), "alarm_dsx_t2": np.array(alarm2, bool),
        "dtc_dsx": dtc,
    })


def test_detected_and_isolated_with_times():
    v = verdicts([0, 0, 0, 1, 1, 1], [0, 0, 0, 0, 0, 0], ["", "", "", "", "f_a", "f_a"])
    row = evaluate(v, "dsx", "f_a", 2.0, SIG)
    assert row["detected"] and row["t_detect"] == 1.0
    assert row["isolated"] and row["t_isolate"] == 2.0
    assert row["diagnosis"] == "f_a" and row["false_alarms"] == 0 and row["spurious_tests"] == ""


def test_false_alarm_before_onset_and_spurious_test():
    v = verdicts([1, 0, 0, 1, 1, 1], [0, 0, 0, 1, 0, 0], ["", "", "", "", "f_b", "f_b"])
    row = evaluate(v, "dsx", "f_a", 2.0, SIG)
    assert row["false_alarms"] == 1
    assert not row["isolated"] and math.isnan(row["t_isolate"])
    assert row["spurious_tests"] == ""  # t2 carries f_a too
    row_b = evaluate(v, "dsx", "f_b", 2.0, SIG)
    assert row_b["spurious_tests"] == "t1"


def test_confirming_another_fault_ever_spoils_isolation():
    v = verdicts([0, 0, 1, 1, 1, 1], [0, 0, 0, 0, 0, 0], ["", "", "f_b", "f_a|f_b", "f_a|f_b", "f_a|f_b"])
    row = evaluate(v, "dsx", "f_a", 2.0, SIG)
    assert row["detected"] and not row["isolated"]


def test_fault_free_counts_every_alarm_onset():
    v = verdicts([1, 0, 1, 0, 0, 0], [0, 0, 0, 0, 1, 1], [""] * 6)
    row = evaluate(v, "dsx", "none", 400.0, SIG)
    assert row["false_alarms"] == 3 and row["detected"]
    assert row["isolated"]  # nothing confirmed


def test_a_dtc_confirmed_before_the_onset_is_no_isolation():
    v = verdicts([1, 1, 1, 1, 1, 1], [0, 0, 0, 0, 0, 0], ["", "f_a", "f_a", "f_a", "f_a", "f_a"])
    row = evaluate(v, "dsx", "f_a", 3.0, SIG)
    assert row["detected"] and not row["isolated"] and math.isnan(row["t_isolate"])
    assert row["false_alarms"] == 1 and row["diagnosis"] == "f_a"
