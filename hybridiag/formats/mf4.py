"""ASAM MDF 4 bus logging (``.mf4``): CAN frames read by the block reader, written
through asammdf.

What loggers (Vector, CSS, Kvaser), asammdf and python-can's MF4Writer store: channel
groups flagged as bus events with a CAN source, one per frame kind (``CAN_DataFrame``,
``CAN_RemoteFrame``, ``CAN_ErrorFrame``), each a structure channel with ``.ID``,
``.IDE``, ``.DLC``/``.DataLength``, ``.DataBytes``, ``.BusChannel``... Groups are picked
and fields interpreted as python-can's MF4Reader does (times: the group's time channel
+ the header's start time; absent ``.IDE`` means extended, as python-can's Message
defaults). The records come from :mod:`.mf4_blocks` (the file's blocks read with numpy,
no asammdf) and become frames in C (hybridiag/_ext/hd_mf4.c, one pass per data block),
or field by field in :func:`_frames` for the layouts the C does not take; a file the
block reader does not take is read through asammdf instead, group by group as whole
arrays, with the reason in the read report, its fields made frames by :func:`_frames`.
Several groups are merged by time as python-can merges them. Needs the ``mdf`` extra
(``pip install hybridiag[mdf]``).
"""

from __future__ import annotations

import contextlib
import gc
import logging
import sys
from collections.abc import Iterator

import numpy as np

from hybridiag.can.frames import FLAG_ERROR, FLAG_FD, FLAG_REMOTE, FRAME_DTYPE, empty
from hybridiag.errors import InputError

from . import _cparse
from .mf4_blocks import KINDS, OTHER_GROUP, REQUIRED, BusGroup, Damaged, Mdf4, Unsupported
from .report import ReadReport

RECORDS = 500_000  # records per asammdf call of a single group (the memory bound)
CHUNK = 200_000    # frames per chunk of the block reader (registry.DEFAULT_CHUNK: no re-chunking)


def _asammdf():
    try:
        import asammdf
    except ImportError:
        raise InputError("reading or writing .mf4 needs asammdf: pip install 'hybridiag[mdf]'") from None
    return asammdf


def _groups(mdf) -> list[tuple[int, str]]:
    """(group index, frame kind) of the CAN bus-logging groups, as python-can picks them."""
    from asammdf import Source
    from asammdf.blocks.v4_constants import FLAG_CG_BUS_EVENT

    out = []
    for gi, group in enumerate(mdf.groups):
        cg = group.channel_group
        if not cg.flags & FLAG_CG_BUS_EVENT or cg.cycles_nr == 0:
            continue
        src = cg.acq_source
        if src is None or not src.source_type & Source.SOURCE_BUS or src.bus_type != Source.BUS_TYPE_CAN:
            continue
        names = [ch.name for ch in group.channels]
        for kind in KINDS:
            if kind in names:
                out.append((gi, kind))
                break
    return out


