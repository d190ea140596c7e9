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
