"""CAN frames as numpy arrays: the one in-memory form that readers, the bus nodes,
the decoder and the writers exchange.

Times are float64 seconds (log time, never the wall clock, DESIGN.md "Time"); ``id``
is the arbitration id without flag bits, ``ext`` says 29-bit, ``flags`` carries
FLAG_* bits (error frame, remote frame) so nothing read is silently dropped.
"""

from __future__ import annotations

import numpy as np

FRAME_DTYPE = np.dtype(
    [
        ("t", "<f8"),       # s
        ("id", "<u4"),      # arbitration id (29 or 11 bit), no flag bits
        ("ext", "u1"),      # 1 = extended (29-bit) id
        ("flags", "u1"),    # FLAG_* bits
        ("dlc", "u1"),      # data length code as received (0..8 for classic CAN)
        ("channel", "u1"),  # logger channel index, 0 when unknown
        ("data", "u1", (8,)),
    ]
)

FLAG_ERROR = 0x01
FLAG_REMOTE = 0x02
FLAG_FD = 0x04


def empty(n: int = 0) -> np.ndarray:
    """An array of ``n`` zeroed frames."""
    return np.zeros(n, dtype=FRAME_DTYPE)


def join(parts) -> np.ndarray:
    """``np.concatenate(parts)`` of frame arrays, copied as bytes where every part is a
    contiguous FRAME_DTYPE array: numpy copies a structured dtype with a subarray field
    record by record, field by field (~1 GB/s; a 1 h log's frames took 0.04-0.08 s to
    join into chunks), its bytes at memory speed. The same array either way."""
    parts = list(parts)
    if len(parts) == 1:
        return parts[0]
    if parts and all(p.dtype == FRAME_DTYPE and p.ndim == 1 and p.flags.c_contiguous for p in parts):
        return np.concatenate([p.view(np.uint8) for p in parts]).view(FRAME_DTYPE)
    return np.concatenate(parts)
