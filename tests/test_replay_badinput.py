"""Bad logs: a clear one-line error, or the good part kept and the rest reported."""

from __future__ import annotations

import numpy as np
import pytest
from test_replay_readers import synthetic

from hybridiag.errors import InputError
from hybridiag.formats.registry import read_all
from hybridiag.formats.report import ReadReport
from hybridiag.formats.writers import write_frames


@pytest.mark.parametrize("fmt", ["log", "asc", "blf", "trc", "csv", "mcap"])
def test_empty_file_is_a_clear_error(tmp_path, fmt):
    path = tmp_path / f"empty.{fmt}"
    path.write_bytes(b"")
    with pytest.raises(InputError, match="empty file"):
        read_all(path)


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_all(tmp_path / "nope.log")
    with pytest.raises(InputError, match="directory"):
        read_all(tmp_path)


@pytest.mark.parametrize("fmt", ["blf", "mcap"])
@pytest.mark.parametrize("keep", [0.35, 0.8])
def test_truncated_binary_keeps_the_good_part(tmp_path, fmt, keep):
    frames = synthetic(60_000, special=False)
    full = tmp_path / f"full.{fmt}"
    write_frames(frames, full)
    data = full.read_bytes()
    cut = tmp_path / f"cut.{fmt}"
    cut.write_bytes(data[: int(len(data) * keep)])
    report = ReadReport(str(cut))
    got = read_all(cut, report)
    assert report.error, "the truncation must be reported"
    assert 0 < got.size < frames.size
    assert (got == frames[: got.size]).all(), "what was read before the damage is intact"


@pytest.mark.parametrize("fmt", ["blf", "mcap"])
def test_corrupted_middle_keeps_what_came_before(tmp_path, fmt):
    frames = synthetic(60_000, special=False)
    path = tmp_path / f"x.{fmt}"
    write_frames(frames, path)
    b = bytearray(path.read_bytes())
    mid = len(b) // 2
    b[mid : mid + 64] = b"\xa5" * 64
    path.write_bytes(bytes(b))
    report = ReadReport(str(path))
    got = read_all(path, report)
    assert report.error
    assert got.size < frames.size
    assert (got == frames[: got.size]).all()


@pytest.mark.parametrize("fmt", ["blf", "mcap"])
def test_not_that_format_at_all(tmp_path, fmt):
    path = tmp_path / f"x.{fmt}"
    path.write_bytes(b"this is a text file, not a binary log\n" * 10)
    with pytest.raises(InputError, match="not a"):
        read_all(path)


@pytest.mark.parametrize("fmt", ["log", "asc", "csv", "trc"])
def test_garbage_lines_are_counted_and_the_rest_read(tmp_path, fmt):
    frames = synthetic(1000, special=False)
    path = tmp_path / f"x.{fmt}"
    write_frames(frames, path)
    lines = path.read_bytes().split(b"\n")
    body_at = len(lines) - 600  # inside the frame lines, whatever the header length
    lines[body_at:body_at] = [b"@@ garbage \x00\xff line @@", b"(12.0) can0 XYZ#00", b"1 2 3"]
    path.write_bytes(b"\n".join(lines))
    report = ReadReport(str(path))
    got = read_all(path, report)
    assert got.size == frames.size
    assert (got["id"] == frames["id"]).all()
    assert report.skipped.get("unreadable lines") == 3
    assert report.examples and "line" in report.examples[0]


def test_csv_table_is_not_a_can_log(tmp_path):
    path = tmp_path / "table.csv"
    path.write_text("t,w_gb_sens\n0.0,1.0\n")
    with pytest.raises(InputError, match="not a python-can CSV log"):
        read_all(path)


def test_unknown_suffix_goes_to_python_can_and_fails_clearly(tmp_path):
    path = tmp_path / "x.weird"
    path.write_bytes(b"\x00\x01")
    with pytest.raises(InputError, match="cannot read this log format"):
        read_all(path)


def test_truncated_text_last_line_without_newline(tmp_path):
    frames = synthetic(100, special=False)
    path = tmp_path / "x.log"
    write_frames(frames, path)
    data = path.read_bytes()
    intact = read_all(path)
    path.write_bytes(data[:-1])  # drop the final newline
    assert np.array_equal(read_all(path)["t"], intact["t"])
    path.write_bytes(data[: len(data) - 20])  # half a line at the end
    report = ReadReport(str(path))
    got = read_all(path, report)
    assert got.size == 99 and report.skipped == {"unreadable lines": 1}
