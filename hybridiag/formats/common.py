"""What the log formats share: python-can's reader as a fallback, and python-can messages as frame rows."""

from __future__ import annotations

import os
from collections.abc import Iterator

import numpy as np

from hybridiag.can.frames import FLAG_ERROR, FLAG_FD, FLAG_REMOTE, FRAME_DTYPE
from hybridiag.errors import InputError

from .report import ReadReport


def format_suffix(path: str) -> str:
    """The format suffix of ``path``, looking through a trailing ``.gz``."""
    name = os.path.basename(str(path)).lower()
    if name.endswith(".gz"):
        name = name[:-3]
    return os.path.splitext(name)[1]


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
