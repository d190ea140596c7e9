"""python-can CSV logs (``.csv``): ``timestamp,arbitration_id,extended,remote,error,dlc,data``.

Told apart from a table of signals by that header line. Fields are split with numpy on
the commas; timestamps (written with ``repr``) are parsed exactly, data is base64 and
decoded with a lookup table, four characters to three bytes.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from hybridiag.can.frames import FLAG_ERROR, FLAG_REMOTE, empty
from hybridiag.errors import InputError

from . import _textscan as ts
from .report import ReadReport

HEADER = b"timestamp,arbitration_id,extended,remote,error,dlc,data"

_B64 = np.full(256, 255, dtype=np.uint8)
for _i, _c in enumerate(b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/"):
    _B64[_c] = _i
_PAD = ord("=")


def is_can_csv(path: str) -> bool:
    """True when the file starts with python-can's CSV header."""
    with ts.open_binary(path) as f:
        first = f.readline(200)
    return first.strip() == HEADER


def read(path: str, report: ReadReport) -> Iterator[np.ndarray]:
    report.format = "python-can csv"
    if not is_can_csv(path):
        raise InputError(
            f"{path}: not a python-can CSV log (its first line is not '{HEADER.decode()}')"
        )
    with ts.open_binary(path) as f:
        for buf, lines_before in ts.blocks(f):
            yield _block(buf, lines_before, report)


def _b64(buf, s, e):
    n = e - s
    out = np.zeros((n.size, 8), dtype=np.uint8)
    nbytes = np.zeros(n.size, dtype=np.int64)
    ok = (n >= 0) & (n % 4 == 0) & (n <= 12)
    for length, rows in ts._length_groups(np.where(ok, n, 0)):
        if length == 0:
            continue
        c = ts.gather(buf, s[rows], length)
        pad = c == _PAD
        v = _B64[c]
        npad = pad.sum(axis=1)
        # padding only at the end, at most two; every other char in the alphabet
        good = ((v != 255) | pad).all(axis=1) & (npad <= 2)
        good &= ~pad[:, : length - 2].any(axis=1) & ~(pad[:, -2] & ~pad[:, -1])
        v = np.where(pad, 0, v).astype(np.uint32)
        q = v.reshape(v.shape[0], -1, 4)
        word = (q[:, :, 0] << 18) | (q[:, :, 1] << 12) | (q[:, :, 2] << 6) | q[:, :, 3]
        b = np.stack(((word >> 16) & 255, (word >> 8) & 255, word & 255), axis=2)
        b = b.reshape(b.shape[0], -1).astype(np.uint8)
        nb = length // 4 * 3 - npad
        good &= nb <= 8
        k = min(8, b.shape[1])
        keep = np.arange(k)[None, :] < nb[:, None]
        out[rows, :k] = np.where(keep, b[:, :k], 0)
        nbytes[rows] = np.where(good, nb, 0)
        ok[rows] &= good
    return out, nbytes, ok


def _block(buf, lines_before, report) -> np.ndarray:
    ls, le = ts.lines(buf)
    s, e, count = ts.tokens(buf, ls, 7, sep=ord(","))
    header = ts.token_equals(buf, ls, le - (buf[np.maximum(le - 1, 0)] == 13), HEADER)
    blank = le - ls <= 1
    t, t_ok = ts.parse_float(buf, s[:, 0], e[:, 0])
    has0x = ts.token_equals(buf, s[:, 1], s[:, 1] + 2, b"0x")
    raw_id, id_ok = ts.parse_hex(buf, s[:, 1] + 2 * has0x, e[:, 1], 8)
    flags = []
    for col in (2, 3, 4):
        one = ts.token_equals(buf, s[:, col], e[:, col], b"1")
        zero = ts.token_equals(buf, s[:, col], e[:, col], b"0")
        flags.append((one, one | zero))
    dlc, dlc_ok = ts.parse_decimal(buf, s[:, 5], e[:, 5])
    dlc_ok &= (dlc <= 64) & (dlc == np.floor(dlc))
    data, nbytes, d_ok = _b64(buf, s[:, 6], e[:, 6])
    good = (count == 7) & t_ok & id_ok & dlc_ok & d_ok
    for _, valid in flags:
        good &= valid
    rows = np.flatnonzero(good)
    out = empty(rows.size)
    out["t"] = t[rows]
    out["id"] = raw_id[rows].astype(np.uint32)
    out["ext"] = flags[0][0][rows]
    out["flags"] = np.where(flags[1][0][rows], FLAG_REMOTE, 0) | np.where(
        flags[2][0][rows], FLAG_ERROR, 0
    )
    out["dlc"] = dlc[rows].astype(np.uint8)
    out["data"] = data[rows]
    bad = np.flatnonzero(~good & ~header & ~blank)
    for r in bad[:5]:
        text = ts.line_text(buf, int(ls[r]), int(le[r]))
        report.skip("unreadable lines", 1, f"line {lines_before + int(r) + 1}: {text[:60]!r}")
    report.skip("unreadable lines", bad.size - min(bad.size, 5))
    return out
