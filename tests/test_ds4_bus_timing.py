"""Diagnosis system 4 through a bus with real timing (docs/ch6.md "Through the bus"):
the request T_em_req and the sensors come from different senders, the request up to a
period behind the torque it caused, so the observers take the inputs' timing as
measurement noise ([observers] skew_c, skew_s). Without it a fault-free drive alarms."""

import numpy as np
import pytest
from hybridiag.sim import simulate
from tool_modules import load_tool

from hybridiag._core import load_core
from hybridiag.errors import InputError
from hybridiag.nodes.plant import sample_drive
from hybridiag.observers import diagnose_ds4, run_observers
from hybridiag.params import load

SEED = 100  # a tuning seed of tools/tune_ds4.py, never an evaluation seed


@pytest.fixture(scope="module")
def bus_drive():
    d = simulate("ftp75", machine="map", seed=SEED, duration=300)
    return d, sample_drive(d, SEED, "real")


def _calib(**fields):
    ffi, lib = load_core("float")
    c = ffi.new("hd_ds4_calib *")
    ffi.memmove(c, lib.hd_ds4_calib_default_ptr(), ffi.sizeof("hd_ds4_calib"))
    for k, v in fields.items():
        setattr(c, k, v)
    return c


def _max_tn(df, calib):
    """Largest T/J of each test with the shipped nu, J (the runtime's CUSUM holds while
    the test is invalid, as tools/tune_ds4.py's does)."""
    tune = load_tool("tune_ds4")
    p = load()["diagnosis"]["ds4"]
    r, _ = run_observers(df, calib=calib)
    act = tune.active(df, calib)
    out = []
    for j in range(3):
        nu, J = p[f"t{j + 1}"]["nu"], p[f"t{j + 1}"]["J"]
        out.append(tune._cusum_1(np.where(act, np.abs(100.0 * r[:, j]) - nu, 0.0)).max() / J)
    return np.array(out)


def test_shipped_calibration_takes_the_bus_timing_into_account():
    c = _calib()
    Ts = load()["timing"]["Ts"]
    obs = load()["observers"]
    assert c.skew_c == pytest.approx(obs["skew_c"] / Ts) and c.skew_c > 0
    assert c.skew_s == pytest.approx(obs["skew_s"] / Ts) and c.skew_s > 0


def test_fault_free_real_timing_is_quiet_only_with_the_timing_noise(bus_drive):
    plant, bus = bus_drive
    o = diagnose_ds4(bus)
    tn = max(o[f"Tn_ds4_t{i}"].max() for i in (1, 2, 3))
    assert tn < 0.8 and not o[[f"alarm_ds4_t{i}" for i in (1, 2, 3)]].to_numpy().any()
    assert o["dtc_ds4"].iloc[-1] == ""
    # the numpy CUSUM over the C observers is the runtime's on this drive
    assert _max_tn(bus, _calib()).max() == pytest.approx(tn, rel=0.02)
    # the same observers taking every input as read at one instant alarm on that drive
    assert _max_tn(bus, _calib(skew_c=0.0, skew_s=0.0)).max() > 10.0
    # on the plant's own samples the timing noise changes little
    assert _max_tn(plant, _calib()).max() < 0.8


def test_a_timing_noise_out_of_its_range_is_refused(bus_drive):
    plant, _ = bus_drive
    for bad in ({"skew_c": -1.0}, {"skew_s": float("nan")}, {"skew_c": 5.0}):
        with pytest.raises(InputError, match="out of its ranges"):
            run_observers(plant.iloc[:100], calib=_calib(**bad))


def test_shipped_offsets_lie_above_the_mean_residual(bus_drive):
    """4.1.2's rule as a mean (tools/tune_ds4.py rejects E{|r|} >= nu on every fault-free
    tuning drive): on this fault-free tuning drive, through the bus and on the plant's
    samples, each test's nu exceeds its mean lagged |r| where the test is valid."""
    p = load()["diagnosis"]["ds4"]
    tune = load_tool("tune_ds4")
    c = _calib()
    for df in bus_drive:
        r, _ = run_observers(df, calib=c)
        act = tune.active(df, c)
        for j in range(3):
            assert np.abs(100.0 * r[act, j]).mean() < p[f"t{j + 1}"]["nu"]
