"""The SocketCAN receive buffer: asked large, and a small one is said (not silently kept)."""

from __future__ import annotations

import socket

from hybridiag.can import bus


class _Sock:
    def __init__(self, force_ok: bool, cap: int):
        self.force_ok, self.cap, self.size = force_ok, cap, 0

    def setsockopt(self, level, opt, value):
        if opt != socket.SO_RCVBUF and not self.force_ok:
            raise PermissionError("not root")
        self.size = 2 * (value if opt != socket.SO_RCVBUF else min(value, self.cap))

    def getsockopt(self, level, opt):
        return self.size


def test_forced_buffer_is_quiet(capsys):
    assert bus._large_rcvbuf(_Sock(True, 212992), "socketcan:vcan0") == 2 * bus.RCVBUF_BYTES
    assert capsys.readouterr().err == ""


def test_a_buffer_capped_by_rmem_max_is_a_warning(capsys):
    got = bus._large_rcvbuf(_Sock(False, 212992), "socketcan:can0")
    assert got == 2 * 212992
    err = capsys.readouterr().err
    assert "receive buffer 416 KiB" in err and "net.core.rmem_max" in err


# ---- raw SocketCAN frame I/O = python-can's own packing and dissection ----------------------
def _random_wire_frames(n: int, seed: int = 5):
    """can_frame/canfd_frame bytes as the kernel hands them: any id and flag bits, any
    length (classic 0..8 with len8_dlc 9..15 sometimes, FD lengths), garbage after the
    payload, and their SO_TIMESTAMPNS."""
    import struct

    import numpy as np

    rng = np.random.default_rng(seed)
    raw, stamps = [], []
    for _ in range(n):
        fd = rng.random() < 0.1
        cid = int(rng.integers(0, 1 << 32))
        length = int(rng.choice([0, 1, 5, 8, 12, 64])) if fd else int(rng.integers(0, 9))
        len8 = int(rng.integers(9, 16)) if (not fd and length == 8 and rng.random() < 0.3) else 0
        head = struct.pack("=IBB1xB", cid, length, int(rng.integers(0, 8)), len8)
        body = rng.integers(0, 256, size=64 if fd else 8, dtype=np.uint8).tobytes()
        raw.append(head + body)
        stamps.append(struct.pack("@ll", int(rng.integers(1_600_000_000, 1_900_000_000)),
                                  int(rng.integers(0, 1_000_000_000))))
    return raw, stamps


def test_raw_socketcan_receive_equals_python_cans_capture_message():
    import numpy as np
    from can.interfaces.socketcan import constants
    from can.interfaces.socketcan.socketcan import capture_message

    raw, stamps = _random_wire_frames(3000)

    class _Wire:
        def __init__(self):
            self.i = 0

        def recvmsg(self, *_a):
            k, self.i = self.i, self.i + 1
            return raw[k], [(socket.SOL_SOCKET, constants.SO_TIMESTAMPNS, stamps[k])], 0, ("vcan0",)

    w = _Wire()
    want = bus.messages_to_frames([capture_message(w) for _ in raw])
    got = bus.decode_can_frames(raw, stamps)
    for name in want.dtype.names:
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)


def test_raw_socketcan_send_packs_as_python_can():
    import numpy as np
    from can.interfaces.socketcan.socketcan import build_can_frame

    from hybridiag.can import frames as fr

    rng = np.random.default_rng(7)
    f = fr.empty(2000)
    f["ext"] = rng.integers(0, 2, len(f))
    f["id"] = np.where(f["ext"] == 1, rng.integers(0, 1 << 29, len(f)), rng.integers(0, 1 << 11, len(f)))
    f["flags"] = rng.choice([0, 0, 0, fr.FLAG_REMOTE, fr.FLAG_ERROR], len(f))
    f["dlc"] = rng.integers(0, 9, len(f))
    f["data"] = rng.integers(0, 256, (len(f), 8))
    want = b"".join(build_can_frame(m) for m in bus.frames_to_messages(f))
    assert bus.encode_can_frames(f) == want


def test_raw_socketcan_reader_drains_the_queue_in_one_batch_and_waits_otherwise():
    import numpy as np

    raw, stamps = _random_wire_frames(50)

    class _Sock:
        def __init__(self):
            self.q = list(zip(raw, stamps))
            self.flags = set()

        def recvmsg(self, size, anc, flags=0):
            self.flags.add(flags)
            if not self.q:
                raise BlockingIOError
            cf, ts = self.q.pop(0)
            return cf, [(socket.SOL_SOCKET, 35, ts)], 0, ("vcan0",)

    io = object.__new__(bus.SocketcanFrameIO)
    io.sock, io._anc = _Sock(), 32
    io._select = lambda r, w, x, t: (r if r[0].q else [], [], [])
    got = io.recv(0.02, max_n=30)
    assert len(got) == 30 and io.sock.flags == {socket.MSG_DONTWAIT}
    rest = io.recv(0.02)
    assert len(rest) == 20 and len(io.recv(0.02)) == 0
    np.testing.assert_array_equal(np.concatenate([got, rest]), bus.decode_can_frames(raw, stamps))