def _frames(cols: dict[str, np.ndarray], t: np.ndarray, kind: str, start: float,
            width: int | None = None, out: np.ndarray | None = None) -> np.ndarray:
    """One block of a group's records as frames (python-can's per-field rules): ``cols``
    holds the structure's fields by short name ("ID", "DataBytes", ...; absent = not in
    the file), ``t`` the group's time channel, ``width`` the bytes of DataBytes in the
    file when ``cols`` holds fewer; written into ``out`` (zeroed frames) when given."""
    n = len(t)
    out = empty(n) if out is None else out
    out["t"] = t.astype(np.float64) + start
    col = cols.get
    ide = col("IDE")
    out["ext"] = 1 if ide is None else (ide != 0)
    ch = col("BusChannel")
    if ch is not None:
        out["channel"] = ch if ch.dtype == np.uint8 else np.clip(ch.astype(np.int64), 0, 255)
    flags = np.zeros(n, dtype=np.uint8)
    edl = col("EDL")
    if edl is not None:
        flags |= (edl != 0).view(np.uint8) * np.uint8(FLAG_FD)
    ident = col("ID")
    if ident is not None:
        if ident.dtype == np.uint32:
            out["id"] = ident & np.uint32(0x1FFFFFFF)
        else:
            out["id"] = ident.astype(np.uint64) & 0x1FFFFFFF
    if kind == "CAN_RemoteFrame":
        out["dlc"] = np.minimum(col("DLC").astype(np.int64), 255)
        out["flags"] = flags | FLAG_REMOTE
        return out
    length, data = col("DataLength"), col("DataBytes")
    if kind == "CAN_ErrorFrame":
        flags |= FLAG_ERROR
        rtr = col("RTR")
        if rtr is not None:
            flags |= (rtr != 0).view(np.uint8) * np.uint8(FLAG_REMOTE)
        if length is None or data is None:
            out["flags"] = flags
            return out
    out["flags"] = flags
    data = np.asarray(data, dtype=np.uint8).reshape(n, -1)
    if length.dtype == np.uint8:  # the usual 8-bit DataLength: no wider copy
        dlc = np.minimum(length, np.uint8(min(width or data.shape[1], 255)))
    else:
        dlc = np.minimum(np.minimum(length.astype(np.int64), width or data.shape[1]), 255)
    out["dlc"] = dlc
    # the bytes past the length are zero, whatever the file holds there
    keep = np.minimum(dlc, 8)
    if data.shape[1] >= 8:  # all 8 bytes of a frame as one little-endian uint64
        words = np.ascontiguousarray(data[:, :8]).view("<u8")[:, 0]
        at = _DATA_AT
        out.view(np.uint8).reshape(n, -1)[:, at:at + 8].view("<u8")[:, 0] = words & _KEEP64[keep]
    else:
        k = data.shape[1]
        out["data"][:, :k] = np.where(np.arange(k)[None, :] < keep[:, None], data, 0)
    return out


# a mask of the first k bytes of 8, k = 0..8, as little-endian uint64 words
_KEEP64 = np.array([(1 << (8 * k)) - 1 for k in range(9)], dtype="<u8")
_DATA_AT = FRAME_DTYPE.fields["data"][1]  # byte offset of a frame's data


def _merge(parts: list[np.ndarray]) -> np.ndarray:
    """Several groups' frames in one time order, as python-can's heapq.merge orders them
    (earlier groups first among equal times)."""
    if all(np.all(p["t"][1:] >= p["t"][:-1]) for p in parts):
        allf = np.concatenate(parts)
        return allf[np.argsort(allf["t"], kind="stable")]
    import heapq  # a group out of time order: heapq's own interleaving, frame by frame

    allf = np.concatenate(parts)
    starts = np.cumsum([0] + [p.size for p in parts])
    keyed = [list(zip(p["t"].tolist(), range(starts[g], starts[g + 1]))) for g, p in enumerate(parts)]
    return allf[np.array([i for _, i in heapq.merge(*keyed, key=lambda x: x[0])], dtype=np.int64)]


# mf4_blocks' field names -> hd_mf4.h's
_C_FIELDS = {"ID": "id", "IDE": "ide", "DLC": "dlc", "DataLength": "length",
             "BusChannel": "channel", "EDL": "edl", "RTR": "rtr"}
USE_C = True  # False: every group by numpy (tests compare the two)


def _c_group(g: BusGroup, start: float):
    """The group as the C reader's ``ht_mf4_group`` (hybridiag/_ext/hd_mf4.h), or None
    when numpy reads it: no extension built, a float32 time (numpy's float32 arithmetic
    of the conversion), a DLC or DataLength wider than 4 bytes."""
    if not USE_C or _cparse.lib is None:
        return None
    time = None
    if g.time is not None:
        kind, size = g.time.dtype[1], int(g.time.dtype[2:])
        if kind == "f" and size != 8:
            return None
        time = (g.time.pos, size, kind)
    fields = {}
    for name, fld in g.fields.items():
        if name in ("DLC", "DataLength") and fld.size > 4:
            return None
        if name in _C_FIELDS:
            fields[_C_FIELDS[name]] = (fld.pos, fld.size)
    db = g.fields.get("DataBytes")
    lin = g.time_lin if g.time_lin is not None and g.time_lin != (1.0, 0.0) else None
    return _cparse.mf4_group(g.kind, fields, time, None if db is None else (db.pos, db.size),
                             g.rec_id_size, g.record_id, g.invalid, lin, float(start))


