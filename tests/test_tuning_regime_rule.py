"""The regime rule on the shipped values (docs/tuning.md "The regime rule").

4.1.2's E{s} = E{|r|} - nu < 0 must hold in every operating regime a test is valid in,
not only as a mean over a whole tuning drive: a regime where it fails makes T climb for as
long as the truck stays there. tools/tune_cusum.py bins the fault-free tuning samples by
vehicle speed and gives every test that reads w_gb_sens a minimum speed v_min
([diagnosis.v_min]) below which it is not valid. Here, on the first 600 s of the FTP75
tuning drive (tuning seed 1000, through the bus with real timing, as the tuner sees it):
every speed bin with at least 20 s of CUSUM updates has a mean |r| below nu, and no
CUSUM updates below v_min. A 1 m/s creep (not a tuning drive) shows what the validity
keeps out: without it DS3 T3's mean |r| there is above nu and it alarms.
"""


import numpy as np
import pandas as pd
import pytest
from hybridiag.sim import simulate
from tool_modules import load_tool

from hybridiag import params
from hybridiag.runtime import Diagnoser

P = params.load()
TS = float(P["timing"]["Ts"])
HOLDOFF_N = int(round(float(P["diagnosis"]["cusum_holdoff"]) / TS))
MIN_BIN_N = int(round(20.0 / TS))


TUNER = load_tool("tune_cusum")
SYSTEMS = ("ds1", "ds2", "ds3")
V_MIN = {s: TUNER.shipped_v_min(s) for s in SYSTEMS}


def _drive(cycle, seed: int = 1000, duration: float | None = None) -> pd.DataFrame:
    return TUNER.through_bus(simulate(cycle, seed=seed, noise=True, duration=duration), seed, "real")


@pytest.fixture(scope="module")
def tuning_drive():
    df = _drive("ftp75", duration=600.0)
    return df, {s: Diagnoser(s).run(df) for s in SYSTEMS}


@pytest.fixture(scope="module")
def creep():
    """Up to 1 m/s in 10 s, 300 s at 1 m/s (first gear), stop: fault-free, noise on."""
    t = np.arange(0.0, 321.0)
    v = np.clip(t / 10.0, 0.0, 1.0)
    v[t > 310] = 0.0
    return _drive(pd.DataFrame({"time_s": t, "speed_mps": v, "grade": 0.0}))


def test_the_dynamic_tests_have_a_speed_validity():
    assert all(V_MIN[s][t] > 0 for s, t in (("ds2", "t3"), ("ds2", "t4"), ("ds3", "t3"), ("ds3", "t4")))


def test_every_speed_bin_holds_the_mean_rule(tuning_drive):
    df, runs = tuning_drive
    speed = TUNER.vehicle_speed(df)
    bad = {}
    for s, v in runs.items():
        for t in Diagnoser(s).tests:
            nu = float(P["diagnosis"][s][t]["nu"])
            r = np.abs(v[f"r_{s}_{t}"].to_numpy(dtype=float))
            act = TUNER.cusum_active(v, s, t, HOLDOFF_N) & np.isfinite(r)
            for lo, hi, n, m in TUNER.regime_table([r[act]], [speed[act]]):
                if n >= MIN_BIN_N and not m < nu:
                    bad[f"{s} {t} {lo:g}-{hi:g} m/s"] = round(m / nu, 3)
    assert not bad, f"E{{|r|}} >= nu (4.1.2) in a speed regime the test is valid in: {bad}"


def test_no_cusum_update_below_v_min(tuning_drive, creep):
    df, runs = tuning_drive
    runs = {"ftp75": (df, runs), "creep": (creep, {s: Diagnoser(s).run(creep) for s in SYSTEMS})}
    for name, (d, vs) in runs.items():
        speed = TUNER.vehicle_speed(d)
        for s, v in vs.items():
            for t, vmin in V_MIN[s].items():
                if vmin > 0:
                    act = TUNER.cusum_active(v, s, t, HOLDOFF_N)
                    # the core's condition reads the sensor through the 0.1 s lag of Fig 4.5
                    assert not (act & (speed < vmin - 0.5)).any(), f"{s} {t} updates below v_min on {name}"


def test_without_the_validity_a_creep_breaks_the_rule(creep):
    """The check has teeth: at 1 m/s DS3 T3's mean |r| exceeds nu and it alarms, fault-free,
    unless its v_min keeps it invalid there."""
    speed = TUNER.vehicle_speed(creep)
    nu = float(P["diagnosis"]["ds3"]["t3"]["nu"])
    free = TUNER.tuned("ds3", {}, {t: 0.0 for t in V_MIN["ds3"]}).run(creep)
    act = TUNER.cusum_active(free, "ds3", "t3", HOLDOFF_N) & (speed < 2.0)
    assert act.sum() > 200.0 / TS
    assert np.mean(np.abs(free["r_ds3_t3"].to_numpy())[act]) > nu
    assert free["alarm_ds3_t3"].any()
    shipped = Diagnoser("ds3").run(creep)
    assert not shipped[[f"alarm_ds3_{t}" for t in V_MIN["ds3"]]].to_numpy().any()
