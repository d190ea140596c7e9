"""Passes of the pipeline over a chunk done in one C loop each (hybridiag/_ext/hd_replay.c,
host code apart from the ECU core), numpy where the extension is not built or the
layout is not the one the loop takes: the same results either way.

- :func:`frame_scan`: a chunk's time range, its steps' range and its frames' flags,
  one pass over the frames where numpy made six (min, max, diff and its min and max,
  any of the flags);
- :func:`pack_inputs`: the core's ``hd_input`` records straight from the sampler's
  output (values and validity bits as the core wrote them), where numpy made the
  values NaN where not valid, then tested every one for NaN again, selected, cast and
  packed the bits in five passes (``Diagnoser._pack_block``);
- :func:`word_bits`: a test's validity or alarm bit of each sample as a row of bools,
  the same row as Arrow's bitmap, how many are set and the first set, from the core's
  words in one loop per test (numpy shifted, masked and cast a block of them, packed
  each row again for Arrow, and the summary counted and searched each row once more).
"""

from __future__ import annotations

import numpy as np

from hybridiag.can.frames import FRAME_DTYPE
from hybridiag.can.sampler import BLOCK
from hybridiag.signals import DIAG_INPUTS

try:
    from hybridiag.formats._hdtext import ffi, lib
except ImportError:  # pragma: no cover - a source tree without `make ext`
    ffi = lib = None


def frame_scan(frames: np.ndarray) -> tuple[float, float, float, float, int]:
    """(smallest t, largest t, smallest step, largest step, OR of the flags) of a
    non-empty chunk; steps are t[i] - t[i-1] (0, 0 for one frame); a range is NaN when
    a NaN is in it (numpy's min and max)."""
    if lib is not None and frames.dtype == FRAME_DTYPE and frames.flags.c_contiguous:
        res = ffi.new("double[4]")
        flags = lib.ht_frame_scan(ffi.cast("ht_frame *", ffi.from_buffer(frames)), frames.size, res)
        return res[0], res[1], res[2], res[3], int(flags)
    t = frames["t"]
    d = np.diff(t)
    d_lo, d_hi = (float(d.min()), float(d.max())) if d.size else (0.0, 0.0)
    f = frames["flags"]
    return float(t.min()), float(t.max()), d_lo, d_hi, int(np.bitwise_or.reduce(f)) if f.size else 0


def pack_inputs(diag, batch) -> np.ndarray:
    """The ``hd_input`` records of a sampler :class:`~hybridiag.can.sampler.Batch`
    for ``diag``'s core: those of ``diag._pack_block`` on the batch's columns."""
    names = batch.names
    m = len(DIAG_INPUTS)
    dt = diag._in_dtype
    value = batch.value
    dense = (lib is not None and diag._real == np.float32 and tuple(names[:m]) == DIAG_INPUTS
             and value.shape[1] >= m and m <= 32 and value.dtype == np.float64
             and value.strides[1] == 8 and value.strides[0] % 8 == 0
             and all(dt.fields[x][1] == 4 * i for i, x in enumerate(DIAG_INPUTS)))
    if not dense:
        return diag._pack_block(batch.columns()[BLOCK], names)
    n = len(batch)
    inp = np.empty(n, dtype=dt)
    if n:
        valid = np.ascontiguousarray(batch.valid, dtype=np.uint32)
        lib.ht_pack_inputs_f32(
            ffi.cast("double *", value.ctypes.data), n, value.strides[0] // 8,
            ffi.cast("uint32_t *", ffi.from_buffer(valid)), m,
            ffi.cast("uint8_t *", ffi.from_buffer(inp, require_writable=True)),
            dt.itemsize, dt.fields["valid"][1])
    return inp


def word_bits(words: np.ndarray, m: int):
    """(bools m x n, bitmaps m x ceil(n/8) in Arrow's bit order, count set per row,
    first set per row or -1) of bits 0..m-1 of the uint32 ``words``."""
    w = np.ascontiguousarray(words, dtype=np.uint32)
    n = w.size
    nb = (n + 7) // 8
    if lib is None or m > 32:
        bools = ((w[None, :] >> np.arange(m, dtype=np.uint32)[:, None]) & np.uint32(1)).astype(bool)
        bits = np.packbits(bools, axis=1, bitorder="little") if n else np.zeros((m, 0), np.uint8)
        ones = bools.sum(axis=1)
        first = np.where(ones > 0, bools.argmax(axis=1) if n else 0, -1)
        return bools, bits, ones, first
    bools = np.empty((m, n), dtype=bool)
    bits = np.empty((m, nb), dtype=np.uint8)
    ones = np.empty(m, dtype=np.int64)
    first = np.empty(m, dtype=np.int64)
    if m:
        lib.ht_word_bits(ffi.cast("uint32_t *", ffi.from_buffer(w)), n, m,
                         ffi.cast("uint8_t *", ffi.from_buffer(bools, require_writable=True)),
                         ffi.cast("uint8_t *", ffi.from_buffer(bits, require_writable=True)),
                         ffi.cast("int64_t *", ffi.from_buffer(ones, require_writable=True)),
                         ffi.cast("int64_t *", ffi.from_buffer(first, require_writable=True)))
    return bools, bits, ones, first
