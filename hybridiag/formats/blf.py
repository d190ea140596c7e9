"""Vector BLF logs (``.blf``): a numpy parser of the container and its CAN objects.

A BLF file is a 144-byte ``LOGG`` header and a sequence of ``LOBJ`` objects; the
frames sit in (usually zlib-compressed) LOG_CONTAINER objects, one object per frame,
and an object may continue in the next container. Within a container the CAN_MESSAGE
(1), CAN_MESSAGE2 (86) and CAN_ERROR_EXT (73) objects are decoded together with numpy,
a whole container in one go when its objects have one size (what loggers, python-can
included, write); other object types python-can knows (CAN FD) go through python-can's
own object parser, and the rest is counted as skipped. Timestamps: ``ticks / 1e9``
(or ``/ 1e5``) ``+ start``, which is the same float that python-can's Decimal
arithmetic gives.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator

import numpy as np

from hybridiag.can.frames import FLAG_ERROR, FLAG_REMOTE, empty
from hybridiag.errors import InputError

from .common import message_row, rows_to_frames
from .report import ReadReport

FILE_HEADER = struct.Struct("<4sLBBBBBBBBQQLL8H8H")
OBJ_BASE = struct.Struct("<4sHHLL")
CONTAINER = struct.Struct("<H6xL4x")
LOG_CONTAINER = 10
CAN_MESSAGE, CAN_MESSAGE2, CAN_ERROR_EXT = 1, 86, 73
CAN_MSG_EXT = 0x80000000
REMOTE_FLAG = 0x80
SIG = np.frombuffer(b"LOBJ", dtype="<u4")[0]


def _u(data: np.ndarray, off: np.ndarray, dtype: str) -> np.ndarray:
    """Little-endian integers of ``dtype`` at byte offsets ``off``."""
    size = np.dtype(dtype).itemsize
    win = np.lib.stride_tricks.sliding_window_view(data, size)
    return np.ascontiguousarray(win[off]).view(dtype).ravel()


class _Parser:
    def __init__(self, start: float, report: ReadReport) -> None:
        self.start = start
        self.report = report
        self._pc = None

    def objects(self, data: bytes) -> tuple[np.ndarray, int]:
        """Frames of the whole objects in ``data`` and the offset where the tail starts."""
        arr = np.frombuffer(data, dtype=np.uint8)
        offs, end = self._uniform(arr)
        if offs is None:
            offs, end = self._walk(data)
        return self._decode(data, arr, offs), end

    @staticmethod
    def _uniform(arr: np.ndarray):
        """Object offsets when every object has one size (no padding search needed)."""
        if arr.size < 16:
            return None, 0
        size = int(_u(arr, np.array([8]), "<u4")[0])
        if size < 32 or size % 4:
            return None, 0
        n = arr.size // size
        offs = np.arange(n, dtype=np.int64) * size
        if not ((_u(arr, offs, "<u4") == SIG).all() and (_u(arr, offs + 8, "<u4") == size).all()):
            return None, 0
        tail = n * size
        # what follows must be the start of an incomplete object of the same size (it
        # continues in the next container), or the walker takes over
        if arr.size - tail >= 16:
            head = _u(arr, np.array([tail, tail + 8]), "<u4")
            if head[0] != SIG or head[1] != size:
                return None, 0
        return offs, tail

    def _walk(self, data: bytes):
        offs = []
        pos, n = 0, len(data)
        while True:
            found = data.find(b"LOBJ", pos, pos + 8)
            if found < 0:
                if pos + 8 > n:
                    break
                raise _Corrupt(f"no BLF object where one should start (container byte {pos})")
            if found + 16 > n:
                pos = found
                break
            size = struct.unpack_from("<L", data, found + 8)[0]
            if size < 16:
                raise _Corrupt(f"BLF object of impossible size {size}")
            if found + size > n:
                pos = found
                break
            offs.append(found)
            pos = found + size
        return np.asarray(offs, dtype=np.int64), pos

    def _decode(self, data: bytes, arr: np.ndarray, offs: np.ndarray) -> np.ndarray:
        if offs.size == 0:
            return empty(0)
        hsize = _u(arr, offs + 4, "<u2").astype(np.int64)
        hver = _u(arr, offs + 6, "<u2")
        otype = _u(arr, offs + 12, "<u4")
        tflags = _u(arr, offs + 16, "<u4")
        ticks = _u(arr, offs + 24, "<u8")
        t = np.where(tflags == 1, ticks / 1e5, ticks / 1e9) + self.start
        p = offs + hsize
        known_hdr = (hver == 1) | (hver == 2)
        classic = known_hdr & ((otype == CAN_MESSAGE) | (otype == CAN_MESSAGE2))
        error = known_hdr & (otype == CAN_ERROR_EXT)
        out = empty(offs.size)
        keep = classic | error
        out["t"] = t
        for mask, ch_at, dlc_at, id_at, data_at in (
            (classic, 0, 3, 4, 8), (error, 0, 10, 16, 24)
        ):
            if not mask.any():
                continue
            q = p[mask]
            can_id = _u(arr, q + id_at, "<u4")
            dlc = arr[q + dlc_at]
            sub = out[mask]
            sub["id"] = can_id & 0x1FFFFFFF
            sub["ext"] = (can_id & CAN_MSG_EXT) != 0
            sub["dlc"] = dlc
            sub["channel"] = (_u(arr, q + ch_at, "<u2").astype(np.int64) - 1).clip(0, 255)
            payload = np.lib.stride_tricks.sliding_window_view(arr, 8)[q + data_at]
            payload[np.arange(8)[None, :] >= dlc[:, None]] = 0
            sub["data"] = payload
            if mask is classic:
                sub["flags"] = np.where(arr[q + 2] & REMOTE_FLAG, FLAG_REMOTE, 0)
            else:
                sub["flags"] = FLAG_ERROR
            out[mask] = sub
        rest = np.flatnonzero(~keep)
        if rest.size == 0:
            return out
        got, at = [], []
        for i in rest:
            o = int(offs[i])
            size = int(_u(arr, np.array([o + 8]), "<u4")[0])
            for msg in self._python_can(data[o : o + size]):
                got.append(message_row(msg))
                at.append(i)
            if not got or at[-1] != i:
                self.report.skip(f"BLF objects of type {int(otype[i])}", 1)
        frames = out[keep]
        if got:
            pos = np.searchsorted(np.flatnonzero(keep), np.asarray(at))
            frames = np.insert(frames, pos, rows_to_frames(got))
        return frames

    def _python_can(self, obj: bytes):
        """python-can's own object parser, for object types not decoded here."""
        import can

        if self._pc is None:
            self._pc = object.__new__(can.BLFReader)
            self._pc.start_timestamp = self.start
        try:
            return list(self._pc._parse_data(obj))
        except Exception:  # noqa: BLE001 - an unknown object is skipped and counted
            return []


