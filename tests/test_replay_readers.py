"""Readers against python-can's own reader on the same file, every format, bit for bit."""

from __future__ import annotations

import gzip
import shutil

import can
import numpy as np
import pytest

from hybridiag.can.frames import FLAG_ERROR, FLAG_REMOTE, FRAME_DTYPE, empty
from hybridiag.formats.common import message_row, rows_to_frames
from hybridiag.formats.registry import read_all, read_frames
from hybridiag.formats.report import ReadReport
from hybridiag.formats.writers import frames_equal, write_frames

FORMATS = ["log", "asc", "blf", "trc", "csv"]


def synthetic(n: int = 3000, seed: int = 1, special: bool = True) -> np.ndarray:
    """Random classic frames (both id kinds, every length), plus a remote and an error frame."""
    rng = np.random.default_rng(seed)
    f = empty(n)
    f["t"] = 1.7e9 + 0.00625 + np.cumsum(rng.uniform(0, 0.002, n))
    f["ext"] = rng.integers(0, 2, n)
    f["id"] = np.where(f["ext"] == 1, rng.integers(0, 2**29, n), rng.integers(0, 2**11, n))
    f["dlc"] = rng.integers(0, 9, n)
    f["channel"] = rng.integers(0, 2, n)
    data = rng.integers(0, 256, (n, 8), dtype=np.uint8)
    data[np.arange(8)[None, :] >= f["dlc"][:, None]] = 0
    f["data"] = data
    if special:
        f[10]["flags"], f[10]["dlc"], f[10]["data"] = FLAG_REMOTE, 3, 0
        f[20]["flags"], f[20]["id"], f[20]["ext"], f[20]["dlc"] = FLAG_ERROR, 0, 1, 0
        f[20]["data"], f[20]["channel"] = 0, 0
    return f


def python_can_frames(path) -> np.ndarray:
    return rows_to_frames([message_row(m) for m in can.LogReader(str(path))])


@pytest.mark.parametrize("fmt", FORMATS)
def test_reader_matches_python_can_bit_for_bit(tmp_path, fmt):
    frames = synthetic(special=fmt != "trc")  # python-can's TRC writer has no remote/error
    path = tmp_path / f"x.{fmt}"
    write_frames(frames, path)
    report = ReadReport(str(path))
    ours = read_all(path, report)
    ref = python_can_frames(path)
    assert ours.size == frames.size
    for name in FRAME_DTYPE.names:
        assert np.array_equal(ours[name], ref[name]), name
    assert report.n_skipped == 0 and report.error is None


@pytest.mark.parametrize("fmt", FORMATS + ["mcap"])
def test_round_trip_to_format_resolution(tmp_path, fmt):
    frames = synthetic(special=fmt != "trc")
    path = tmp_path / f"x.{fmt}"
    write_frames(frames, path)
    got = read_all(path)
    assert got.size == frames.size
    for name in ("id", "ext", "flags", "dlc", "data"):
        assert np.array_equal(got[name], frames[name]), name
    # ASC, BLF and TRC store times relative to the first frame (python-can's writers)
    rel_got, rel_in = got["t"] - got["t"][0], frames["t"] - frames["t"][0]
    resolution = {"log": 1e-6, "asc": 1e-6, "blf": 1e-6, "trc": 1e-6, "csv": 0, "mcap": 0}[fmt]
    assert np.max(np.abs(rel_got - rel_in)) <= resolution + 1e-6 * (resolution > 0)
    if fmt in ("csv", "mcap"):
        assert np.array_equal(got["t"], frames["t"])


def test_mcap_ros2_round_trip(tmp_path):
    frames = synthetic()
    frames["channel"] = 0  # the ROS 2 message has no channel index
    path = tmp_path / "x.mcap"
    write_frames(frames, path, ros2=True)
    got = read_all(path)
    for name in ("id", "ext", "flags", "dlc", "data", "channel"):
        assert np.array_equal(got[name], frames[name]), name
    assert np.max(np.abs(got["t"] - frames["t"])) < 1e-6  # 1 ns, at 1.7e9 s float spacing


