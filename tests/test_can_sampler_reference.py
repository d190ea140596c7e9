"""The C sampler (csrc/hd_sampler.c) against its numpy reference model, exactly.

Every sample (labels, closing times, every held value, NaN where stale) and every counter
(frames used, unknown ids, bad DLC/checksum, error frames, late frames, lost frames per
message, invalid values, stale spans) must be the same, whatever the perturbation of the
frame stream and however it is cut into chunks.
"""

from __future__ import annotations

import zlib

import numpy as np
import pandas as pd
import pytest
from sampler_reference import Sampler as Reference
from test_can_sampler import _table

from hybridiag.can import codec as cd
from hybridiag.can import frames as fr
from hybridiag.can.sampler import Sampler


def _both(frames, rng, **kw):
    out = []
    for cls in (Sampler, Reference):
        s = cls(**kw) if cls is Reference else cls(grace=0.0, **kw)  # the model has no grace
        cuts = np.sort(rng.choice(np.arange(1, len(frames)), size=min(50, len(frames) - 1), replace=False))
        parts = [s.feed(p) for p in np.split(frames, cuts)] + [s.flush()]
        out.append((pd.concat(parts, ignore_index=True), s.stats.as_dict()))
    return out


def _perturb(f, mode, rng):
    f = f.copy()
    n = len(f)
    c = cd.Codec.default()
    if mode == "drops":
        f = np.delete(f, rng.choice(n, n // 50, replace=False))
    elif mode == "jitter":
        f["t"] += rng.normal(0, 2e-3, n)                 # some frames out of order: late
    elif mode == "compressed":
        f["t"] = 1.797e9 + np.cumsum(rng.exponential(2e-5, n))
    elif mode == "pauses":
        dt = np.diff(np.concatenate([[0.0], f["t"]]))
        dt[rng.random(n) < 0.003] += rng.uniform(0.05, 2.0)   # silences, all below max_gap
        f["t"] = np.cumsum(dt)
    elif mode == "garbage":
        junk = fr.empty(3000)
        junk["t"] = np.sort(rng.uniform(f["t"][0], f["t"][-1], 3000))
        junk["id"] = rng.choice([0x18FEF1AA, c.by_name["HD_SPD1"].frame_id, c.by_name["DM1"].frame_id,
                                 c.by_name["HD_DS1_A"].frame_id, 0x123], 3000)
        junk["ext"] = rng.integers(0, 2, 3000)
        junk["dlc"] = rng.choice([3, 8], 3000)
        junk["flags"] = rng.choice([0, 0, 0, fr.FLAG_ERROR, fr.FLAG_REMOTE], 3000)
        junk["data"] = rng.integers(0, 256, (3000, 8))
        f = np.concatenate([f, junk])
        f = f[np.argsort(f["t"], kind="stable")]
        bad = rng.choice(len(f), 200, replace=False)
        f["data"][bad, rng.integers(0, 8, 200)] ^= np.uint8(0x10)   # checksum failures
    elif mode == "senders":                              # each message on its own clock
        m = c.lookup(f["id"], f["ext"])
        phase = rng.uniform(0, cd.TS, m.max() + 1)
        f["t"] += phase[m] + rng.uniform(0, 3e-3, n) + np.arange(n) * 1e-7   # and a drift
        f = np.delete(f, rng.choice(n, n // 100, replace=False))
        f = f[np.argsort(f["t"], kind="stable")]
    elif mode == "stalls":                               # a receiver that stalls: late, then clumped
        f = _stall(f, rng)
    elif mode == "duplicates":
        dup = f[rng.choice(n, n // 100, replace=False)].copy()
        dup["t"] += rng.uniform(0, 1e-3, len(dup))
        f = np.concatenate([f, dup])
        f = f[np.argsort(f["t"], kind="stable")]
    return f


def _stall(f, rng, n_stalls=40):
    """A receiver stalled n_stalls times for 20-400 ms: the frames of a stall are stamped
    when it ends, back to back in their order (20 us apart), so bursts split mid-way."""
    f = f.copy()
    t = f["t"].copy()
    for s0 in np.sort(rng.uniform(t[0], t[-1], n_stalls)):
        end = s0 + rng.uniform(0.02, 0.4)
        held = np.flatnonzero((t >= s0) & (t < end))
        t[held] = end + np.arange(len(held)) * 2e-5
        t = np.maximum.accumulate(t)
    f["t"] = t
    return f


@pytest.fixture(scope="module")
def frames():
    df = _table(1200, seed=11)
    df.loc[300:340, "U_em_sens"] = np.nan        # not available on the bus
    df.loc[500:505, "w_e_sens"] = np.nan
    return cd.Codec.default().encode(df)


@pytest.mark.parametrize("mode", ["clean", "drops", "jitter", "compressed", "pauses", "garbage",
                                  "duplicates", "senders", "stalls"])
@pytest.mark.parametrize("close_early", [True, False])
def test_c_sampler_equals_the_reference_model(frames, mode, close_early):
    rng = np.random.default_rng(zlib.crc32(f"{mode} {close_early}".encode()))
    f = _perturb(frames, mode, rng)
    (a, sa), (b, sb) = _both(f, rng, close_early=close_early)
    assert len(a) > (10 if mode == "compressed" and not close_early else 1000)  # no grid: few windows
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert sa == sb
    if mode in ("stalls", "pauses"):                # the schedule rule is exercised
        assert sa["off_schedule_frames"] > 0 and sa["off_schedule_samples"] > 0
    elif mode in ("clean", "drops", "senders", "compressed"):  # and leaves these alone
        assert sa["off_schedule_frames"] == 0


@pytest.mark.parametrize("mode", ["senders", "drops"])
def test_c_sampler_equals_the_reference_without_alignment(frames, mode):
    rng = np.random.default_rng(zlib.crc32(f"zoh {mode}".encode()))
    f = _perturb(frames, mode, rng)
    (a, sa), (b, sb) = _both(f, rng, align=False)
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert sa == sb
    (c, _), _ = _both(f, rng)
    assert not c.equals(a)                           # alignment changed the samples


def test_c_sampler_equals_the_reference_across_a_restart(frames):
    rng = np.random.default_rng(7)
    f = frames.copy()
    f["t"][len(f) // 2:] += 500.0                # a silence longer than max_gap
    (a, sa), (b, sb) = _both(f, rng)
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert sa == sb and sa["restarts"] == 1


def test_a_silence_of_the_inputs_restarts_the_grid_whatever_else_is_on_the_bus(frames):
    # the one rule where the C sampler departs from the reference: the jump is looked for
    # between input frames, so other traffic during a silence does not hide it
    f = frames.copy()
    half = len(f) // 2 // 9 * 9
    f["t"][half:] += 120.0
    other = fr.empty(100)
    other["t"] = f["t"][half - 1] + np.linspace(1, 119, 100)
    other["id"], other["ext"], other["dlc"] = 0x18FEF1AA, 1, 8
    g = np.concatenate([f[:half], other, f[half:]])
    s = Sampler()
    out = pd.concat([s.feed(g), s.flush()], ignore_index=True)
    assert s.stats.restarts == 1 and len(out) == len(frames) // 9
