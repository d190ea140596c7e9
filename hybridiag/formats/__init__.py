"""File formats, in one home: CAN frame logs (candump, ASC, BLF, TRC, python-can CSV,
MCAP) read and written by suffix (:mod:`.registry`), and the results MCAP."""

from __future__ import annotations

from .registry import DEFAULT_CHUNK, LOG_FORMATS, read_all, read_frames
from .report import ReadReport

__all__ = ["DEFAULT_CHUNK", "LOG_FORMATS", "ReadReport", "read_all", "read_frames"]
