"""One bad value cannot fool the diagnosis (fault-free drives): a sample that is not
available, NaN, out of its physical range or a one-sample spike makes the tests that
read it invalid for as long as their state is contaminated, and never an alarm or a DTC.
The rules are the calibration's in_min/in_max/in_slew and lag_settle (params.toml
[inputs], csrc/hd_runtime.c)."""

from __future__ import annotations

import numpy as np
import pytest

from hybridiag import Diagnoser
from hybridiag.can.codec import Codec
from hybridiag.formats.writers import write_frames

TS = 0.0125


@pytest.fixture(scope="module")
def drive():
    from hybridiag.sim import simulate

    return simulate("ftp75", seed=0, duration=400)


@pytest.fixture(scope="module")
def ftp75():
    from hybridiag.sim import simulate

    return simulate("ftp75", seed=0)


# where one NaN of w_gb_sens latched a false DS2 DTC on the full FTP75, seed 0, before
# the lags held through a gap (3 of 117 evenly spread positions)
NAN_SPOTS = (471.0, 985.2125, 1467.275)


def _alarms(system, df):
    out = Diagnoser(system).run(df)
    tests = Diagnoser(system).tests
    alarmed = [t for t in tests if out[f"alarm_{system}_{t}"].any()]
    return alarmed, set(out[f"dtc_{system}"].unique()) - {""}


def test_the_clean_drive_is_quiet(drive):
    for s in ("ds1", "ds2", "ds3"):
        assert _alarms(s, drive) == ([], set()), s


def test_one_not_available_speed_frame_on_the_bus(tmp_path, ftp75):
    # one HD_SPD1 frame with w_gb_sens = 0xFFFF (not available, valid checksum)
    from hybridiag.replay import replay

    drive = ftp75
    c = Codec.default()
    frames = c.encode(drive)
    spd = c.by_name["HD_SPD1"]
    t40 = np.flatnonzero(np.isin(c.lookup(frames["id"]), [spd.index]) & (frames["t"] > NAN_SPOTS[0]))[0]
    one = drive.iloc[[int(round(float(frames["t"][t40]) / TS))]].copy()
    one["w_gb_sens"] = np.nan   # the codec writes "not available"
    f1 = c.encode(one)
    f1 = f1[c.lookup(f1["id"]) == spd.index]
    f1["t"] = frames["t"][t40]
    frames[t40] = f1[0]
    log = tmp_path / "na.log"
    write_frames(frames, log)
    out = replay(log, "ds2")
    assert out.attrs["replay"]["sampler"]["invalid_values"].get("w_gb_sens", 0) >= 1
    assert not out[[c for c in out.columns if c.startswith("alarm_")]].any().any()
    assert set(out["dtc_ds2"].unique()) == {""}


@pytest.mark.parametrize("t", NAN_SPOTS)
def test_a_single_nan_speed_sample_where_it_latched_a_dtc(ftp75, t):
    df = ftp75.copy()
    df.loc[int(round(t / TS)), "w_gb_sens"] = np.nan
    assert _alarms("ds2", df)[1] == set()


@pytest.mark.parametrize("system", ["ds2", "ds3"])
def test_a_single_nan_speed_sample_anywhere(drive, system):
    ks = np.linspace(200, len(drive) - 2000, 25).astype(int)
    for k in ks:
        df = drive.copy()
        df.loc[k, "w_gb_sens"] = np.nan
        assert _alarms(system, df) == ([], set()), (system, k * TS)


@pytest.mark.parametrize("system", ["ds1", "ds2"])
def test_one_voltage_frame_of_1600_v(drive, system):
    df = drive.copy()
    df.loc[int(150 / TS), "U_em_sens"] = 1600.0
    assert _alarms(system, df) == ([], set())


@pytest.mark.parametrize("signal,size", [("U_em_ctrl", 500.0), ("T_b_ctrl", 1e5), ("U_em_sens", 400.0),
                                         ("w_gb_sens", 60.0), ("I_b_sens", 1500.0), ("U_b_sens_a", 300.0)])
@pytest.mark.parametrize("system", ["ds1", "ds2", "ds3"])
def test_one_sample_spikes(drive, system, signal, size):
    for t in (60.0, 150.0, 260.0, 330.0):
        df = drive.copy()
        k = int(t / TS)
        df.loc[k, signal] = df.loc[k, signal] + size
        assert _alarms(system, df) == ([], set()), (signal, t)


def test_nan_bursts_in_the_soc_estimate(drive):
    for t in np.linspace(20, 380, 24):
        df = drive.copy()
        k = int(t / TS)
        df.loc[k:k + 15, "soc_ctrl"] = np.nan
        assert _alarms("ds3", df) == ([], set()), t


def test_a_step_is_accepted_one_sample_later():
    # the spike rule rejects a jump for one sample only: a real step (a sensor offset
    # fault) is seen from the next sample on, and the fault is still found
    from hybridiag.sim import simulate

    df = simulate("ftp75", faults=["f_em_U_sens=20@100"], seed=1, duration=200)
    out = Diagnoser("ds1").run(df)
    assert "f_em_U_sens" in set(out["dtc_ds1"].unique())


def test_spike_rule_in_the_core_itself():
    # through the C API: a value 3 x the slew away for one sample is unavailable there
    d = Diagnoser("ds1")
    base = {"t": 0.0, "gear": 6, "clutch_ped": 1.0, "U_em_ctrl": 100.0, "T_em_req": 0.0, "ice_ctrl": 0.0,
            "T_b_ctrl": 0.0, "alpha": 0.0, "soc_ctrl": 0.5, "m_f_r": 0.0, "w_gb_sens": 20.0,
            "w_e_sens": 70.0, "w_em_sens": 70.0, "I_b_sens": 0.0, "I_em_sens": 0.0, "U_em_sens": 100.0,
            "T_em_sens": 0.0, "U_b_sens_a": 256.0, "U_b_sens_b": 256.0}
    for _ in range(400):
        row = d.step(base)
    assert row["valid_ds1_t1"]
    assert not d.step(dict(base, U_em_sens=400.0))["valid_ds1_t1"]   # the spike
    assert d.step(base)["valid_ds1_t1"]                             # back: accepted
    assert not d.step(dict(base, U_em_sens=400.0))["valid_ds1_t1"]   # a step: one sample
    assert d.step(dict(base, U_em_sens=400.0))["valid_ds1_t1"]       # and then it is data
