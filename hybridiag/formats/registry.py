"""The registry of file formats: which suffix is read and written by which module.

Frame logs are registered by suffix, as python-can does (``.gz`` is looked through); a
suffix not listed goes to python-can's LogReader. Each reader module has a generator
``read(path, report) -> Iterator[np.ndarray]`` that fills a :class:`ReadReport` as it
goes; :func:`read_frames` re-chunks its output so memory stays bounded whatever the file
size. A reader that meets a corrupted tail records it in ``report.error`` and stops:
what came before is delivered. Result tables and figures have their suffix sets here too,
with :func:`check_output` / :func:`check_outputs` (hybridiag.formats.outfile), the one
check of the output paths every command makes before it starts work.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from hybridiag.can.frames import empty, join
from hybridiag.errors import InputError

from .common import format_suffix, python_can_reader
from .outfile import check_output, check_outputs  # noqa: F401 - the one output check, re-exported
from .report import ReadReport

DEFAULT_CHUNK = 200_000

Reader = Callable[[str, ReadReport], Iterator[np.ndarray]]


@dataclass(frozen=True)
class LogFormat:
    suffix: str
    name: str
    module: str     # hybridiag.formats.<module> has read(path, report)
    writable: bool  # hybridiag.formats.writers writes it


LOG_FORMATS: dict[str, LogFormat] = {f.suffix: f for f in (
    LogFormat(".log", "candump -L", "candump", True),
    LogFormat(".asc", "Vector ASC", "asc", True),
    LogFormat(".blf", "Vector BLF", "blf", True),
    LogFormat(".trc", "PEAK TRC", "trc", True),
    LogFormat(".csv", "python-can CSV", "csv_log", True),
    LogFormat(".mcap", "MCAP", "mcap_frames", True),
    LogFormat(".mf4", "ASAM MDF 4", "mf4", True),
)}
LOG_SUFFIXES: tuple[str, ...] = tuple(s for s, f in LOG_FORMATS.items() if f.writable)
# a drive or a verdict table (a .csv output is a table, a .csv input a python-can log)
TABLE_SUFFIXES: tuple[str, ...] = (".parquet", ".csv")
# frame logs a command writes where a .csv would mean a table
LOG_OUT_SUFFIXES: tuple[str, ...] = tuple(s for s in LOG_SUFFIXES if s not in TABLE_SUFFIXES)
# where verdicts go: a table, or a results MCAP
RESULT_SUFFIXES: tuple[str, ...] = TABLE_SUFFIXES + (".mcap",)
FIGURE_SUFFIXES: tuple[str, ...] = (".png", ".pdf", ".svg")


def pick_reader(path: str) -> Reader:
    fmt = LOG_FORMATS.get(format_suffix(path))
    if fmt is None:
        return python_can_reader
    return importlib.import_module(f"{__package__}.{fmt.module}").read


def _rechunk(arrays: Iterator[np.ndarray], chunk: int) -> Iterator[np.ndarray]:
    """Chunks of at most ``chunk`` frames: small arrays joined (one copy), large ones cut
    into views (no copy). Chunks need not be full: the size is a memory bound."""
    pending: list[np.ndarray] = []
    n = 0
    for a in arrays:
        if a.size == 0:
            continue
        if pending and n + a.size > chunk:
            yield join(pending)
            pending, n = [], 0
        while a.size > chunk:
            yield a[:chunk]
            a = a[chunk:]
        pending.append(a)
        n += a.size
    if n:
        yield join(pending)


def read_frames(
    path: str | os.PathLike, chunk: int = DEFAULT_CHUNK, report: ReadReport | None = None
) -> Iterator[np.ndarray]:
    """Yield the frames of a CAN log or MCAP file as FRAME_DTYPE arrays of <= ``chunk``.

    The format follows the suffix (``.log`` candump -L, ``.asc``, ``.blf``, ``.trc``,
    ``.csv`` python-can CSV, ``.mcap``; ``.gz`` looked through; anything else goes to
    python-can's LogReader; ``-`` is a candump -L stream on standard input). Pass a
    :class:`ReadReport` to learn what was skipped.
    """
    path = os.fspath(path)
    if chunk < 1:
        raise InputError(f"chunk must be >= 1 frame, got {chunk}")
    report = report if report is not None else ReadReport(path)
    if path == STDIN:
        yield from _stdin(chunk, report)
        return
    if not os.path.exists(path):
        raise InputError(f"{path}: no such file")
    if os.path.isdir(path):
        raise InputError(f"{path}: is a directory, not a log")
    if os.path.getsize(path) == 0:
        raise InputError(f"{path}: empty file")
    reader = pick_reader(path)
    for a in _rechunk(reader(path, report), chunk):
        report.frames += a.size
        yield a


STDIN = "-"  # a candump -L stream on standard input (`candump -L can0 | hybridiag replay -`)


def _stdin(chunk: int, report: ReadReport) -> Iterator[np.ndarray]:
    """The frames of standard input as they arrive: batches pass on at once (not
    gathered into full chunks), so the verdicts follow the stream."""
    import sys

    from .candump import read_stream

    for a in read_stream(sys.stdin.fileno(), report):
        for i in range(0, a.size, chunk):
            report.frames += min(chunk, a.size - i)
            yield a[i : i + chunk]


def read_all(path: str | os.PathLike, report: ReadReport | None = None) -> np.ndarray:
    """All frames of a log in one array (for tests and small logs)."""
    parts = list(read_frames(path, chunk=1 << 30, report=report))
    return join(parts) if parts else empty(0)
