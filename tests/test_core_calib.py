"""The checked-in default calibration is what tools/gen_calib.py makes of params.toml."""

from __future__ import annotations

import math
from pathlib import Path

from tool_modules import load_tool

import hybridiag
from hybridiag import params, systems

ROOT = Path(__file__).resolve().parent.parent


def _gen():
    return load_tool("gen_calib")


def test_generated_calibration_is_up_to_date(tmp_path):
    files = _gen().generate(tmp_path)
    assert {f.name for f in files} == {"hd_calib_default.c", "hd_calib_default.h"}
    for f in files:
        checked_in = (ROOT / "csrc" / f.name).read_text()
        assert f.read_text() == checked_in, f"csrc/{f.name} is stale: run tools/gen_calib.py"


def test_calibration_values_reach_the_core():
    p = params.load()
    for precision, tol in (("float", 1e-6), ("double", 1e-15)):
        d = hybridiag.Diagnoser("ds2", precision=precision)
        cal = d._lib.hd_calib_default_ptr()
        Ts = p["timing"]["Ts"]
        assert math.isclose(cal.Ts, Ts, rel_tol=tol)
        assert math.isclose(cal.a_em, math.exp(-Ts / p["em"]["tau_em"]), rel_tol=tol)
        assert math.isclose(cal.a_reinit, math.exp(-Ts / p["diagnosis"]["tau_reinit"]), rel_tol=tol)
        assert cal.settle_n == round(p["diagnosis"]["clutch_settle"] / Ts) == 240
        assert cal.holdoff_n == round(p["diagnosis"]["cusum_holdoff"] / Ts) == 800
        assert cal.debounce_n == 80
        for si, s in enumerate(systems.SYSTEMS):
            for ti, (name, e) in enumerate(p["diagnosis"][s].items()):
                assert name == f"t{ti + 1}"
                as_real = [float(d._ffi.cast("hd_real", e[k])) for k in ("nu", "J")]
                assert [cal.cusum[si][ti].nu, cal.cusum[si][ti].J] == as_real
        assert [cal.ratios[i] for i in range(12)] == [
            float(d._ffi.cast("hd_real", x)) for x in p["gearbox"]["ratios"]
        ]


def test_calibration_overrides_for_tuning():
    import numpy as np
    import pytest

    from hybridiag import InputError, calib

    c = calib.default()
    t5, t6 = params.load()["diagnosis"]["ds3"]["t5"], params.load()["diagnosis"]["ds3"]["t6"]
    f32 = [float(np.float32(t6[k])) for k in ("nu", "J")]
    assert [c["cusum"][2][5]["nu"], c["cusum"][2][5]["J"]] == f32 and c["settle_n"] == 240
    d = hybridiag.Diagnoser("ds3", calib={"cusum": {"t6": {"nu": 400, "J": 20000}}, "alpha_f": 0.2})
    assert (d._cal.cusum[2][5].nu, d._cal.cusum[2][5].J) == (400.0, 20000.0)
    assert math.isclose(d._cal.alpha_f, 0.2, rel_tol=1e-7)
    assert d._cal.cusum[2][4].nu == float(np.float32(t5["nu"]))  # the rest is the default
    # Tn follows J: the same residuals, T/J with the new J
    import pandas as pd

    from hybridiag.signals import DIAG_INPUTS
    df = pd.DataFrame({k: np.zeros(50) for k in DIAG_INPUTS})
    df["U_b_sens_a"] = 300.0  # DS3 T1: |r| = 300 V
    a = hybridiag.Diagnoser("ds3").run(df)
    b = hybridiag.Diagnoser("ds3", calib={"cusum": {"t1": {"J": 60.0}}}).run(df)
    J0 = c["cusum"][2][0]["J"]
    np.testing.assert_allclose(b["Tn_ds3_t1"], a["Tn_ds3_t1"] * J0 / 60.0, rtol=1e-5)
    for bad in ({"R_em": 0}, {"zzz": 1}, {"cusum": {"t9": {"nu": 1}}}, {"ratios": [1, 2]},
                {"settle_n": 1.5}, {"cusum": {"t1": {"J": -1}}}, {"k_a": "x"}):
        with pytest.raises(InputError):
            hybridiag.Diagnoser("ds3", calib=bad)