@pytest.mark.parametrize("fmt", ["log", "asc", "csv", "blf", "trc"])
def test_gzip_is_looked_through(tmp_path, fmt):
    frames = synthetic(500)
    path = tmp_path / f"x.{fmt}"
    write_frames(frames, path)
    with open(path, "rb") as src, gzip.open(tmp_path / f"x.{fmt}.gz", "wb") as dst:
        shutil.copyfileobj(src, dst)
    assert frames_equal(read_all(tmp_path / f"x.{fmt}.gz"), read_all(path))


@pytest.mark.parametrize("fmt", FORMATS + ["mcap"])
def test_chunks_are_bounded_and_complete(tmp_path, fmt):
    frames = synthetic(2500, special=False)
    path = tmp_path / f"x.{fmt}"
    write_frames(frames, path)
    parts = list(read_frames(path, chunk=700))
    assert all(p.size <= 700 for p in parts)
    assert frames_equal(np.concatenate(parts), read_all(path))


def test_candump_fast_and_slow_lines_keep_file_order(tmp_path):
    path = tmp_path / "x.log"
    path.write_text(
        "(1.000000) can0 18FEF100#0011223344556677 R\n"
        "(1.100000) can0 123#R\n"
        "\n"
        "(1.200000) can1 1FFFFFFF#AABB\n"
        "(1.300000) can0 123##1AABB\n"
        "(1.400000) can0 7FF#\n"
    )
    got = read_all(path)
    assert got["t"].tolist() == [1.0, 1.1, 1.2, 1.3, 1.4]
    assert got["flags"].tolist() == [0, FLAG_REMOTE, 0, 4, 0]
    assert got["channel"].tolist() == [0, 0, 1, 0, 0]
    assert frames_equal(got, python_can_frames_norm(path))


def python_can_frames_norm(path):
    ref = python_can_frames(path)
    return ref


def test_mcap_with_both_conventions_is_read_once(tmp_path):
    from hybridiag.formats.results_mcap import McapOut

    frames = synthetic(2000, special=False)
    frames["channel"] = 0
    path = tmp_path / "both.mcap"
    with McapOut(path) as out:
        out.frames([frames])
        out.frames([frames], ros2=True)
    report = ReadReport(str(path))
    got = read_all(path, report)
    assert frames_equal(got, frames)
    assert report.skipped == {"ROS 2 frames beside the batch channel": frames.size}


def test_trc_lines_off_the_fast_path_match_python_can(tmp_path):
    frames = synthetic(300, special=False)
    path = tmp_path / "x.trc"
    write_frames(frames, path)
    text = path.read_text()
    extra = "      300       9999.000 RR  1     0123 Rx -  2\r\n      301      10000.000 ER  1 garbage\r\n"
    path.write_text(text + extra)
    report = ReadReport(str(path))
    ours = read_all(path, report)
    ref = python_can_frames(path)
    assert ours.size == ref.size == 301
    for name in FRAME_DTYPE.names:
        assert np.array_equal(ours[name], ref[name]), name
    assert ours["flags"][-1] == FLAG_REMOTE and report.skipped == {"unreadable lines": 1}


def test_decimal_parser_is_float_bit_for_bit():
    from hybridiag.formats import _textscan as ts

    rng = np.random.default_rng(7)
    values = np.concatenate([
        rng.uniform(0, 1e4, 3000), rng.uniform(1.6e9, 1.8e9, 3000), rng.uniform(0, 1, 1000),
    ])
    texts = [f"{v:.{int(d)}f}" for v, d in zip(values, rng.integers(0, 10, values.size))]
    texts += ["0", "7", "12.", ".5", "1.2.3", "-1.5", "1e3", "", "99999999999999999.5"]
    buf = np.frombuffer(("\n".join(texts) + "\n").encode(), dtype=np.uint8)
    ls, le = ts.lines(buf)
    got, ok = ts.parse_decimal(buf, ls, le)
    for text, g, k in zip(texts, got, ok):
        digits = sum(ch.isdigit() for ch in text)
        plain = text.count(".") <= 1 and text.replace(".", "").isdigit() and digits <= 15
        if plain:
            assert k and g == float(text), text
        elif k:  # accepted only when it is exactly float()
            assert g == float(text), text
    assert not ok[texts.index("1.2.3")] and not ok[texts.index("-1.5")]
