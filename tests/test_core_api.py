"""Diagnoser API: names, columns, NaN handling, chunking, precision switch, errors."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import hybridiag
from hybridiag import InputError, systems
from hybridiag.signals import DIAG_INPUTS, FAULTS


def _synthetic(n: int, seed: int = 0) -> pd.DataFrame:
    """A plausible, noisy, gear-changing input table (not a truck: a stress for the API)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.0125
    gear = np.clip((t // 7) % 13, 0, 12)
    df = pd.DataFrame({
        "t": t, "gear": gear, "clutch_ped": np.where((t % 7) < 0.5, 0.0, 1.0),
        "U_em_ctrl": 200 + 20 * np.sin(t), "T_em_req": 50 * np.sin(t), "ice_ctrl": 8000 + 100 * np.sin(t),
        "T_b_ctrl": np.zeros(n), "alpha": 0.01 * np.sin(t / 30), "soc_ctrl": np.full(n, 0.55),
        "m_f_r": t * 1e-3, "w_gb_sens": 20 + rng.normal(0, 0.5, n), "w_e_sens": 100 + rng.normal(0, 0.5, n),
        "w_em_sens": 100 + rng.normal(0, 0.5, n), "I_b_sens": 30 + rng.normal(0, 1, n),
        "I_em_sens": 30 + rng.normal(0, 1, n), "U_em_sens": 200 + 20 * np.sin(t) + rng.normal(0, 1, n),
        "T_em_sens": 15 + rng.normal(0, 1, n), "U_b_sens_a": 255 + rng.normal(0, 1, n),
        "U_b_sens_b": 255 + rng.normal(0, 1, n),
    })
    return df


@pytest.mark.parametrize("system", systems.SYSTEMS)
def test_signature_equals_declaration(system):
    """What the compiled core reports is its declaration (hybridiag/data/systems/)."""
    d = hybridiag.Diagnoser(system)
    spec = systems.spec(system)
    assert d.faults == list(spec.faults)
    assert d.faults == [f for f in FAULTS if f in spec.faults]  # FAULTS order
    assert d.tests == list(spec.test_names)
    expected = pd.DataFrame(
        [[int(f in t.faults) for f in d.faults] for t in spec.tests],
        index=d.tests, columns=d.faults,
    )
    pd.testing.assert_frame_equal(d.signature, expected, check_dtype=False)
    assert set(d.required) == {"gear", *spec.sensors}


@pytest.mark.parametrize("system", ["ds1", "ds2", "ds3"])
def test_run_columns_and_types(system):
    d = hybridiag.Diagnoser(system)
    df = _synthetic(400)
    out = d.run(df)
    n = len(d.tests)
    assert list(out.columns) == ["t"] + d.columns()
    assert len(d.columns()) == 5 * n + len(d.sizes) + 2
    for f in d.sizes:  # a size only with a diagnosis that names its fault
        named = out[f"diag_{system}"].str.split("|").map(lambda x, f=f: f in x) | \
            out[f"dtc_{system}"].str.split("|").map(lambda x, f=f: f in x)
        assert not (out[f"size_{system}_{f}"].notna() & ~named).any()
        assert out[f"size_{system}_{f}"].dtype == np.float64
    for t in d.tests:
        assert out[f"valid_{system}_{t}"].dtype == bool
        assert out[f"alarm_{system}_{t}"].dtype == bool
        assert np.isfinite(out[f"r_{system}_{t}"]).all()
        assert (out[f"T_{system}_{t}"] >= 0).all()
    np.testing.assert_array_equal(out["t"], df["t"])
    assert out.index.equals(df.index)
    assert out[f"diag_{system}"].map(type).eq(str).all()
    assert out[f"dtc_{system}"].map(type).eq(str).all()


def test_missing_required_column_is_an_input_error():
    df = _synthetic(10).drop(columns=["gear", "w_gb_sens"])
    with pytest.raises(InputError, match="gear, w_gb_sens"):
        hybridiag.Diagnoser("ds1").run(df)


def test_missing_optional_column_is_unavailable():
    # DS3 does not read the EM voltage sensor: without it, nothing changes
    df = _synthetic(300)
    a = hybridiag.Diagnoser("ds3").run(df)
    b = hybridiag.Diagnoser("ds3").run(df.drop(columns=["U_em_sens", "T_em_sens"]))
    pd.testing.assert_frame_equal(a, b)
    # DS1 Test 4 needs soc_ctrl: without the column it is never valid, and no exception
    c = hybridiag.Diagnoser("ds1").run(df.drop(columns=["soc_ctrl"]))
    assert not c["valid_ds1_t4"].any() and c["valid_ds1_t1"].all()


def test_nan_makes_the_tests_that_need_it_invalid():
    df = _synthetic(200)
    df.loc[50:59, "U_em_sens"] = np.nan
    df.loc[60, "U_em_sens"] = np.inf
    out = hybridiag.Diagnoser("ds1").run(df)
    bad = np.zeros(len(df), bool)
    bad[50:61] = True
    assert not out["valid_ds1_t1"][bad].any()
    assert out["valid_ds1_t1"][~bad].all()
    ref = hybridiag.Diagnoser("ds1").run(_synthetic(200))
    assert out["valid_ds1_t3"].equals(ref["valid_ds1_t3"])  # T3 does not read U_em_sens
    assert np.isfinite(out.filter(regex="^(r|T|Tn)_").to_numpy()).all()


def test_non_numeric_column_is_an_input_error():
    df = _synthetic(5)
    df["w_gb_sens"] = "fast"
    with pytest.raises(InputError, match="w_gb_sens"):
        hybridiag.Diagnoser("ds1").run(df)


def test_bad_system_and_precision():
    with pytest.raises(InputError):
        hybridiag.Diagnoser("ds9")
    with pytest.raises(InputError):
        hybridiag.Diagnoser("ds1", precision="half")
    with pytest.raises(InputError):
        hybridiag.Diagnoser("ds1").run({"gear": [1]})


@pytest.mark.parametrize("system", ["ds1", "ds2", "ds3"])
def test_chunked_run_equals_one_run(system):
    df = _synthetic(3000, seed=1)
    one = hybridiag.Diagnoser(system).run(df)
    d = hybridiag.Diagnoser(system)
    parts = [d.run(df.iloc[a:b]) for a, b in ((0, 1), (1, 777), (777, 778), (778, 3000))]
    pd.testing.assert_frame_equal(pd.concat(parts), one)


def test_step_equals_run():
    df = _synthetic(120, seed=2)
    one = hybridiag.Diagnoser("ds2").run(df)
    d = hybridiag.Diagnoser("ds2")
    rows = [d.step(r) for r in df.to_dict("records")]
    got = pd.DataFrame(rows)
    pd.testing.assert_frame_equal(got, one.reset_index(drop=True), check_dtype=False)
    # NaN / None / missing keys are unavailable in step too
    r = d.step({"gear": None, "w_gb_sens": float("nan"), "I_b_sens": 1.0, "I_em_sens": 1.0,
                "U_em_sens": 1.0, "w_e_sens": 1.0})
    assert r["valid_ds2_t2"] is False and r["valid_ds2_t1"] is False


def test_reset_and_state_size():
    d = hybridiag.Diagnoser("ds1")
    df = _synthetic(500)
    a = d.run(df)
    d.reset()
    b = d.run(df)
    pd.testing.assert_frame_equal(a, b)
    assert d.state_size > 0 and d.state_size == d._ffi.sizeof("hd_state")


def test_dtc_latched_until_clear():
    """T1 and T4 of DS1 alarm together: f_em_U_sens alone, confirmed after 1 s, kept
    after the alarms fall, cleared by clear_dtc (DM11)."""
    n = 400
    base = {k: np.zeros(n) for k in DIAG_INPUTS}
    base.update(soc_ctrl=np.full(n, 0.5), U_b_sens_a=np.full(n, 256.0), U_b_sens_b=np.full(n, 256.0))
    df = pd.DataFrame(base)
    df.loc[:199, "U_em_sens"] = 300.0  # U_em,sens - U_em,ctrl = 300 V; T_em,sens U~ - 0 >> nu
    df.loc[:199, "T_em_sens"] = 100.0
    d = hybridiag.Diagnoser("ds1")
    out = d.run(df)
    alone = out["diag_ds1"] == "f_em_U_sens"
    first = int(np.argmax(alone.to_numpy()))
    assert alone.any()
    dtc = out["dtc_ds1"].to_numpy()
    assert (dtc[: first + 79] == "").all() and dtc[first + 79] == "f_em_U_sens"
    assert (dtc[first + 79 :] == "f_em_U_sens").all()
    d.reset()  # CUSUMs restart, the DTC stays latched
    quiet = d.run(df.iloc[200:])
    assert (quiet["diag_ds1"] == "").all() and (quiet["dtc_ds1"] == "f_em_U_sens").all()
    d.clear_dtc()
    after = d.run(df.iloc[200:])
    assert (after["dtc_ds1"] == "").all()


def test_float_and_double_agree_on_synthetic_input():
    df = _synthetic(4000, seed=3)
    for s in ("ds1", "ds2", "ds3"):
        f = hybridiag.Diagnoser(s).run(df)
        d = hybridiag.Diagnoser(s, precision="double").run(df)
        for t in hybridiag.Diagnoser(s).tests:
            np.testing.assert_array_equal(f[f"valid_{s}_{t}"], d[f"valid_{s}_{t}"])
            scale = max(1.0, float(np.abs(d[f"r_{s}_{t}"]).max()))
            assert float(np.abs(f[f"r_{s}_{t}"] - d[f"r_{s}_{t}"]).max()) <= 1e-3 * scale, (s, t)


@pytest.mark.parametrize("system", ["ds1", "ds2", "ds3"])
def test_bad_values_never_give_nan_or_exceptions(system):
    df = _synthetic(2000, seed=4)
    rng = np.random.default_rng(5)
    bad = np.array([np.nan, np.inf, -np.inf, 0.0, 1e300, -1e300, 3e38, 1e7, -1e9, 1e-300])
    for c in DIAG_INPUTS:
        hit = rng.random(len(df)) < 0.05
        df.loc[hit, c] = rng.choice(bad, hit.sum())
    out = hybridiag.Diagnoser(system).run(df)
    num = out.filter(regex="^(r|T|Tn)_").to_numpy()
    assert np.isfinite(num).all()
    assert (out.filter(regex="^T_").to_numpy() >= 0).all()
    ok = {"", "?"} | set(FAULTS)
    assert all(set(x.split("|")) <= ok for x in out[f"diag_{system}"])
