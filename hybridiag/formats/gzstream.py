"""A gzip reader that keeps the intact part of a damaged file and says where it breaks.

Python's ``gzip`` raises ``EOFError`` on a truncated file and ``BadGzipFile`` / a CRC
error on a corrupted one, and what a ``read`` had decompressed in that call is lost.
Here the compressed bytes go to zlib in small pieces; when a piece fails, it is fed
again from a copy of the decompressor taken before it, in smaller steps, so every byte
that decompresses before the damage is delivered (each byte is fed at most three
times: linear in the file size). Reading then ends, and :attr:`GzipStream.damage`
names the compressed offset where it broke. Members one after another (``cat a.gz
b.gz``) are read as one stream, as gzip does; zero padding after the last is ignored.
"""

from __future__ import annotations

import zlib
from typing import BinaryIO

PIECE = 64 << 10   # compressed bytes per zlib call
STEP = 256         # finer steps when a piece fails


class GzipStream:
    """Read-only binary stream over a gzip file object (``read``, ``readline``, ``tell``)."""

    def __init__(self, raw: BinaryIO) -> None:
        self._raw = raw
        self._d = zlib.decompressobj(31)
        self._open = False       # a member begun and not finished
        self._in = 0             # compressed bytes consumed
        self._pos = 0            # decompressed bytes delivered
        self._buf = bytearray()
        self._eof = False
        self.damage: str | None = None

    def __enter__(self) -> GzipStream:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._raw.close()

    def tell(self) -> int:
        return self._pos

    def _fail(self, what: str) -> None:
        self.damage = (f"{what} at compressed byte {self._in} "
                       f"(after {self._pos + len(self._buf)} bytes of data)")
        self._eof = True

    def _member_end(self, rest: bytes) -> bytes:
        """After a member's end: the bytes of the next one (b'' at the end or zero padding)."""
        self._d = zlib.decompressobj(31)
        self._open = False
        if rest.strip(b"\0"):
            return rest
        self._in += len(rest)
        return b""

    def _feed(self, piece: bytes) -> None:
        while piece and not self._eof:
            backup = self._d.copy()
            self._open = True
            try:
                out = self._d.decompress(piece)
            except zlib.error:
                self._d = backup
                self._salvage(piece)
                return
            self._buf += out
            if not self._d.eof:
                self._in += len(piece)
                return
            rest = self._d.unused_data
            self._in += len(piece) - len(rest)
            piece = self._member_end(rest)

    def _salvage(self, piece: bytes) -> None:
        """Feed a failing piece again in small steps: keep what precedes the damage."""
        for i in range(0, len(piece), STEP):
            step = piece[i : i + STEP]
            try:
                out = self._d.decompress(step)
            except zlib.error as e:
                reason = "CRC check failed" if "check" in str(e) else f"corrupted data ({e})"
                self._fail(f"gzip stream damaged: {reason}")
                return
            self._buf += out
            if self._d.eof:
                unused = self._d.unused_data
                self._in += len(step) - len(unused)
                rest = self._member_end(unused + piece[i + STEP :])
                if rest:
                    self._feed(rest)
                return
            self._in += len(step)
        # the whole piece went through in small steps: the damage is further on
        return

    def _fill(self, want: int) -> None:
        while len(self._buf) < want and not self._eof:
            piece = self._raw.read(PIECE)
            if not piece:
                self._eof = True
                if self._open:
                    self._fail("gzip file truncated")
                return
            self._feed(piece)

    def read(self, n: int = -1) -> bytes:
        if n is None or n < 0:
            while not self._eof:
                self._fill(len(self._buf) + (8 << 20))
            n = len(self._buf)
        else:
            self._fill(n)
        out = bytes(self._buf[:n])
        del self._buf[:n]
        self._pos += len(out)
        return out

    def readline(self, limit: int = -1) -> bytes:
        while True:
            i = self._buf.find(b"\n")
            if i >= 0 or self._eof or (0 <= limit <= len(self._buf)):
                break
            self._fill(len(self._buf) + PIECE)
        end = i + 1 if i >= 0 else len(self._buf)
        if 0 <= limit < end:
            end = limit
        return self.read(end)
