"""The plant's bus timing (hybridiag.sim.bus_timing) and its frames (nodes.plant.encode_drive)."""

from __future__ import annotations

import numpy as np
import pytest
from hybridiag.sim import bus_timing as bt
from hybridiag.sim import simulate

from hybridiag.can.codec import TS, Codec
from hybridiag.can.sampler import Sampler
from hybridiag.errors import InputError
from hybridiag.nodes.plant import encode_drive


def test_each_sender_has_its_phase_drift_and_jitter_within_the_bounds():
    s = bt.senders(7)
    assert {x.name for x in s} == {"engine", "tcu", "bms", "inverter", "ems"}
    assert all(0 <= x.phase < TS and abs(x.drift) <= 100e-6 and x.jitter == 0.003 for x in s)
    assert len({x.phase for x in s}) == len(s)
    assert bt.senders(7) == s and bt.senders(8) != s          # seeded
    sched = bt.schedule(8001, 7)                               # 100 s
    for m in sched:
        d = np.diff(m.t)
        assert (d > TS - 0.0031).all() and (d < TS + 0.0031).all()
        assert (np.diff(m.counter) == 1).all()
        assert (m.t >= m.t_meas).all() and (m.t - m.t_meas <= 0.003 + 3 * 0.00026 + 1e-12).all()
    snd = {x.name: x for x in s}
    eec1 = next(m for m in sched if m.name == "EEC1")
    # its period is Ts (1 + drift): over 100 s the sender slips drift x 100 s
    slope = np.polyfit(eec1.counter, eec1.t_meas, 1)[0]
    assert slope == pytest.approx(TS * (1 + snd["engine"].drift), rel=1e-9)


def test_loss_and_a_sender_that_stops():
    sched = {m.name: m for m in bt.schedule(8001, 3, loss=0.05, stops={"bms": 40.0})}
    b = sched["HD_BATT1"]
    assert b.t_meas.max() < 40.0
    e = sched["HD_EM1"]
    lost = (e.counter.max() + 1) - len(e.counter)
    assert 0.03 * 8000 < lost < 0.07 * 8000                  # counters keep counting
    with pytest.raises(InputError):
        bt.schedule(100, 0, stops={"gps": 1.0})
    with pytest.raises(InputError):
        bt.schedule(100, 0, loss=1.0)
    with pytest.raises(InputError):
        bt.senders(0, jitter=0.02)


def test_the_bus_serialises_frames():
    t = np.array([0.0, 0.0, 0.0001, 0.01])
    assert np.allclose(bt.serialise(t, 0.00026), [0.0, 0.00026, 0.00052, 0.01])


def test_real_frames_sample_back_to_the_drive_and_the_lost_ones_are_counted():
    df = simulate("ftp75", seed=4, duration=30)
    f = encode_drive(df, 4, bus_timing="real", loss=0.01)
    assert f.ndim == 1 and (np.diff(f["t"]) >= 0.00026 - 1e-12).all()
    s = Sampler()
    tab = s.feed(f)
    assert abs(len(tab) - len(df)) <= 2
    lost = sum(s.stats.lost.values())
    assert 0.5 * 0.01 * len(f) < lost < 2 * 0.01 * len(f)
    # a held value is the plant's within one period: gear (a held command) equals the
    # drive's gear at the sample or the one before
    g = tab["gear"].to_numpy()[5:-5]
    k = np.round(tab["t"].to_numpy()[5:-5] / TS).astype(int)
    ok = (g == df["gear"].to_numpy()[k]) | (g == df["gear"].to_numpy()[k - 1]) | np.isnan(g)
    assert ok.mean() > 0.99
    assert Codec.default().plant_messages()


@pytest.mark.parametrize("command", ["sim", "plant", "hil", "demo"])
def test_real_timing_is_the_default_of_the_commands_and_burst_stays_selectable(command):
    import argparse
    import importlib

    from hybridiag.cli import COMMANDS

    p = argparse.ArgumentParser()
    importlib.import_module(COMMANDS[command][0]).add_arguments(p)
    need = ["--cycle", "ftp75", "--out", "x.log"] if command == "sim" else []
    assert p.parse_args(need).bus_timing == "real"
    assert p.parse_args(need + ["--bus-timing", "burst"]).bus_timing == "burst"


def test_a_sender_that_stops_and_lost_frames_under_alignment_invalidate_and_never_alarm():
    # the common instant is held back at most align_lag by the silent sender, then its
    # signals go stale: the tests that need them turn invalid, no test alarms
    from hybridiag import Diagnoser

    df = simulate("ftp75", seed=303, duration=90)
    f = encode_drive(df, 303, bus_timing="real", loss=0.02, stops={"bms": 45.0})
    s = Sampler()
    tab = s.feed(f)
    after = tab["t"].to_numpy() > 45.0 + 0.1
    assert tab.loc[after, "I_b_sens"].isna().all() and tab.loc[~after, "I_b_sens"].notna().mean() > 0.99
    assert np.isfinite(tab.loc[after, "w_em_sens"]).mean() > 0.99      # the others keep coming
    v = Diagnoser("ds1").run(tab)
    assert not v[[c for c in v.columns if c.startswith("alarm_")]].to_numpy().any()
    assert not v.loc[after, "valid_ds1_t3"].any() and v.loc[after, "valid_ds1_t1"].mean() > 0.5
