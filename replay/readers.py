"""Log readers: every format yields chunks of frames (FRAME_DTYPE arrays).

Formats are registered by file suffix, as python-can does (``.gz`` is looked through).
Each reader is a generator ``read(path, report) -> Iterator[np.ndarray]`` that fills a
:class:`ReadReport` as it goes; :func:`read_frames` re-chunks its output so memory stays
bounded whatever the file size. A reader that meets a corrupted tail records it in
``report.error`` and stops: what came before is delivered.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator

import numpy as np

from hybridiag.can.frames import FLAG_ERROR, FLAG_FD, FLAG_REMOTE, FRAME_DTYPE, empty
from hybridiag.errors import InputError

from .report import ReadReport

DEFAULT_CHUNK = 200_000

Reader = Callable[[str, ReadReport], Iterator[np.ndarray]]


def _candump(path: str, report: ReadReport) -> Iterator[np.ndarray]:
    from . import fmt_candump

    return fmt_candump.read(path, report)


def _asc(path: str, report: ReadReport) -> Iterator[np.ndarray]:
    from . import fmt_asc

    return fmt_asc.read(path, report)


def _trc(path: str, report: ReadReport) -> Iterator[np.ndarray]:
    from . import fmt_trc

    return fmt_trc.read(path, report)


def _csv(path: str, report: ReadReport) -> Iterator[np.ndarray]:
    from . import fmt_csv

    return fmt_csv.read(path, report)


def _blf(path: str, report: ReadReport) -> Iterator[np.ndarray]:
    from . import fmt_blf

    return fmt_blf.read(path, report)


def _mcap(path: str, report: ReadReport) -> Iterator[np.ndarray]:
    from . import fmt_mcap

    return fmt_mcap.read(path, report)


READERS: dict[str, Reader] = {
    ".log": _candump,
    ".asc": _asc,
    ".trc": _trc,
    ".csv": _csv,
    ".blf": _blf,
    ".mcap": _mcap,
}


def format_suffix(path: str) -> str:
    """The format suffix of ``path``, looking through a trailing ``.gz``."""
    name = os.path.basename(str(path)).lower()
    if name.endswith(".gz"):
        name = name[:-3]
    return os.path.splitext(name)[1]


def pick_reader(path: str) -> Reader:
    suffix = format_suffix(path)
    if suffix in READERS:
        return READERS[suffix]
    return python_can_reader


def python_can_reader(path: str, report: ReadReport, batch: int = 50_000) -> Iterator[np.ndarray]:
    """Any format python-can's LogReader reads, at its speed (~4 us a frame)."""
    import can

    report.format = report.format or f"python-can {format_suffix(path)}"
    try:
        it = iter(can.LogReader(path))
    except (ValueError, NotImplementedError) as e:
        raise InputError(f"{path}: cannot read this log format ({e})") from None
    rows: list[tuple] = []
    try:
        for msg in it:
            rows.append(message_row(msg))
            if len(rows) >= batch:
                yield rows_to_frames(rows)
                rows = []
    except Exception as e:  # noqa: BLE001 - a corrupted tail must not cost the good part
        report.error = f"{type(e).__name__}: {e}"
    if rows:
        yield rows_to_frames(rows)


def channel_index(channel: object) -> int:
    """python-can's channel (int, 'can1', None) as the frame array's channel index."""
    if isinstance(channel, int):
        return max(0, min(channel, 255))
    if isinstance(channel, str):
        digits = ""
        for ch in reversed(channel):
            if not ch.isdigit():
                break
            digits = ch + digits
        return min(int(digits), 255) if digits else 0
    return 0


def message_row(msg) -> tuple:
    flags = (
        (FLAG_ERROR if msg.is_error_frame else 0)
        | (FLAG_REMOTE if msg.is_remote_frame else 0)
        | (FLAG_FD if msg.is_fd else 0)
    )
    data = bytes(msg.data or b"")[:8].ljust(8, b"\0")
    return (
        float(msg.timestamp), int(msg.arbitration_id), int(msg.is_extended_id), flags,
        min(int(msg.dlc), 255), channel_index(msg.channel), tuple(data),
    )


def rows_to_frames(rows: list[tuple]) -> np.ndarray:
    return np.array(rows, dtype=FRAME_DTYPE)


def _rechunk(arrays: Iterator[np.ndarray], chunk: int) -> Iterator[np.ndarray]:
    pending: list[np.ndarray] = []
    n = 0
    for a in arrays:
        if a.size == 0:
            continue
        pending.append(a)
        n += a.size
        while n >= chunk:
            whole = np.concatenate(pending) if len(pending) > 1 else pending[0]
            yield whole[:chunk]
            rest = whole[chunk:]
            pending = [rest] if rest.size else []
            n = rest.size
    if n:
        yield np.concatenate(pending) if len(pending) > 1 else pending[0]


def read_frames(
    path: str | os.PathLike, chunk: int = DEFAULT_CHUNK, report: ReadReport | None = None
) -> Iterator[np.ndarray]:
    """Yield the frames of a CAN log or MCAP file as FRAME_DTYPE arrays of <= ``chunk``.

    The format follows the suffix (``.log`` candump -L, ``.asc``, ``.blf``, ``.trc``,
    ``.csv`` python-can CSV, ``.mcap``; ``.gz`` looked through; anything else goes to
    python-can's LogReader). Pass a :class:`ReadReport` to learn what was skipped.
    """
    path = os.fspath(path)
    if chunk < 1:
        raise InputError(f"chunk must be >= 1 frame, got {chunk}")
    if not os.path.exists(path):
        raise InputError(f"{path}: no such file")
    if os.path.isdir(path):
        raise InputError(f"{path}: is a directory, not a log")
    if os.path.getsize(path) == 0:
        raise InputError(f"{path}: empty file")
    report = report if report is not None else ReadReport(path)
    reader = pick_reader(path)
    for a in _rechunk(reader(path, report), chunk):
        report.frames += a.size
        yield a


def read_all(path: str | os.PathLike, report: ReadReport | None = None) -> np.ndarray:
    """All frames of a log in one array (for tests and small logs)."""
    parts = list(read_frames(path, chunk=1 << 30, report=report))
    return np.concatenate(parts) if parts else empty(0)
