"""A CAN bus between two processes of this machine: one end of a Unix socket pair.

python-can's ``virtual`` bus is in-process only, so a plant and an ECU node in two
processes (bench/bench_hil.py ``--processes``; ``run_hil(plant_process=True)``) share
``socket.socketpair(AF_UNIX, SOCK_SEQPACKET)``: nothing leaves the machine, no network
address exists. Each datagram is a batch of frames in :data:`frames.FRAME_DTYPE`
(the bytes a frame array holds, timestamps included), so, as on the virtual bus, the
frames carry the sender's bus time. A full socket blocks the sender (nothing is
dropped); a closed peer reads as an idle bus.

:class:`LoopbackBus` is a ``can.BusABC`` (``send``/``recv`` of ``can.Message`` work),
and :func:`hybridiag.can.bus.frame_io` gives its :class:`LoopbackFrameIO`, which moves
frame arrays without a ``Message`` per frame, receiving into a buffer allocated once.
"""

from __future__ import annotations

import collections
import select
import socket

import can
import numpy as np

from ..errors import InputError
from . import frames as fr

CHUNK = 512  # frames per datagram at most (12 KiB); a receive batch takes whole datagrams
SEND_WAIT = 10.0  # s a full socket may block a sender before its send fails


def socket_pair() -> tuple[socket.socket, socket.socket]:
    """Two connected ends; give one to each process (e.g. across ``os.fork``)."""
    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    for s in (a, b):
        s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
    return a, b


class LoopbackBus(can.BusABC):
    """One end of a :func:`socket_pair` as a python-can bus (see the module docstring)."""

    def __init__(self, sock: socket.socket, channel: str = "loopback", **kwargs):
        self.sock = sock
        self.channel_info = f"loopback:{channel}"
        self._queue: collections.deque[can.Message] = collections.deque()
        self.io = LoopbackFrameIO(self)
        super().__init__(channel=channel, **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        from .bus import messages_to_frames

        self.io.send(messages_to_frames([msg]))

    def _recv_internal(self, timeout: float | None):
        from .bus import frames_to_messages

        if not self._queue:
            f = self.io.recv(timeout)
            self._queue.extend(frames_to_messages(f))
        if not self._queue:
            return None, False
        return self._queue.popleft(), False

    def fileno(self) -> int:
        return self.sock.fileno()

    def shutdown(self) -> None:
        super().shutdown()
        try:
            self.sock.close()
        except OSError:
            pass


class LoopbackFrameIO:
    """Frame arrays over a :class:`LoopbackBus` (the interface of bus.FrameIO)."""

    def __init__(self, bus: LoopbackBus, max_n: int = 8192):
        self.bus = bus
        self.sock = bus.sock
        self._poll = select.poll()
        self._poll.register(self.sock.fileno(), select.POLLIN)
        self._wpoll = select.poll()
        self._wpoll.register(self.sock.fileno(), select.POLLOUT)
        self._buf = fr.empty(max_n + CHUNK)
        self._bytes = memoryview(self._buf.view(np.uint8))
        self.closed = False  # the other end has gone

    def recv(self, timeout: float | None, max_n: int = 8192) -> np.ndarray:
        """Wait up to ``timeout`` s (None: until one comes) for a datagram, then take what
        is queued (whole datagrams, about max_n frames at most); a copy the caller may keep."""
        from .bus import messages_to_frames

        q = self.bus._queue
        if q:  # messages read through bus.recv and not yet taken
            f = messages_to_frames(list(q))
            q.clear()
            return f
        if not self.closed and not self._poll.poll(-1 if timeout is None else max(0, int(timeout * 1e3))):
            return fr.empty(0)
        size = fr.FRAME_DTYPE.itemsize
        room = min(max_n, len(self._buf) - CHUNK)
        n = 0
        while n < max(room, 1) and n + CHUNK <= len(self._buf):
            try:
                k = self.sock.recv_into(self._bytes[n * size:], CHUNK * size, socket.MSG_DONTWAIT)
            except BlockingIOError:
                break
            except ConnectionResetError:
                # the peer closed with frames of ours unread: the kernel reports that once,
                # before the datagrams it sent last, which are still queued here
                continue
            except OSError:
                self.closed = True
                break
            if k == 0:
                self.closed = True
                break
            n += k // size
        if not n and self.closed:  # the other end has gone: an idle bus, not a busy loop
            import time

            time.sleep(timeout if timeout is not None else 0.1)
        return self._buf[:n].copy()

    def drain(self) -> int:
        """Discard what is queued for this end (a sender that never reads, as the paced
        plant, would otherwise fill the socket and block the other end); frames dropped."""
        n = 0
        size = fr.FRAME_DTYPE.itemsize
        while True:
            try:
                k = self.sock.recv_into(self._bytes, CHUNK * size, socket.MSG_DONTWAIT)
            except BlockingIOError:
                return n
            except ConnectionResetError:
                continue
            except OSError:
                return n
            if k == 0:
                return n
            n += k // size

    def send(self, frames: np.ndarray, retry_s: float = 2.0) -> int:
        """Send the frames; a full socket is waited out (nothing dropped), for at least
        SEND_WAIT s in all before the send fails in one line."""
        f = np.ascontiguousarray(frames.reshape(-1))
        b = f.view(np.uint8)
        size = fr.FRAME_DTYPE.itemsize
        for i in range(0, len(f), CHUNK):
            chunk = b[i * size: min(len(f), i + CHUNK) * size]
            while True:
                try:
                    self.sock.send(chunk, socket.MSG_DONTWAIT)
                    break
                except BlockingIOError:
                    if not self._wpoll.poll(int(max(retry_s, SEND_WAIT) * 1e3)):
                        raise InputError(f"CAN send failed: the loopback peer read nothing for "
                                         f"{max(retry_s, SEND_WAIT):.0f} s") from None
                except (BrokenPipeError, ConnectionResetError):
                    self.closed = True  # nobody listens any more: the frames go nowhere, as on a bus
                    return len(f)
                except OSError as e:
                    raise InputError(f"CAN send failed: {e.strerror or e}") from None
        return len(f)
