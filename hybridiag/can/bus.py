"""Opening a python-can bus the python-can way, and frame arrays <-> can.Message.

``open_bus(interface, channel, ...)`` hands what was given to ``can.Bus``, which merges
it key by key over the CAN_INTERFACE / CAN_CHANNEL / CAN_BITRATE / CAN_CONFIG
environment over its config file (``can.util.load_config``); only when none of them
names an interface is the embedded default the in-process ``virtual`` bus. On the
virtual bus the Message timestamps are passed through (the plant's bus time); on
SocketCAN the kernel stamps them, and the socket gets a large receive buffer, or a
burst is dropped silently.
"""

from __future__ import annotations

import socket
import struct

import can
import numpy as np

from ..errors import InputError
from . import frames as fr

RCVBUF_BYTES = 8 * 1024 * 1024
DEFAULT_VIRTUAL_CHANNEL = "hybridiag"


def _interface_configured(given: dict) -> bool:
    """Does any of python-can's sources (given, can.rc, environment, config file) name an
    interface? If none does, python-can has no bus to open and we use the virtual one."""
    from can import util

    sources = [given, getattr(can, "rc", {}) or {}]
    for load in (util.load_environment_config, util.load_file_config):
        try:
            sources.append(load() or {})
        except Exception:  # noqa: BLE001 - an unreadable config file names nothing
            pass
    return any(src.get("interface") or src.get("bustype") for src in sources)


def given_config(interface: str | None = None, channel: str | None = None, *,
                 bitrate: int | None = None, fd: bool | None = None,
                 extra: dict | None = None) -> dict:
    """What the user gave (``None`` = not given), as python-can's config keys."""
    given = dict(extra or {})
    for k, v in (("interface", interface), ("channel", channel), ("bitrate", bitrate), ("fd", fd)):
        if v is not None:
            given[k] = v
    return given


def resolve_config(given: dict) -> tuple[dict, bool]:
    """python-can's own merge of ``given`` over the environment over its config file, key
    by key (``can.util.load_config``); ``(config, defaulted)``, where ``defaulted`` says no
    source named an interface and the embedded virtual bus was chosen."""
    given = {k: v for k, v in given.items() if v is not None}
    defaulted = not _interface_configured(given)
    if defaulted:
        given = {**given, "interface": "virtual"}
    try:
        cfg = dict(can.util.load_config(config=given))
    except (can.CanInterfaceNotImplementedError, ValueError, TypeError) as e:
        raise InputError(f"cannot open CAN bus: {e}") from None
    return cfg, defaulted


def open_bus(interface: str | None = None, channel: str | None = None, *,
             bitrate: int | None = None, fd: bool | None = None, extra: dict | None = None,
             **kw) -> can.BusABC:
    """A python-can bus; see the module docstring. Raises InputError with one line.

    What was given goes to ``can.Bus`` as it is, so python-can merges it with its
    environment variables and config file exactly as it documents; only when no source
    names an interface does the virtual bus stand in (channel ``hybridiag``).
    """
    given = given_config(interface, channel, bitrate=bitrate, fd=fd, extra={**(extra or {}), **kw})
    cfg, defaulted = resolve_config(given)
    if defaulted:
        given["interface"] = "virtual"
    kind = cfg.get("interface")
    if kind == "udp_multicast":
        raise InputError("the udp_multicast interface is not supported (use virtual or socketcan)")
    if kind == "virtual":
        given.setdefault("preserve_timestamps", True)
        if cfg.get("channel") is None:
            given["channel"] = DEFAULT_VIRTUAL_CHANNEL
    name = f"{kind}:{given.get('channel', cfg.get('channel'))}"
    try:
        bus = can.Bus(**given)
    except (can.CanError, OSError, ValueError, TypeError, ImportError, NotImplementedError) as e:
        raise InputError(f"cannot open CAN bus {name}: {e}") from None
    if kind == "socketcan":
        sock = getattr(bus, "socket", None)
        if sock is not None:
            _large_rcvbuf(sock, name)
    return bus


