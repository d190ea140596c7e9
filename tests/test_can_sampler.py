"""The ZOH sampler: clocked by timestamps, chunk-invariant, stale data -> NaN."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hybridiag import signals as S
from hybridiag.can import codec as cd
from hybridiag.can import frames as fr
from hybridiag.can.sampler import Sampler


def _table(n=800, seed=3):
    rng = np.random.default_rng(seed)
    df = pd.DataFrame({"t": np.arange(n) * cd.TS})
    for s in S.SENSORS:
        df[s] = rng.uniform(10, 180, n)  # inside every range (w_gb_sens ends at 182.8)
    for s in ("U_em_ctrl", "T_em_req", "T_e_req", "ice_ctrl", "T_b_ctrl"):
        df[s] = rng.uniform(0, 1000, n)
    df["gear"] = rng.integers(0, 13, n).astype(float)
    df["clutch_ped"] = 1.0
    df["alpha"] = 0.01
    df["soc_ctrl"] = 0.5
    df["m_f_r"] = np.linspace(0, 1, n)
    return df


def _run(frames, chunk=None, **kw):
    s = Sampler(**kw)
    if chunk is None:
        parts = [s.feed(frames)]
    else:
        parts = [s.feed(frames[i:i + chunk]) for i in range(0, len(frames), chunk)]
    parts.append(s.flush())
    return pd.concat(parts, ignore_index=True), s


@pytest.fixture(scope="module")
def data():
    df = _table()
    return df, cd.Codec.default().encode(df)


def test_samples_equal_the_plant_table_within_quantisation_and_join_on_t(data):
    df, f = data
    out, s = _run(f)
    assert len(out) == len(df)
    assert (out["t"].to_numpy() == df["t"].to_numpy()).all()
    c = cd.Codec.default()
    for col in S.DIAG_INPUTS:
        q = c.signal_message[col].signal(col).scale
        assert np.max(np.abs(out[col] - df[col])) <= q / 2 + 1e-9, col
    assert s.stats.frames_used == len(f) and sum(s.stats.lost.values()) == 0
    assert not s.stats.stale_samples


@pytest.mark.parametrize("chunk", [1, 7, 9, 100, 4096])
def test_chunking_does_not_change_a_single_sample(data, chunk):
    _, f = data
    ref, _ = _run(f)
    n = 120 * 9 if chunk == 1 else len(f)
    got, _ = _run(f[:n], chunk)
    ref2, _ = _run(f[:n])
    pd.testing.assert_frame_equal(got, ref2)
    pd.testing.assert_frame_equal(ref2.iloc[:-1], ref.iloc[:len(ref2) - 1])


def test_absolute_log_times_give_the_same_samples(data):
    df, f = data
    g = f.copy()
    g["t"] += 1.7e9
    a, _ = _run(f)
    b, _ = _run(g)
    np.testing.assert_allclose(b["t"] - 1.7e9, a["t"], atol=1e-5)
    pd.testing.assert_frame_equal(a.drop(columns=["t", "t_close"]), b.drop(columns=["t", "t_close"]))


def test_microsecond_rounding_of_a_log_moves_nothing(data):
    df, f = data
    g = f.copy()
    g["t"] = np.round(g["t"], 6)
    a, _ = _run(f)
    b, _ = _run(g)
    pd.testing.assert_frame_equal(a.drop(columns=["t_close"]), b.drop(columns=["t_close"]), atol=1e-6)


def test_a_message_that_stops_goes_nan_after_the_timeout_and_comes_back(data):
    df, f = data
    c = cd.Codec.default()
    em = c.by_name["HD_EM1"].frame_id
    t = f["t"]
    drop = (f["id"] == em) & (t > 2.0) & (t < 4.0)
    out, s = _run(f[~drop])
    tt = out["t"].to_numpy()
    nan = out["I_em_sens"].isna().to_numpy()
    # held for 5 cycles, then NaN until frames come back
    assert not nan[tt < 2.0 + 4 * cd.TS].any()
    assert nan[(tt > 2.0 + 6 * cd.TS) & (tt < 3.99)].all()
    assert not nan[tt > 4.0 + cd.TS].any()
    assert not out["U_b_sens_a"].isna().any()          # other messages unaffected
    assert s.stats.lost["HD_EM1"] > 0
    assert len(s.stats.stale_spans["I_em_sens"]) == 1
    span = s.stats.stale_spans["I_em_sens"][0]
    assert 2.0 < span[0] < 2.1 and 3.9 < span[1] < 4.0


def test_lost_frames_counted_per_message_and_zoh_holds(data):
    df, f = data
    c = cd.Codec.default()
    sp = c.by_name["HD_SPD1"].frame_id
    idx = np.flatnonzero(f["id"] == sp)[[10, 11, 50]]
    out, s = _run(np.delete(f, idx))
    assert s.stats.lost["HD_SPD1"] == 3
    # sample 10 holds sample 9's value
    assert out["w_gb_sens"][10] == pytest.approx(df["w_gb_sens"][9], abs=0.02)
    assert out["w_gb_sens"][11] == pytest.approx(df["w_gb_sens"][9], abs=0.02)


def test_bad_input_is_counted_and_invalidates_only_what_it_must(data):
    df, f = data
    f = f.copy()
    rng = np.random.default_rng(5)
    junk = fr.empty(10_000)                        # a burst of 10 000 unknown frames at one instant
    junk["t"] = f["t"][900]
    junk["id"] = 0x18FEF1AA
    junk["ext"] = 1
    junk["dlc"] = 8
    junk["data"] = rng.integers(0, 256, (10_000, 8))
    err = fr.empty(3)
    err["t"] = f["t"][1000]
    err["flags"] = fr.FLAG_ERROR
    f["dlc"][2000] = 3                              # wrong DLC
    f["data"][3000][:] = rng.integers(0, 256, 8)   # garbage payload
    g = np.concatenate([f[:901], junk, f[901:1001], err, f[1001:]])
    out, s = _run(g, chunk=5000)
    assert s.stats.unknown_ids == 10_000 and s.stats.error_frames == 3 and s.stats.bad_dlc == 1
    assert s.stats.bad_checksum + s.stats.invalid_values.get("w_e_sens", 0) + \
        s.stats.unknown_ids >= 10_000
    assert len(out) == len(df)
    ref, _ = _run(f)
    assert np.isfinite(out[list(S.DIAG_INPUTS)].to_numpy()).mean() > 0.999


def test_not_available_values_are_nan_in_the_samples():
    df = _table(50)
    df.loc[20:30, "U_em_sens"] = np.nan
    out, _ = _run(cd.Codec.default().encode(df))
    assert out["U_em_sens"][20:31].isna().all() and not out["U_em_sens"][31:].isna().any()


def test_a_duplicate_after_early_close_goes_to_the_next_sample(data):
    df, f = data
    f = f[: 9 * 20]
    dup = f[9 * 5 + 3: 9 * 5 + 4].copy()     # HD_EM1 of sample 5 again, just after its burst
    dup["t"] += 1e-3
    g = np.concatenate([f[: 9 * 6], dup, f[9 * 6:]])
    a, sa = _run(g)
    b, _ = _run(g, chunk=1)
    pd.testing.assert_frame_equal(a, b)
    assert sa.stats.late_frames == 1


@pytest.mark.parametrize("mode", ["compressed", "jittery", "mixed"])
def test_chunk_invariance_when_frames_do_not_follow_the_grid(data, mode):
    # SocketCAN stamps wall time: as fast as possible compresses it, real time jitters
    _, f0 = data
    rng = np.random.default_rng({"compressed": 1, "jittery": 2, "mixed": 3}[mode])
    for _ in range(3):
        f = f0.copy()
        n = len(f)
        if mode == "compressed":
            dt = rng.exponential(2e-5, n)
        elif mode == "jittery":
            dt = np.maximum(np.diff(np.concatenate([[0], f["t"]])) + rng.normal(0, 1e-3, n), 1e-6)
        else:
            dt = np.where(rng.random(n) < 0.5, 1e-5, rng.uniform(0, 0.02, n))
            dt[rng.random(n) < 0.002] = rng.uniform(0.01, 0.3)      # pauses
        f["t"] = 1.797e9 + np.cumsum(dt)
        one, _ = _run(f)
        s = Sampler()
        cuts = np.sort(rng.choice(np.arange(1, n), size=200, replace=False))
        parts = [s.feed(p) for p in np.split(f, cuts)] + [s.flush()]
        pd.testing.assert_frame_equal(one, pd.concat(parts, ignore_index=True))
        if mode == "compressed":  # compressed time is not stale time
            assert not one[list(S.DIAG_INPUTS)].isna().any().any()


def test_empty_windows_from_jitter_are_not_lost_frames(data):
    # a burst arriving late leaves a window without any frame: a timing gap, not a loss
    _, f = data
    g = f.copy()
    late = (g["t"] > 3.0) & (g["t"] < 3.0 + cd.TS)
    g["t"][late] += 0.9 * cd.TS
    out, s = _run(g)
    assert sum(s.stats.lost.values()) == 0
    assert s.stats.received == {m: 800 for m in s.stats.received}
    c = cd.Codec.default()
    drop = np.flatnonzero(f["id"] == c.by_name["EEC1"].frame_id)[[100, 200, 201]]
    _, s2 = _run(np.delete(f, drop))
    assert s2.stats.lost["EEC1"] == 3 and sum(s2.stats.lost.values()) == 3


def test_a_long_silence_anchors_the_grid_anew_and_bad_times_are_counted(data):
    df, f = data
    g = f.copy()
    half = len(g) // 2 // 9 * 9
    g["t"][half:] += 3600.0                       # an hour of silence mid-log
    g["t"][9 * 3 + 5] = np.nan                    # HD_CTRL1 of sample 3
    out, s = _run(g, chunk=1000)
    assert s.stats.restarts == 1 and s.stats.bad_time == 1
    assert len(out) == len(df)                     # no hour of stale samples
    np.testing.assert_allclose(out["t"][half // 9:], df["t"][half // 9:] + 3600.0, atol=1e-6)
    assert not out[list(S.DIAG_INPUTS)].isna().any().any()
    assert sum(s.stats.lost.values()) == 1        # the frame with the NaN time


def test_a_stall_mid_burst_in_compressed_time_splits_the_burst_without_losing_a_frame(data):
    # What the vcan HIL (as fast as possible, kernel wall-time stamps) occasionally showed
    # as "1 ETC2 lost": the plant runs ahead of the grid, stalls between EEC1 and ETC2 just
    # long enough for its stamps to catch up, and ETC2 lands in the next window. Every
    # frame is received; the window without ETC2 is what the sampler counts.
    _, f = data
    g = f[: 9 * 400].copy()
    g["t"] = 1.7e9 + np.repeat(np.arange(400) * 0.002, 9) + np.tile(np.arange(9) * 2e-5, 400)
    i = 9 * 200 + 1                                   # ETC2 of sample 200
    lead = (i // 9) * (cd.TS - 0.002)                 # how far the stamps ran ahead of the grid
    g["t"][i:] += lead + 0.5 * cd.TS                  # the stall: stamps land in the next window
    out, s = _run(g, grace=0.0)                       # (the grace below would keep it whole)
    assert s.stats.received == {m: 400 for m in s.stats.received}
    assert {k: v for k, v in s.stats.lost.items() if v} == {"ETC2": 1}


def test_a_burst_spread_past_its_window_stays_one_sample_within_the_grace(data):
    # canplayer on a slow guest: every frame of a burst a little later than the one before,
    # the burst spread over up to 8 ms (stagger included), so a burst that starts
    # mid-window ends after it. Within the grace
    # (Ts / 4) the missing messages still belong to the open window: the samples are the
    # plant's, as from the log itself; without it, they mix two samples.
    df, f = data
    g = f.copy().reshape(-1, 9)
    d = np.cumsum(np.random.default_rng(3).uniform(0, 1.8e-3, g.shape), axis=1)
    g["t"] = g["t"] + np.minimum(d, 8e-3 - 8 * cd.STAGGER)
    g = g.reshape(-1)
    g = g[np.argsort(g["t"], kind="stable")]
    # (the windows only: alignment would take the spread frames as read when received)
    ref, _ = _run(f, align=False)
    out, s = _run(g, align=False)
    assert len(ref) <= len(out) <= len(ref) + 1      # the anchor moved with the first frame
    cols = list(S.DIAG_INPUTS)
    assert out[cols].iloc[:len(ref)].reset_index(drop=True).equals(ref[cols])
    assert s.stats.late_frames == 0
    mixed, s0 = _run(g, grace=0.0, align=False)
    assert not mixed[cols].iloc[:len(ref)].reset_index(drop=True).equals(ref[cols])
    assert s0.stats.late_frames > 100
