"""`hybridiag replay -`: a candump -L stream on standard input, replayed as it arrives.

The stream goes through the same reader, sampler and step as a file, so its verdicts
are the file's; the timeline is printed while the stream is still coming in; a last line
cut off without its newline is reported, never a traceback.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pandas as pd
import pytest

from hybridiag.can.codec import Codec
from hybridiag.formats.writers import write_frames

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    from hybridiag.sim import simulate

    df = simulate("ftp75", faults=["f_em_R=-0.5@20"], seed=5, noise=True, duration=60)
    path = tmp_path_factory.mktemp("stdin") / "d.log"
    write_frames(Codec.default().encode(df), path)
    return path


def _cli(*argv, stdin=None):
    return subprocess.run([sys.executable, "-m", "hybridiag", "replay", *map(str, argv)],
                          stdin=stdin, capture_output=True, text=True, env=ENV, timeout=300)


def test_stdin_gives_the_verdicts_of_the_file(tmp_path, log):
    with open(log, "rb") as f:
        piped = _cli("-", "--system", "all", "-q", "--out", tmp_path / "p.parquet", stdin=f)
    assert piped.returncode == 0, piped.stderr
    filed = _cli(log, "--system", "all", "-q", "--out", tmp_path / "f.parquet")
    assert filed.returncode == 0, filed.stderr
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "p.parquet"),
                                  pd.read_parquet(tmp_path / "f.parquet"), check_exact=True)
    # the timeline: the fault at 20 s raises alarms and a diagnosis, one line each
    assert "ds1: test" in piped.stdout and "ALARM" in piped.stdout
    assert "ds1: diagnosis: " in piped.stdout
    assert "Traceback" not in piped.stdout + piped.stderr


def test_half_written_last_line_is_reported(tmp_path, log):
    data = log.read_bytes()
    cut = tmp_path / "cut.log"
    cut.write_bytes(data + b"(1700000099.000000) can0 0CF004")
    with open(cut, "rb") as f:
        r = _cli("-", "--system", "ds1", "-q", stdin=f)
    assert r.returncode == 0, r.stderr
    assert "half-written last lines" in r.stdout and "0CF004" in r.stdout
    assert "Traceback" not in r.stdout + r.stderr


def test_verdicts_are_printed_while_the_stream_is_open(log):
    """An online monitor: lines come out before the writer closes the pipe."""
    lines = log.read_bytes().splitlines(keepends=True)
    p = subprocess.Popen([sys.executable, "-m", "hybridiag", "replay", "-", "--system", "ds1"],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         env=ENV)
    try:
        p.stdin.write(b"".join(lines))  # the whole drive, but the pipe stays open
        p.stdin.flush()
        os.set_blocking(p.stdout.fileno(), False)
        seen = b""
        deadline = time.monotonic() + 120
        while b"ALARM" not in seen and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.2)
            seen += p.stdout.read() or b""
        assert b"ALARM" in seen, "no verdict line while the stream was open"
        assert p.poll() is None
    finally:
        p.stdin.close()
        p.wait(timeout=120)
        p.stdout.close()
        p.stderr.close()


def test_stdin_must_be_the_only_log(log):
    r = _cli("-", log)
    assert r.returncode == 2 and "only LOG" in r.stderr and "Traceback" not in r.stderr
