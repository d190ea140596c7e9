"""Opening a python-can bus the python-can way, and frame arrays <-> can.Message.

``open_bus(interface, channel)`` follows python-can's conventions: options not given
come from its config file or the CAN_INTERFACE / CAN_CHANNEL environment variables;
with none of those the embedded default is the in-process ``virtual`` bus. On the
virtual bus the Message timestamps are passed through (the plant's bus time); on
SocketCAN the kernel stamps them, and the socket gets a large receive buffer, or a
burst is dropped silently.
"""

from __future__ import annotations

import os
import socket

import can
import numpy as np

from ..errors import InputError
from . import frames as fr

RCVBUF_BYTES = 8 * 1024 * 1024
DEFAULT_VIRTUAL_CHANNEL = "hybridiag"


def open_bus(interface: str | None = None, channel: str | None = None, **kw) -> can.BusABC:
    """A python-can bus; see the module docstring. Raises InputError with one line."""
    cfg = {}
    if interface is None and channel is None and not os.environ.get("CAN_INTERFACE"):
        try:
            cfg = dict(can.util.load_config())
        except Exception:  # noqa: BLE001 - no usable config: the embedded default
            cfg = {}
    interface = interface or os.environ.get("CAN_INTERFACE") or cfg.get("interface") or "virtual"
    channel = channel or os.environ.get("CAN_CHANNEL") or cfg.get("channel")
    if interface == "virtual":
        kw.setdefault("preserve_timestamps", True)
        channel = channel or DEFAULT_VIRTUAL_CHANNEL
    if interface == "udp_multicast":
        raise InputError("the udp_multicast interface is not supported (use virtual or socketcan)")
    try:
        bus = can.Bus(interface=interface, channel=channel, **kw)
    except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as e:
        raise InputError(f"cannot open CAN bus {interface}:{channel}: {e}") from None
    if interface == "socketcan":
        sock = getattr(bus, "socket", None)
        if sock is not None:
            _large_rcvbuf(sock, f"{interface}:{channel}")
    return bus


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