def read(path: str, report: ReadReport) -> Iterator[np.ndarray]:
    """The raw block reader (mf4_blocks); a file it does not take goes to asammdf, with
    the reason in ``report.note``; damaged blocks are one line, damaged data after the
    first frames stops the read (``report.error``) with what came before delivered."""
    report.format = "mf4"
    try:
        f = Mdf4(path)
    except Unsupported as e:
        report.note = f"read through asammdf ({e})"
        yield from _read_asammdf(path, report)
        return
    except Damaged as e:
        raise InputError(f"{path}: damaged MDF file ({e})") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror or e})") from None
    with f:
        if not f.groups:
            report.skip("MDF channel groups without CAN bus logging", f.n_groups)
            return
        def frames(g):
            """The group's frames in chunks of up to CHUNK, each block's frames written
            straight into its place (no re-chunking copy after): by C in one pass over
            the records where the extension takes the layout, else field by field."""
            conv = _c_group(g, f.start)
            width = g.fields["DataBytes"].size if "DataBytes" in g.fields else None
            new = (lambda n: np.empty(n, FRAME_DTYPE)) if conv is not None else empty
            buf, fill = new(CHUNK), 0
            try:
                if conv is not None:
                    for first, mat in f.blocks(g):
                        n = mat.shape[0]
                        if fill and fill + n > buf.size:
                            yield buf[:fill]
                            buf, fill = new(CHUNK), 0
                        out = buf[fill:fill + n] if n <= buf.size else new(n)
                        k = _cparse.mf4_frames(conv, mat, first, out)
                        if k < 0:
                            raise Damaged(OTHER_GROUP.format(g.kind))
                        if n > buf.size:
                            yield out[:k]
                        else:
                            fill += k
                else:
                    for _, cols in f.records(g):
                        t = cols.pop("t")
                        if fill and fill + t.size > buf.size:
                            yield buf[:fill]
                            buf, fill = empty(CHUNK), 0
                        if t.size > buf.size:
                            yield _frames(cols, t, g.kind, f.start, width)
                            continue
                        _frames(cols, t, g.kind, f.start, width, out=buf[fill:fill + t.size])
                        fill += t.size
            except Damaged:
                if fill:  # the frames before the damage are delivered
                    yield buf[:fill]
                raise
            if fill:
                yield buf[:fill]

        try:
            if len(f.groups) == 1:
                yield from frames(f.groups[0])
                return
            parts = [a for g in f.groups for a in frames(g)]
        except Damaged as e:
            report.error = f"damaged MDF data ({e})"
            return
        yield _merge(parts)


@contextlib.contextmanager
def _quiet():
    """asammdf logs a traceback when a damaged file fails its bus-logging pass, and its
    half-built MDF object prints another when collected: the caller's one-line error
    says it instead."""
    log = logging.getLogger("asammdf")
    level, hook = log.level, sys.unraisablehook
    log.setLevel(logging.CRITICAL + 1)
    sys.unraisablehook = lambda _: None
    try:
        yield
    finally:
        gc.collect()
        log.setLevel(level)
        sys.unraisablehook = hook


def _read_asammdf(path: str, report: ReadReport) -> Iterator[np.ndarray]:
    asammdf = _asammdf()
    with _quiet():
        try:
            mdf, why = asammdf.MDF(path), None
        except Exception as e:  # noqa: BLE001 - asammdf raises many kinds on a bad file
            mdf, why = None, f"{type(e).__name__}: {e}"  # (the traceback is freed here, so
            # the half-built object is collected under _quiet)
    if mdf is None:
        raise InputError(f"{path}: not a readable MDF file ({why})")
    try:
        if not hasattr(mdf, "groups") or int(str(mdf.version)[0]) < 4:
            raise InputError(f"{path}: MDF version {mdf.version}: bus logging needs MDF 4")
        start = mdf.header.start_time.timestamp()
        groups = _groups(mdf)
        if not groups:
            report.skip("MDF channel groups without CAN bus logging", len(mdf.groups))
            return
        if len(groups) == 1:
            gi, kind = groups[0]
            total = mdf.groups[gi].channel_group.cycles_nr
            for off in range(0, total, RECORDS):
                try:
                    sig = mdf.get(kind, gi, record_offset=off, record_count=RECORDS, raw=False)
                except Exception as e:  # noqa: BLE001 - a damaged data block: keep what came before
                    report.error = f"damaged data from record {off} on ({type(e).__name__}: {e})"
                    return
                yield _frames(*_signal_columns(sig, kind, path), kind, start)
            return
        # several groups: merged by time, earlier groups first among equal times (heapq)
        try:
            parts = [_frames(*_signal_columns(mdf.get(kind, gi, raw=False), kind, path), kind, start)
                     for gi, kind in groups]
        except InputError:
            raise
        except Exception as e:  # noqa: BLE001 - a damaged data block
            raise InputError(f"{path}: damaged MDF data ({type(e).__name__}: {e})") from None
        yield _merge(parts)
    finally:
        mdf.close()


