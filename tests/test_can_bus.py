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
