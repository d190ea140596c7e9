"""Same frames, same verdicts, whatever carried them: every log format, chunked or not.

One simulated drive (200 s of FTP-75, noise on, a machine fault at 40 s) is encoded
with the CAN codec, written in every format and replayed. The reference is the drive's
frames fed straight from memory to the sampler and the C core, in one call.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hybridiag.replay import replay

from hybridiag import Diagnoser
from hybridiag.can.codec import Codec
from hybridiag.can.sampler import Sampler
from hybridiag.formats.writers import write_frames
from hybridiag.signals import DIAG_INPUTS
from hybridiag.systems import systems_for

DC_SYSTEMS = systems_for("dc")  # what replay's --system all runs on these DC-machine drives

FORMATS = ["log", "asc", "blf", "trc", "csv", "mcap", "ros2.mcap", "mf4"]


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    from hybridiag.sim import simulate

    d = tmp_path_factory.mktemp("drive")
    df = simulate("ftp75", faults=["f_em_R=-0.5@40"], seed=3, noise=True, duration=200)
    frames = Codec.default().encode(df)
    paths = {}
    for fmt in FORMATS:
        p = d / f"drive.{fmt}"
        write_frames(frames, p, ros2=fmt.startswith("ros2"))
        paths[fmt] = p
    return frames, paths


def reference(frames: np.ndarray) -> pd.DataFrame:
    """Frames from memory, one sampler call, one C call per system."""
    s = Sampler()
    table = pd.concat([s.feed(frames), s.flush()], ignore_index=True)
    inputs = table[["t"] + [c for c in DIAG_INPUTS if c in table.columns]]
    outs = [Diagnoser(sys_).run(inputs) for sys_ in DC_SYSTEMS]
    return pd.concat([outs[0]] + [o.drop(columns="t") for o in outs[1:]], axis=1), table


def test_reference_is_a_meaningful_drive(drive):
    frames, _ = drive
    ref, _ = reference(frames)
    assert len(ref) == 16001
    # the fault is found by at least one system: the comparison below is not of empty tables
    assert any(ref[f"dtc_{s}"].iloc[-1] != "" for s in DC_SYSTEMS)
    assert any(ref[f"alarm_{s}_{t}"].any() for s in DC_SYSTEMS for t in ("t1", "t2", "t3", "t4"))


@pytest.mark.parametrize("fmt", FORMATS)
def test_every_format_gives_the_reference_verdicts(drive, fmt):
    frames, paths = drive
    ref, table = reference(frames)
    got = replay(paths[fmt], "all", with_inputs=True)
    verdicts = got[ref.columns]
    pd.testing.assert_frame_equal(verdicts, ref, check_exact=True)
    # and the decoded samples themselves
    for c in DIAG_INPUTS:
        if c in table.columns:
            np.testing.assert_array_equal(got[c].to_numpy(), table[c].to_numpy(), err_msg=c)
    info = got.attrs["replay"]
    assert info["read"]["frames"] == frames.size
    assert info["sampler"]["unknown_ids"] == 0 and sum(info["sampler"]["lost"].values()) == 0


@pytest.mark.parametrize("fmt", ["log", "mcap"])
def test_chunked_equals_unchunked(drive, fmt):
    _, paths = drive
    whole = replay(paths[fmt], "all", chunk=10**8)
    # chunk edges fall anywhere inside a sample's burst of frames (9 frames a sample)
    for chunk in (4_001, 25_000):
        pd.testing.assert_frame_equal(replay(paths[fmt], "all", chunk=chunk), whole, check_exact=True)


def test_one_system_is_the_same_as_its_columns_of_all(drive):
    _, paths = drive
    every = replay(paths["mcap"], "all")
    for s in DC_SYSTEMS:
        one = replay(paths["mcap"], s)
        pd.testing.assert_frame_equal(one, every[one.columns], check_exact=True)


def test_start_end_select_a_window(drive):
    _, paths = drive
    part = replay(paths["log"], "ds1", start=50.0, end=80.0)
    # frames from 50 s to 80 s after the first one: 30 s of samples, times from the window's start
    assert 2395 <= len(part) <= 2401
    assert part["t"].iloc[0] == 0.0
    assert part.attrs["replay"]["frames_outside"] > 0