def warn_if_alone(bus: can.BusABC, node: str) -> None:
    """A node in its own process on the in-process virtual bus hears nobody: say so."""
    if bus_kind(bus) == "virtual":
        import sys

        print(f"hybridiag: warning: {node} is on the in-process virtual bus "
              f"({bus.channel_info}); no other process can reach it (give --interface/--channel, "
              "CAN_INTERFACE or a python-can config file)", file=sys.stderr)


def _large_rcvbuf(sock: socket.socket, name: str) -> int:
    """Ask for RCVBUF_BYTES; SO_RCVBUF is capped by net.core.rmem_max (often 208 KiB,
    a few hundred CAN frames), so try SO_RCVBUFFORCE (root) first, and say so on stderr
    when the buffer stays small: a burst beyond it is dropped by the kernel, silently."""
    for opt in (getattr(socket, "SO_RCVBUFFORCE", 33), socket.SO_RCVBUF):
        try:
            sock.setsockopt(socket.SOL_SOCKET, opt, RCVBUF_BYTES)
            break
        except OSError:
            continue
    try:
        got = int(sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF))
    except OSError:
        return 0
    if got < RCVBUF_BYTES:  # the kernel reports twice what it grants: got is the real size
        import sys

        print(f"hybridiag: warning: {name}: receive buffer {got // 1024} KiB, not "
              f"{RCVBUF_BYTES // 1024} KiB (net.core.rmem_max); bursts beyond it are dropped "
              f"(sysctl -w net.core.rmem_max={RCVBUF_BYTES})", file=sys.stderr)
    return got


def bus_kind(bus: can.BusABC) -> str:
    return type(bus).__name__.replace("Bus", "").lower()


def carries_bus_time(bus: can.BusABC) -> bool:
    """Do frames keep the sender's timestamps (bus time)? The in-process virtual bus and
    the two-process loopback do; on a real interface the receiving kernel stamps them."""
    return bus_kind(bus) in ("virtual", "loopback")


def messages_to_frames(msgs: list[can.Message]) -> np.ndarray:
    """can.Message list -> FRAME_DTYPE array (error/remote frames kept as flags)."""
    n = len(msgs)
    f = fr.empty(n)
    if n == 0:
        return f
    f["t"] = [m.timestamp for m in msgs]
    f["id"] = [m.arbitration_id for m in msgs]
    f["ext"] = [m.is_extended_id for m in msgs]
    f["flags"] = [(fr.FLAG_ERROR if m.is_error_frame else 0) | (fr.FLAG_REMOTE if m.is_remote_frame else 0)
                  | (fr.FLAG_FD if m.is_fd else 0) for m in msgs]
    f["dlc"] = [min(m.dlc, 255) for m in msgs]
    raw = b"".join(bytes(m.data[:8]).ljust(8, b"\0") for m in msgs)
    f["data"] = np.frombuffer(raw, dtype=np.uint8).reshape(n, 8)
    return f


def frames_to_messages(f: np.ndarray) -> list[can.Message]:
    """FRAME_DTYPE array -> can.Message list (for sending)."""
    out = []
    data = f["data"].tobytes()
    for i, (t, cid, ext, flags, dlc) in enumerate(zip(f["t"].tolist(), f["id"].tolist(), f["ext"].tolist(),
                                                       f["flags"].tolist(), f["dlc"].tolist())):
        if flags & fr.FLAG_ERROR:
            out.append(can.Message(timestamp=t, is_error_frame=True))
            continue
        out.append(can.Message(timestamp=t, arbitration_id=cid, is_extended_id=bool(ext),
                               is_remote_frame=bool(flags & fr.FLAG_REMOTE), dlc=min(dlc, 8),
                               data=data[8 * i: 8 * i + min(dlc, 8)], check=False))
    return out