class _Corrupt(Exception):
    pass


def systemtime_to_timestamp(st) -> float:
    """The header's SYSTEMTIME as python-can's BLFReader converts it (same float)."""
    import datetime

    try:
        return datetime.datetime(
            st[0], st[1], st[3], st[4], st[5], st[6], st[7] * 1000, tzinfo=datetime.timezone.utc
        ).timestamp()
    except ValueError:
        return 0


def read(path: str, report: ReadReport) -> Iterator[np.ndarray]:
    report.format = "blf"
    from . import _textscan

    with _textscan.open_binary(path) as f:  # .blf.gz too
        head = f.read(FILE_HEADER.size)
        if len(head) < FILE_HEADER.size or head[:4] != b"LOGG":
            raise InputError(f"{path}: not a BLF file (no LOGG header)")
        header = FILE_HEADER.unpack(head)
        start = systemtime_to_timestamp(header[14:22])
        f.read(max(0, header[1] - FILE_HEADER.size))
        parser = _Parser(start, report)
        tail = b""
        while True:
            at = f.tell()
            base = f.read(OBJ_BASE.size)
            if not base:
                break
            if len(base) < OBJ_BASE.size:
                report.error = f"truncated BLF object header at byte {at}"
                break
            sig, _, _, size, otype = OBJ_BASE.unpack(base)
            if sig != b"LOBJ" or size < OBJ_BASE.size:
                report.error = f"corrupted BLF object at byte {at}"
                break
            body = f.read(size - OBJ_BASE.size)
            truncated = len(body) < size - OBJ_BASE.size
            f.read(size % 4)
            if otype != LOG_CONTAINER:
                report.skip(f"BLF objects of type {otype}", 1)
                if truncated:
                    report.error = f"truncated BLF file at byte {at}"
                    break
                continue
            if len(body) < CONTAINER.size:
                report.error = f"truncated BLF container at byte {at}"
                break
            method, _ = CONTAINER.unpack_from(body)
            payload = body[CONTAINER.size :]
            try:
                if method == 0:
                    data = payload
                elif method == 2:
                    # a truncated stream still gives what it holds
                    data = zlib.decompressobj().decompress(payload)
                else:
                    report.skip(f"BLF containers with compression {method}", 1)
                    continue
            except zlib.error as e:
                report.error = f"corrupted BLF container at byte {at} ({e})"
                break
            data = tail + data if tail else data
            try:
                frames, end = parser.objects(data)
            except _Corrupt as e:
                report.error = f"{e} (container at byte {at})"
                break
            tail = data[end:]
            yield frames
            if truncated:
                report.error = f"truncated BLF file (container at byte {at})"
                break
