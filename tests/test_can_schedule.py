"""A receiver that falls behind: frames off their sender's schedule (csrc/hd_sampler.h
"Schedule") make their signals invalid, so the node raises no alarm because of timing.

On the record of a stalled vcan-vm guest (tests/data/README.md) the sampler without the
rule alarms on DS1 long before the fault; with it no test alarms before the onset and
f_em_R is still isolated after it. On a simulated drive, receiver stalls that split a
burst at the largest torque steps raise DS1 T3/T4 at least fourfold without the rule and
not at all with it. Through the stalls the sample grid keeps time (a window holding
frames off schedule does not close early, so a clump is not one sample per burst). A bus
that keeps time (real timing with 1 % loss, bursts) keeps every sample as it is.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hybridiag.sim import simulate

from hybridiag import Diagnoser
from hybridiag.can import codec as cd
from hybridiag.can.sampler import Sampler
from hybridiag.formats.registry import read_all
from hybridiag.nodes.ecu import EcuNode
from hybridiag.nodes.plant import encode_drive

DATA = Path(__file__).parent / "data"
SEED = 510  # fresh for these checks (the seed ledger: 500+), not a tuning or evaluation seed


def _run(frames, **kw):
    s = Sampler(**kw)
    tab = pd.concat([s.feed(frames), s.flush()], ignore_index=True)
    return Diagnoser("ds1").run(tab), s.stats


def _keeps_time(frames, res) -> None:
    """The grid keeps time through the stalls: one sample per Ts of the input frames' span
    (a window that closed early on each clumped burst would run it ahead)."""
    inputs = [m.frame_id for m in cd.Codec.default().plant_messages()]
    t = frames["t"][np.isin(frames["id"], inputs)]
    periods = (float(t[-1]) - float(t[0])) / cd.TS
    assert abs((len(res) - 1) - periods) <= 1e-3 * periods


def _alarms(res) -> tuple[np.ndarray, np.ndarray]:
    t = res["t"].to_numpy() - float(res["t"].iloc[0])
    return t, res.filter(like="alarm_").to_numpy().any(axis=1)


def test_the_stalled_guests_record_raises_no_alarm_before_the_fault():
    frames = read_all(DATA / "vcan_stall_ds1_0-30s.log.gz")   # the fault comes at 60 s
    old, old_stats = _run(frames, schedule=False)
    t, alarm = _alarms(old)
    assert alarm.any() and 20.0 < t[alarm][0] < 30.0         # what the node did: T4 from 25 s
    assert old_stats.off_schedule_frames == 0
    res, stats = _run(frames)
    assert not _alarms(res)[1].any()
    assert res.filter(like="Tn_").to_numpy().max() < 0.5
    assert stats.off_schedule_frames > 3000 and 500 < stats.off_schedule_samples < len(res)
    _keeps_time(frames, res)
    # the node (the same C sampler inside hd_node) in the record's order, and its statistics
    node = EcuNode("ds1")
    node.handle(frames)
    node.flush()
    live = node.verdict_table()
    assert not live.filter(like="alarm_").to_numpy().any()
    _keeps_time(frames, live)
    assert node.stats.off_schedule == node.sampler.stats.off_schedule_samples > 500


def test_the_stalled_guests_record_still_isolates_the_fault_where_its_input_is_good():
    frames = read_all(DATA / "vcan_stall_ds1_56-66s.log.gz")  # f_em_R from 4 s in
    res, stats = _run(frames)
    t, alarm = _alarms(res)
    assert stats.off_schedule_samples > 100
    _keeps_time(frames, res)
    assert alarm.any() and 4.0 < t[alarm][0] < 5.0
    assert res["diag_ds1"].iloc[-1] == "f_em_R"


def _split_stalls(frames: np.ndarray, at, hold: float = 0.03) -> np.ndarray:
    """A receiver stall at each burst in ``at``: from its HD_BATT1 frame on (HD_EM1's torque
    already in), the frames of the next ``hold`` s come at its end, 20 us apart, the way
    canplayer catches up after its guest stalled."""
    batt = cd.Codec.default().by_name["HD_BATT1"].frame_id
    g = frames.reshape(len(frames) // 9, 9)
    t = g["t"].reshape(-1).copy()
    for k in at:
        s0 = g["t"][k, int(np.flatnonzero(g["id"][k] == batt)[0])] - 1e-6
        held = np.flatnonzero((t >= s0) & (t < s0 + hold))
        t[held] = s0 + hold + np.arange(len(held)) * 2e-5
        t = np.maximum.accumulate(t)
    out = frames.reshape(-1).copy()
    out["t"] = t
    return out


@pytest.fixture(scope="module")
def drive():
    onset = 36.0
    df = simulate("ftp75", faults=[f"f_em_R@{onset:g}"], seed=SEED, noise=True, duration=60)
    return df, onset


def test_stalls_that_split_bursts_at_torque_steps_raise_no_test(drive):
    df, onset = drive
    frames = encode_drive(df, seed=SEED, bus_timing="burst")
    step = np.abs(np.diff(df["T_em_sens"].to_numpy()))
    step[df["t"].to_numpy()[1:] > onset - 2.0] = 0.0
    at: list[int] = []
    for k in np.argsort(-step):                  # the 150 largest steps, 5 samples apart at least
        if all(abs(k + 1 - a) > 4 for a in at):
            at.append(int(k) + 1)
        if len(at) == 150:
            break
    stalled = _split_stalls(frames.reshape(-1), sorted(at))
    clean, _ = _run(frames.reshape(-1))

    def tn(res, test):
        t = res["t"].to_numpy() - float(res["t"].iloc[0])
        return float(res[f"Tn_ds1_{test}"][t < onset].max())

    old, _ = _run(stalled, schedule=False)
    res, stats = _run(stalled)
    for test in ("t3", "t4"):
        assert tn(old, test) > 4 * tn(clean, test) + 0.05          # the timing, not the truck
        assert tn(res, test) <= 1.5 * tn(clean, test) + 0.02
    ta, a = _alarms(res)
    assert not a[ta < onset].any()
    # each stall costs its messages a few samples (the clump and sched_hold after it)
    assert 0 < stats.off_schedule_samples <= 6 * len(at)
    _keeps_time(stalled, res)
    # and the fault is isolated as on the clean bus
    tc, c = _alarms(clean)
    assert abs(ta[a][0] - tc[c][0]) < 0.5 and res["diag_ds1"].iloc[-1] == clean["diag_ds1"].iloc[-1]


@pytest.mark.parametrize("timing", ["real", "burst"])
def test_a_bus_that_keeps_time_keeps_every_sample(drive, timing):
    df, _ = drive
    kw = {"loss": 0.01} if timing == "real" else {}
    frames = encode_drive(df, seed=SEED, bus_timing=timing, **kw).reshape(-1)
    frames = frames[np.argsort(frames["t"], kind="stable")]
    a, sa = _run(frames)
    b, _ = _run(frames, schedule=False)
    assert sa.off_schedule_frames == 0 and sa.off_schedule_samples == 0
    pd.testing.assert_frame_equal(a, b)