def send_all(bus: can.BusABC, msgs: list[can.Message], retry_s: float = 2.0) -> int:
    """Send every message; a full transmit queue (ENOBUFS) is waited out, not dropped."""
    import time

    for m in msgs:
        deadline = None
        while True:
            try:
                bus.send(m, timeout=0.2)
                break
            except can.CanError as e:
                deadline = deadline or time.monotonic() + retry_s
                if time.monotonic() > deadline:
                    raise InputError(f"CAN send failed: {e}") from None
                time.sleep(0.0005)
    return len(msgs)


# ---- frame arrays on and off a bus ---------------------------------------------------------
class FrameIO:
    """Frame arrays (:mod:`.frames`) from and onto a python-can bus, in batches.

    The generic path goes through ``can.Message`` (``bus.recv``/``bus.send``); a
    SocketCAN bus opened by python-can gets :class:`SocketcanFrameIO`, which reads and
    writes the raw ``struct can_frame`` bytes of that same socket (python-can set it up:
    channel, filters in the kernel, SO_TIMESTAMPNS, FD mode).
    """

    def __init__(self, bus: can.BusABC):
        self.bus = bus

    def recv(self, timeout: float, max_n: int = 8192) -> np.ndarray:
        """Wait up to ``timeout`` s for a frame, then take what is queued (at most max_n)."""
        msg = self.bus.recv(timeout=timeout)
        if msg is None:
            return fr.empty(0)
        batch = [msg]
        while len(batch) < max_n:
            m = self.bus.recv(timeout=0.0)
            if m is None:
                break
            batch.append(m)
        return messages_to_frames(batch)

    def send(self, frames: np.ndarray, retry_s: float = 2.0) -> int:
        return send_all(self.bus, frames_to_messages(frames), retry_s=retry_s)


_CAN_EFF, _CAN_RTR, _CAN_ERR = 0x80000000, 0x40000000, 0x20000000
_CAN_MTU, _CANFD_MTU = 16, 72
_HEAD = struct.Struct("=IBB1xB")    # can_id, len, flags, len8_dlc (linux/can.h)
_STAMP = struct.Struct("@ll")       # struct timespec
_ROW = struct.Struct("<dIBBBB8s")   # frames.FRAME_DTYPE
_TXROW = struct.Struct("=IBB1xB8s")  # struct can_frame
_FD_LEN = np.array([next(v for v in (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64, 255) if v >= i)
                    for i in range(256)], dtype=np.uint8)


class SocketcanFrameIO(FrameIO):
    """SocketCAN without a ``can.Message`` per frame: python-can's per-frame path
    (select, recvmsg, dissect, Message, enum flags) costs about 1 ms a frame on the
    emulated CPU of ``vcan-vm``, more than the node's whole budget at 720 frames/s.
    Here one ``recvmsg`` per frame, decoded in numpy per batch; the timestamps are the
    kernel's SO_TIMESTAMPNS, computed as python-can computes them (s + ns * 1e-9), so
    both paths give the same arrays (tests/test_can_bus.py)."""

    def __init__(self, bus: can.BusABC):
        super().__init__(bus)
        import select

        self.sock: socket.socket = bus.socket
        self._select = select.select
        self._anc = socket.CMSG_SPACE(16)

    def recv(self, timeout: float, max_n: int = 8192) -> np.ndarray:
        sock = self.sock
        try:
            if not self._select([sock], [], [], timeout)[0]:
                return fr.empty(0)
        except OSError as e:
            raise InputError(f"CAN receive failed: {e.strerror or e}") from None
        raw, stamps = [], []
        flags = socket.MSG_DONTWAIT
        while len(raw) < max_n:
            try:
                cf, anc, _f, _a = sock.recvmsg(_CANFD_MTU, self._anc, flags)
            except BlockingIOError:
                break
            except OSError as e:
                raise InputError(f"CAN receive failed: {e.strerror or e}") from None
            raw.append(cf)
            stamps.append(anc[0][2] if anc else b"\0" * 16)
        return decode_can_frames(raw, stamps)

    def send(self, frames: np.ndarray, retry_s: float = 2.0) -> int:
        import time

        buf = encode_can_frames(frames)
        mv = memoryview(buf)
        sock = self.sock
        for i in range(len(frames)):
            deadline = None
            while True:
                try:
                    sock.send(mv[_CAN_MTU * i: _CAN_MTU * (i + 1)])
                    break
                except OSError as e:  # ENOBUFS / EAGAIN: the transmit queue is full; wait it out
                    deadline = deadline or time.monotonic() + retry_s
                    if time.monotonic() > deadline:
                        raise InputError(f"CAN send failed: {e.strerror or e}") from None
                    time.sleep(0.0005)
        return len(frames)


