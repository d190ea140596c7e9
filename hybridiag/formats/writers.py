"""Log writers: frame arrays (or a simulated drive) to candump, ASC, BLF, TRC, CSV, MCAP.

``write_frames(frames, path)`` takes FRAME_DTYPE arrays (one, or an iterable of
chunks); ``write_log(df, path)`` encodes a simulated drive with the CAN codec first
(``hybridiag sim --out FILE``). The format follows the suffix. candump and MCAP have
own writers (fast); ASC, BLF, TRC and CSV go through python-can's writers, so a file is
exactly what python-can writes (python-can's ASC and BLF writers store times relative
to the first frame, TRC cannot hold remote or error frames).
"""

from __future__ import annotations

import os
from collections.abc import Iterable

import numpy as np

from hybridiag.can.frames import FLAG_ERROR, FLAG_FD, FLAG_REMOTE, FRAME_DTYPE
from hybridiag.errors import InputError

from .registry import LOG_SUFFIXES


def _chunks(frames: np.ndarray | Iterable[np.ndarray]) -> Iterable[np.ndarray]:
    if isinstance(frames, np.ndarray):
        frames = [frames]
    for a in frames:
        if a.dtype != FRAME_DTYPE:
            raise InputError(f"frames must be a FRAME_DTYPE array, got dtype {a.dtype}")
        yield a


def write_frames(
    frames: np.ndarray | Iterable[np.ndarray],
    path: str | os.PathLike,
    *,
    ros2: bool = False,
    channel_name: str = "can",
    signals=None,
) -> int:
    """Write frames to ``path`` (format by suffix); returns the number of frames.

    ``ros2=True`` writes an MCAP as ROS 2 can_msgs/msg/Frame instead of the batch
    channel. ``signals`` (a DataFrame with a ``t`` column) adds the decoded signals to
    an MCAP as a JSON channel.
    """
    path = os.fspath(path)
    suffix = os.path.splitext(path)[1].lower()
    if suffix == ".log":
        return _write_candump(_chunks(frames), path, channel_name)
    if suffix == ".mcap":
        from .results_mcap import McapOut

        # LZ4: a third faster to read back than zstd, for files ~1.6x larger
        with McapOut(path, compression="lz4") as out:
            n = out.frames(_chunks(frames), ros2=ros2)
            if signals is not None:
                out.table("/signals", signals, title="hybridiag/Signals")
        return n
    if suffix in (".asc", ".blf", ".trc", ".csv"):
        return _write_python_can(_chunks(frames), path)
    raise InputError(
        f"{path}: unknown log format '{suffix}' (choose from {', '.join(LOG_SUFFIXES)})"
    )


def _write_candump(chunks: Iterable[np.ndarray], path: str, channel_name: str) -> int:
    """candump -L lines, as python-can's CanutilsLogWriter formats them."""
    n = 0
    with open(path, "w", encoding="ascii", newline="\n") as f:
        for a in chunks:
            lines = []
            hexdata = a["data"].tobytes().hex().upper()
            for i, (t, cid, ext, flags, dlc, ch) in enumerate(
                zip(a["t"].tolist(), a["id"].tolist(), a["ext"].tolist(),
                    a["flags"].tolist(), a["dlc"].tolist(), a["channel"].tolist())
            ):
                head = f"({t:f}) {channel_name}{ch} "
                if flags & FLAG_ERROR:
                    lines.append(head + "20000080#\n")
                    continue
                ident = f"{cid:08X}#" if ext else f"{cid:03X}#"
                if flags & FLAG_REMOTE:
                    # can-utils writes the requested length after the R ("123#R3")
                    lines.append(f"{head}{ident}R{dlc if dlc else ''} R\n")
                    continue
                k = min(dlc, 8) * 2
                fd = "#0" if flags & FLAG_FD else ""
                lines.append(f"{head}{ident}{fd}{hexdata[16 * i : 16 * i + k]} R\n")
            f.write("".join(lines))
            n += a.size
    return n


def to_messages(a: np.ndarray):
    """python-can Messages of a frame array (for python-can's writers and buses)."""
    import can

    data = a["data"]
    for i, (t, cid, ext, flags, dlc, ch) in enumerate(
        zip(a["t"].tolist(), a["id"].tolist(), a["ext"].tolist(),
            a["flags"].tolist(), a["dlc"].tolist(), a["channel"].tolist())
    ):
        if flags & FLAG_ERROR:
            yield can.Message(timestamp=t, is_error_frame=True, channel=ch)
        elif flags & FLAG_REMOTE:
            yield can.Message(
                timestamp=t, arbitration_id=cid, is_extended_id=bool(ext),
                is_remote_frame=True, dlc=dlc, channel=ch,
            )
        else:
            yield can.Message(
                timestamp=t, arbitration_id=cid, is_extended_id=bool(ext),
                data=data[i, : min(dlc, 8)].tobytes(), channel=ch,
                is_fd=bool(flags & FLAG_FD),
            )


def _write_python_can(chunks: Iterable[np.ndarray], path: str) -> int:
    import can

    n = 0
    with can.Logger(path) as w:
        for a in chunks:
            for msg in to_messages(a):
                w.on_message_received(msg)
            n += a.size
    return n


def write_log(
    df, path: str | os.PathLike, *, dbc: str | None = None, ros2: bool = False,
    signals: bool = False,
) -> int:
    """Encode a simulated drive (a DataFrame with ``t`` and signal columns) as CAN frames
    with the project's codec (frames stamped half a period off the sample grid, DESIGN.md
    "Time") and write them to ``path``, the format following the suffix.

    For an MCAP, ``ros2=True`` uses ROS 2 can_msgs/msg/Frame instead of the batch
    channel, and ``signals=True`` adds the drive's own columns as JSON on ``/signals``
    (for Foxglove; it makes the file much larger). Returns the number of frames.
    """
    from hybridiag.can.codec import Codec

    path = os.fspath(path)
    codec = Codec(dbc) if dbc else Codec.default()
    frames = codec.encode(df)
    is_mcap = os.path.splitext(path)[1].lower() == ".mcap"
    return write_frames(frames, path, ros2=ros2, signals=df if (signals and is_mcap) else None)


def frames_equal(a: np.ndarray, b: np.ndarray) -> bool:
    """Same frames, field by field (times compared exactly)."""
    return a.size == b.size and all(np.array_equal(a[f], b[f]) for f in FRAME_DTYPE.names)
