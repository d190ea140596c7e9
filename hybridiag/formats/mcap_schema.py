"""The MCAP channels hybridiag reads and writes for CAN frames.

1. ``hybridiag/FrameBatch`` — the project's own channel: many frames per message.

   ====================  ==========================================================
   topic                 ``/can/frames``
   schema name           ``hybridiag/FrameBatch``
   schema encoding       ``hybridiag.frames.v1`` (schema data: this table as JSON)
   message encoding      ``hybridiag.frames.v1``
   message log_time      first frame's time, integer ns (log time, not wall clock)
   message publish_time  last frame's time, integer ns
   message data          N records of 24 bytes, little-endian, packed, no header:
   ====================  ==========================================================

   ======  ======  ====  =====================================================
   offset  field   type  meaning
   ======  ======  ====  =====================================================
   0       t       f8    frame time, s (float64, exactly as it was read)
   8       id      u4    arbitration id, no flag bits (11 or 29 bit)
   12      ext     u1    1 = extended (29-bit) id
   13      flags   u1    bit 0 error frame, bit 1 remote frame, bit 2 CAN FD
   14      dlc     u1    data length code as received
   15      channel u1    logger channel index (0 when unknown)
   16      data    u1x8  payload, zero-padded past dlc
   ======  ======  ====  =====================================================

   It is ``hybridiag.can.frames.FRAME_DTYPE`` byte for byte, so a reader is
   ``np.frombuffer(message.data, FRAME_DTYPE)``: no per-frame work at all.

2. ROS 2 ``can_msgs/msg/Frame`` (ros2_socketcan's convention), one frame per message,
   CDR (little-endian) encoded; topic ``/from_can_bus`` by default when writing, any
   topic with that schema when reading. Time resolution 1 ns (header.stamp).
"""

from __future__ import annotations

import json

import numpy as np

from hybridiag.can.frames import FRAME_DTYPE

BATCH_TOPIC = "/can/frames"
BATCH_SCHEMA = "hybridiag/FrameBatch"
BATCH_ENCODING = "hybridiag.frames.v1"
BATCH_FRAMES_PER_MESSAGE = 4096

BATCH_SCHEMA_DATA = json.dumps(
    {
        "title": BATCH_SCHEMA,
        "encoding": BATCH_ENCODING,
        "record_size": FRAME_DTYPE.itemsize,
        "byte_order": "little",
        "fields": [
            {"name": name, "offset": FRAME_DTYPE.fields[name][1],
             "type": FRAME_DTYPE.fields[name][0].str if FRAME_DTYPE.fields[name][0].shape == ()
             else f"{FRAME_DTYPE.fields[name][0].base.str}x{FRAME_DTYPE.fields[name][0].shape[0]}"}
            for name in FRAME_DTYPE.names
        ],
    },
    indent=1,
).encode()

assert FRAME_DTYPE.itemsize == 24 and not FRAME_DTYPE.isalignedstruct

ROS2_TOPIC = "/from_can_bus"
ROS2_SCHEMA = "can_msgs/msg/Frame"
ROS2_SCHEMA_ENCODING = "ros2msg"
ROS2_ENCODING = "cdr"
ROS2_SCHEMA_DATA = b"""std_msgs/Header header
uint32 id
bool is_rtr
bool is_extended
bool is_error
uint8 dlc
uint8[8] data
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""

CDR_LE = b"\x00\x01\x00\x00"


def ros2_encode(frames: np.ndarray, frame_id: str = "can0") -> list[bytes]:
    """CDR payloads of can_msgs/msg/Frame, one per frame."""
    fid = frame_id.encode() + b"\0"
    head = 12 + len(fid)                   # sec, nanosec, string length, chars
    pad = (-head) % 4                      # align the uint32 id
    size = 4 + head + pad + 4 + 4 + 8
    n = frames.size
    out = np.zeros((n, size), dtype=np.uint8)
    out[:, :4] = np.frombuffer(CDR_LE, dtype=np.uint8)
    sec, nsec = split_ns(frames["t"])
    out[:, 4:8] = sec.astype("<i4").view(np.uint8).reshape(n, 4)
    out[:, 8:12] = nsec.astype("<u4").view(np.uint8).reshape(n, 4)
    out[:, 12:16] = np.frombuffer(np.uint32(len(fid)).tobytes(), dtype=np.uint8)
    out[:, 16 : 16 + len(fid)] = np.frombuffer(fid, dtype=np.uint8)
    p = 4 + head + pad
    out[:, p : p + 4] = frames["id"].astype("<u4").view(np.uint8).reshape(n, 4)
    out[:, p + 4] = (frames["flags"] & 2) != 0
    out[:, p + 5] = frames["ext"]
    out[:, p + 6] = (frames["flags"] & 1) != 0
    out[:, p + 7] = frames["dlc"]
    out[:, p + 8 : p + 16] = frames["data"]
    return [row.tobytes() for row in out]


def split_ns(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Seconds and nanoseconds (rounded to the nearest ns) of float times."""
    ns = np.round(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)
    return ns // 1_000_000_000, ns % 1_000_000_000


def ros2_decode(payloads: list[bytes]) -> tuple[np.ndarray, int]:
    """Frames from CDR payloads; returns (frames, number of payloads not decoded)."""
    from hybridiag.can.frames import FLAG_ERROR, FLAG_REMOTE, empty

    if not payloads:
        return empty(0), 0
    lengths = np.fromiter((len(p) for p in payloads), dtype=np.int64, count=len(payloads))
    out = empty(len(payloads))
    good = np.zeros(len(payloads), dtype=bool)
    for length in np.unique(lengths):
        rows = np.flatnonzero(lengths == length)
        if length < 40:
            continue
        m = np.frombuffer(b"".join(payloads[i] for i in rows), dtype=np.uint8).reshape(-1, length)
        little = (m[:, 1] == 1) & (m[:, 0] == 0)
        slen = m[:, 12:16].copy().view("<u4").ravel().astype(np.int64)
        p = 16 + slen
        p = p + (-(p - 4)) % 4
        ok = little & (p + 16 == length)
        if not ok.any():
            continue
        p0 = int(p[ok][0])
        ok &= p == p0
        sec = m[:, 4:8].copy().view("<i4").ravel()
        nsec = m[:, 8:12].copy().view("<u4").ravel()
        r = rows[ok]
        mm = m[ok]
        out["t"][r] = sec[ok] + nsec[ok] / 1e9
        out["id"][r] = mm[:, p0 : p0 + 4].copy().view("<u4").ravel()
        out["flags"][r] = np.where(mm[:, p0 + 4] != 0, FLAG_REMOTE, 0) | np.where(
            mm[:, p0 + 6] != 0, FLAG_ERROR, 0
        )
        out["ext"][r] = mm[:, p0 + 5] != 0
        out["dlc"][r] = mm[:, p0 + 7]
        out["data"][r] = mm[:, p0 + 8 : p0 + 16]
        good[r] = True
    return out[good], int((~good).sum())