def _signal_columns(sig, kind: str, path: str) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """An asammdf structure signal as (fields by short name, time channel)."""
    s = sig.samples
    pre = kind + "."
    cols = {name[len(pre):]: s[name] for name in (s.dtype.names or ()) if name.startswith(pre)}
    missing = [f for f in REQUIRED[kind] if f not in cols]
    if missing:
        raise InputError(f"{path}: {kind} group without {', '.join(kind + '.' + f for f in missing)}")
    return cols, sig.timestamps


def _dtypes():
    """python-can MF4Writer's record layouts (its STD/ERR/RTR dtypes), one per group."""
    from can.io import mf4

    return (("CAN_DataFrame", mf4.STD_DTYPE), ("CAN_ErrorFrame", mf4.ERR_DTYPE),
            ("CAN_RemoteFrame", mf4.RTR_DTYPE))


def _records(a: np.ndarray, kind: str, dtype: np.dtype) -> np.ndarray:
    """Frames as records of one group, field by field as python-can's MF4Writer fills them."""
    rec = np.zeros(a.size, dtype=dtype)
    rec[f"{kind}.BusChannel"] = a["channel"]
    rec[f"{kind}.ID"] = a["id"]
    rec[f"{kind}.IDE"] = a["ext"]
    if kind == "CAN_RemoteFrame":
        rec[f"{kind}.DLC"] = a["dlc"]
        return rec
    fd = (a["flags"] & FLAG_FD) != 0
    n = np.where(kind == "CAN_ErrorFrame", 0, np.minimum(a["dlc"], 8))
    rec[f"{kind}.DataLength"] = n
    rec[f"{kind}.DataBytes"][:, :8] = np.where(np.arange(8)[None, :] < n[:, None], a["data"], 0)
    rec[f"{kind}.DLC"] = n
    rec[f"{kind}.EDL"] = fd
    return rec


def write(chunks, path: str) -> int:
    """Frames to an MF4 with python-can MF4Writer's groups and records (CAN_DataFrame,
    CAN_ErrorFrame, CAN_RemoteFrame, all rx), written in bulk through asammdf. The header's
    start time is the first frame's whole second, so the stored relative times add back
    to the frame times exactly."""
    import datetime

    _asammdf()
    from asammdf import MDF, Signal
    from asammdf.blocks.v4_blocks import SourceInformation
    from asammdf.blocks.v4_constants import BUS_TYPE_CAN, SOURCE_BUS

    mdf = MDF(version="4.10")
    src = SourceInformation(source_type=SOURCE_BUS, bus_type=BUS_TYPE_CAN)
    groups = _dtypes()
    start = None
    total = 0
    try:
        for a in chunks:
            if a.size == 0:
                continue
            if start is None:
                start = float(np.floor(a["t"][0]))
                mdf.header.start_time = datetime.datetime.fromtimestamp(start, datetime.timezone.utc)
                for kind, dtype in groups:
                    mdf.append(Signal(name=kind, samples=np.array([], dtype=dtype),
                                      timestamps=np.array([], dtype="<f8"), source=src))
            err = (a["flags"] & FLAG_ERROR) != 0
            rtr = ((a["flags"] & FLAG_REMOTE) != 0) & ~err
            for gi, ((kind, dtype), rows) in enumerate(zip(groups, (~err & ~rtr, err, rtr))):
                part = a[rows]
                if part.size:
                    t = part["t"] - start
                    mdf.extend(gi, [(t, None), (_records(part, kind, dtype), None)])
            total += a.size
        if start is None:
            raise InputError(f"{path}: no frames to write")
        mdf.save(path, compression=2, overwrite=True)
    finally:
        mdf.close()
    return total