def frame_io(bus: can.BusABC) -> FrameIO:
    """The fastest faithful frame I/O for ``bus`` (see :class:`FrameIO`)."""
    if bus_kind(bus) == "loopback":
        return bus.io
    if bus_kind(bus) == "socketcan" and isinstance(getattr(bus, "socket", None), socket.socket) \
            and getattr(bus, "channel", "") and hasattr(socket, "CMSG_SPACE"):
        return SocketcanFrameIO(bus)
    return FrameIO(bus)


def decode_can_frames(raw: list[bytes], stamps: list[bytes]) -> np.ndarray:
    """``struct can_frame`` / ``canfd_frame`` bytes and their ``struct timespec`` ->
    FRAME_DTYPE, as python-can's ``capture_message`` + :func:`messages_to_frames` give
    (one struct pack per frame: a receive batch is mostly a frame or a few, where numpy's
    per-call overhead would dominate)."""
    head, stamp, pack = _HEAD.unpack_from, _STAMP.unpack_from, _ROW.pack
    rows = []
    for cf, ts in zip(raw, stamps):
        cid, size, _flags, len8 = head(cf)
        sec, nsec = stamp(ts) if len(ts) >= _STAMP.size else (0, 0)
        fd = len(cf) == _CANFD_MTU
        size = int(_FD_LEN[size])  # python-can rounds a length up to a valid (FD) length
        dlc = len8 if (not fd and size == 8 and 8 < len8 <= 15) else size  # len8_dlc
        ext = cid & _CAN_EFF
        rtr = cid & _CAN_RTR
        flags = (fr.FLAG_ERROR if cid & _CAN_ERR else 0) | (fr.FLAG_REMOTE if rtr else 0) | \
            (fr.FLAG_FD if fd else 0)
        rows.append(pack(sec + nsec * 1e-9, cid & (0x1FFFFFFF if ext else 0x7FF), 1 if ext else 0, flags,
                         dlc, 0, b"" if rtr else cf[8:8 + min(size, 8)]))  # 8s pads with zeros
    return np.frombuffer(b"".join(rows), dtype=fr.FRAME_DTYPE).copy()


def encode_can_frames(f: np.ndarray) -> bytes:
    """FRAME_DTYPE -> classic ``struct can_frame`` bytes, as python-can's
    ``build_can_frame`` packs :func:`frames_to_messages`' messages."""
    pack = _TXROW.pack
    data = f["data"].tobytes()
    out = []
    for i, (cid, ext, flags, dlc) in enumerate(zip(f["id"].tolist(), f["ext"].tolist(), f["flags"].tolist(),
                                                   f["dlc"].tolist())):
        if flags & fr.FLAG_ERROR:  # a bare error Message: extended, no id, no data
            out.append(pack(_CAN_ERR | _CAN_EFF, 0, 0, 0, b""))
            continue
        n = min(dlc, 8)
        cid = (cid & 0x1FFFFFFF) | _CAN_EFF if ext else cid & 0x7FF
        if flags & fr.FLAG_REMOTE:  # a remote Message carries no data
            out.append(pack(cid | _CAN_RTR, n, 0, n, b""))
        else:
            out.append(pack(cid, n, 0, n, data[8 * i: 8 * i + n]))  # len8_dlc = msg.dlc
    return b"".join(out)
