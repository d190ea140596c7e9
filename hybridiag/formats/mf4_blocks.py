"""ASAM MDF 4 bus logging read straight from the file's blocks (struct, zlib, numpy).

Only what CAN bus logging needs is parsed (ASAM MDF 4.1/4.2 block layout: a 24-byte
header ``##XX``, reserved, length, link count; then the links; then the data): the ID
block, HD (start time), the DG/CG/CN chains with their TX names, SI (bus type) and CC
(conversion) blocks, and the record data in DT blocks, DL lists, HL headers and DZ
blocks (deflate, plain or transposed). Groups are picked and fields read as python-can's
MF4Reader reads them through asammdf (``mf4.py`` says which); each needed field comes
out of the records as one numpy array per data block, no Python object per frame.

Whatever this reader does not take for certain raises :class:`Unsupported` with a
one-line reason before any frame is read, and ``mf4.py`` reads the file through asammdf
instead: unfinalized files, unsorted data groups with records of several sizes,
bit-packed structures, VLSD data bytes, conversions other than linear on the time,
compression other than deflate, column-oriented (DV/DI) data, remote masters.
"""

from __future__ import annotations

import mmap
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import datetime, timedelta, timezone

import numpy as np

KINDS = ("CAN_DataFrame", "CAN_RemoteFrame", "CAN_ErrorFrame")
# the fields python-can's MF4Reader cannot do without, per group kind
REQUIRED = {"CAN_DataFrame": ("ID", "DataLength", "DataBytes"), "CAN_RemoteFrame": ("ID", "DLC"),
            "CAN_ErrorFrame": ()}
# the structure fields a frame needs (mf4._frames); the others (Dir, BRS, ESI) are not read
FIELDS = ("ID", "IDE", "DLC", "DataLength", "DataBytes", "BusChannel", "EDL", "RTR")
DATA_BYTES_KEPT = 8   # bytes of DataBytes a frame keeps (FRAME_DTYPE's data)
MAX_CHAIN = 1 << 20   # blocks in one linked chain before it is called a loop
OTHER_GROUP = "{}: records of another group in a sorted data group"

try:  # libdeflate (the deflate package, which asammdf requires): 3x zlib's inflate speed
    import deflate

    def _inflate(data: bytes, size: int) -> bytes:
        return deflate.zlib_decompress(data, max(size, 1))

    _INFLATE_ERRORS: tuple[type[Exception], ...] = (deflate.DeflateError, zlib.error)
except ImportError:  # pragma: no cover - asammdf brings it
    def _inflate(data: bytes, size: int) -> bytes:
        return zlib.decompress(data, bufsize=max(size, 1))

    _INFLATE_ERRORS = (zlib.error,)

_HEAD = struct.Struct("<4s4xQQ")
_CN = struct.Struct("<BBBBIIIIBBH")
_CG = struct.Struct("<QQHH4xII")
_DZ = struct.Struct("<2sBxIQQ")
_HD = struct.Struct("<QhhBBB")

# MDF 4 constants (ASAM MDF 4.1 tables: cg_flags, cn_type, cn_data_type, si_type, ...)
CG_VLSD, CG_BUS_EVENT, CG_REMOTE_MASTER = 1, 2, 8
CN_VALUE, CN_MASTER, CN_VIRTUAL_MASTER = 0, 2, 3
CN_ALL_INVALID, CN_INVALIDATION_PRESENT = 1, 2  # cn_flags
DT_UINT_LE, DT_SINT_LE, DT_REAL_LE, DT_BYTES = 0, 2, 4, 10
SOURCE_BUS, BUS_CAN = 2, 2
CC_NONE, CC_LINEAR = 0, 1
HD_LOCAL_TIME = 1
DZ_DEFLATE, DZ_TRANSPOSED = 0, 1


class Unsupported(Exception):
    """A file, or a part of it, this reader does not take (asammdf reads it instead)."""


class Damaged(Exception):
    """The blocks contradict themselves (a bad link, length or compressed stream)."""


@dataclass(frozen=True)
class Field:
    """One byte-aligned field of a record: where (from the record's first byte, record
    id included) and how many bytes, and the numpy type it is read as."""

    pos: int
    size: int
    dtype: str  # '<u4', '<f8', ... or 'bytes' (a byte array of ``size``)


@dataclass
class BusGroup:
    """A CAN bus-logging channel group as python-can picks it."""

    kind: str
    cycles: int
    stride: int            # bytes per record: record id + data bytes + invalidation bytes
    rec_id_size: int
    record_id: int
    data: int              # link of the data group's first data block
    time: Field | None     # the master channel; None = a virtual master or none
    time_lin: tuple[float, float] | None  # (a, b) of a linear conversion of the time
    fields: dict[str, Field]
    invalid: tuple[int, int] | None = None  # (byte, bit mask) of the structure's invalidation bit


class Mdf4:
    """An open MF4 file: its bus-logging groups and their records, as numpy columns."""

    def __init__(self, path: str) -> None:
        self.path = path
        self._f = open(path, "rb")
        try:
            self._m = mmap.mmap(self._f.fileno(), 0, access=mmap.ACCESS_READ)
        except (ValueError, OSError) as e:
            self._f.close()
            raise Damaged(f"cannot map the file ({e})") from None
        self.size = len(self._m)
        try:
            self._parse()
        except Exception:
            self.close()
            raise

    def close(self) -> None:
        if getattr(self, "_m", None) is not None:
            self._m.close()
            self._m = None
        self._f.close()

    def __enter__(self) -> Mdf4:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- blocks -----------------------------------------------------------------------

    def _block(self, addr: int, ids: tuple[bytes, ...]) -> tuple[bytes, tuple[int, ...], int, int]:
        """(id, links, first data byte, end) of the block at ``addr``, checked."""
        if addr < 64 or addr + 24 > self.size:
            raise Damaged(f"link to {addr:#x} outside the file ({self.size} bytes)")
        bid, length, nlinks = _HEAD.unpack_from(self._m, addr)
        if bid not in ids:
            raise Damaged(f"block at {addr:#x} is {bid!r}, expected {' or '.join(map(repr, ids))}")
        data = addr + 24 + 8 * nlinks
        if nlinks > (1 << 24) or data > addr + length or addr + length > self.size:
            raise Damaged(f"{bid.decode('latin-1')} block at {addr:#x} has a bad length {length} "
                          f"or link count {nlinks}")
        links = struct.unpack_from(f"<{nlinks}Q", self._m, addr + 24)
        return bid, links, data, addr + length

    def _text(self, addr: int) -> str:
        if addr == 0:
            return ""
        _, _, data, end = self._block(addr, (b"##TX", b"##MD"))
        raw = bytes(self._m[data:end])
        return raw.split(b"\0", 1)[0].decode("utf-8", errors="replace")

    def _chain(self, addr: int, ids: tuple[bytes, ...]) -> Iterator[tuple[int, tuple[int, ...], int, int]]:
        """The blocks of a linked chain (next link first), with a guard against loops."""
        seen = set()
        while addr:
            if addr in seen or len(seen) > MAX_CHAIN:
                raise Damaged(f"block chain loops at {addr:#x}")
            seen.add(addr)
            _, links, data, end = self._block(addr, ids)
            yield addr, links, data, end
            addr = links[0] if links else 0

    # --- structure --------------------------------------------------------------------

    def _parse(self) -> None:
        m = self._m
        if self.size < 64 + 24:
            raise Damaged("shorter than an MDF header")
        ident = bytes(m[0:8])
        if ident == b"UnFinMF ":
            raise Unsupported("unfinalized MDF file")
        if ident != b"MDF     ":
            raise Damaged("no MDF identification block")
        version = struct.unpack_from("<H", m, 28)[0]
        if version < 400:
            raise Unsupported(f"MDF version {version}")
        if struct.unpack_from("<HH", m, 60) != (0, 0):
            raise Unsupported("unfinalized MDF file")
        _, links, data, end = self._block(64, (b"##HD",))
        if data + _HD.size > end:
            raise Damaged("HD block too short")
        self.start = _start_time(*_HD.unpack_from(m, data)[:4])
        self.groups: list[BusGroup] = []
        self.n_groups = 0
        for _, dgl, dgd, dge in self._chain(links[0], (b"##DG",)):
            if len(dgl) < 3 or dgd + 1 > dge:
                raise Damaged("DG block too short")
            rec_id_size = m[dgd]
            if rec_id_size not in (0, 1, 2, 4, 8):
                raise Damaged(f"record id size {rec_id_size}")
            cgs = []
            for _, cgl, cgd, cge in self._chain(dgl[1], (b"##CG",)):
                if len(cgl) < 6 or cgd + _CG.size > cge:
                    raise Damaged("CG block too short")
                cgs.append((cgl, _CG.unpack_from(m, cgd)))
            self._data_group(rec_id_size, dgl[2], cgs)
        for g in self.groups:
            self._check_data(g)

    def _data_group(self, rec_id_size: int, data: int, cgs) -> None:
        for cgl, (record_id, cycles, flags, _, nbytes, inval) in cgs:
            if flags & CG_VLSD:
                continue
            self.n_groups += 1
            # python-can: a bus event, with records, from a CAN bus source
            if not flags & CG_BUS_EVENT or cycles == 0 or cgl[3] == 0:
                continue
            _, sil, sid, sie = self._block(cgl[3], (b"##SI",))
            if sid + 2 > sie:
                raise Damaged("SI block too short")
            if not self._m[sid] & SOURCE_BUS or self._m[sid + 1] != BUS_CAN:
                continue
            channels = list(self._channels(cgl[1], 0))
            names = {c[0] for c in channels}
            kind = next((k for k in KINDS if k in names), None)
            if kind is None:
                continue
            # from here on the group is one python-can reads: take it whole or not at all
            if flags & CG_REMOTE_MASTER:
                raise Unsupported("remote master channel group")
            if len(cgs) > 1:
                raise Unsupported("unsorted data group (records of several channel groups)")
            self.groups.append(self._bus_group(kind, channels, rec_id_size, record_id, cycles,
                                               nbytes, inval, data))

    def _channels(self, addr: int, depth: int) -> Iterator[tuple]:
        """(name, depth, links, params) of every channel of a group, compositions included."""
        if depth > 8:
            raise Damaged("channel compositions nested too deep")
        m = self._m
        for _, links, data, end in self._chain(addr, (b"##CN",)):
            if len(links) < 8 or data + _CN.size > end:
                raise Damaged("CN block too short")
            p = _CN.unpack_from(m, data)
            yield self._text(links[2]), depth, links, p
            comp = links[1]
            if comp and bytes(m[comp:comp + 4]) == b"##CN":
                yield from self._channels(comp, depth + 1)

    def _bus_group(self, kind, channels, rec_id_size, record_id, cycles, nbytes, inval,
                   data) -> BusGroup:
        top = [c for c in channels if c[1] == 0]
        masters = [c for c in top if c[3][0] in (CN_MASTER, CN_VIRTUAL_MASTER)]
        if len(masters) > 1:
            raise Unsupported("several master channels in one group")
        time, lin = None, None
        if masters:
            _, _, links, p = masters[0]
            lin = self._linear(links[4], "time channel")
            if p[0] == CN_MASTER:
                time = self._field(p, rec_id_size, nbytes, "time channel", time_ok=True)
                if time.dtype == "bytes":
                    raise Unsupported("a byte-array time channel")
        parent = [c for c in top if c[0] == kind]
        if len(parent) != 1 or not parent[0][2][1]:
            raise Unsupported(f"{kind} is not one structure channel")
        pl, pp = parent[0][2], parent[0][3]
        if pl[4] and self._linear(pl[4], kind) not in (None, (1.0, 0.0)):
            raise Unsupported(f"conversion on {kind}")
        invalid = None
        if pp[6] & (CN_ALL_INVALID | CN_INVALIDATION_PRESENT):
            # asammdf (so python-can) drops the records whose structure is marked invalid
            if pp[7] // 8 >= inval:
                raise Damaged(f"{kind}'s invalidation bit {pp[7]} lies past the record")
            invalid = (rec_id_size + nbytes + pp[7] // 8, 1 << (pp[7] % 8))
        comps = list(self._chain_params(pl[1]))
        names = [n for n, _, _ in comps]
        if len(set(names)) != len(names):
            raise Unsupported(f"{kind} has two fields of one name")
        # asammdf lays a structure out field after field in byte order: byte-aligned
        # fields that do not overlap are read where the file says they are
        end = pp[4]
        for name, links, p in sorted(comps, key=lambda c: c[2][4]):
            if (p[0] != CN_VALUE or links[1] or p[3] != 0 or p[5] % 8
                    or p[5] // 8 not in _SIZES.get(p[2], _ANY if p[2] in _TEXT else ())):
                raise Unsupported(f"{kind} has bit-packed or variable-length fields ({name})")
            if p[4] < end:
                raise Unsupported(f"{kind} has overlapping fields ({name})")
            end = p[4] + p[5] // 8
        if end > pp[4] + (pp[5] + 7) // 8:
            raise Damaged(f"{kind}'s fields run past the structure")
        # asammdf reads a structure whose fields fill it whole as one record view (only the
        # structure's invalidation bit counts); any other field by field, each with its own
        if end - pp[4] != pp[5] / 8 and any(p[6] & (CN_ALL_INVALID | CN_INVALIDATION_PRESENT)
                                             for _, _, p in comps):
            raise Unsupported(f"invalidation bits on the fields of {kind}")
        fields = {}
        for name, links, p in comps:
            short = name[len(kind) + 1:] if name.startswith(kind + ".") else None
            if short not in FIELDS:
                continue
            if links[4] and self._linear(links[4], name) not in (None, (1.0, 0.0)):
                raise Unsupported(f"conversion on {name}")
            fields[short] = self._field(p, rec_id_size, nbytes, name)
            if (fields[short].dtype == "bytes") != (short == "DataBytes"):
                raise Unsupported(f"{name}: data type {p[2]}")
        missing = [f for f in REQUIRED[kind] if f not in fields]
        if missing:
            raise Damaged(f"{kind} group without {', '.join(kind + '.' + f for f in missing)}")
        return BusGroup(kind=kind, cycles=cycles, stride=rec_id_size + nbytes + inval,
                        rec_id_size=rec_id_size, record_id=record_id, data=data, time=time,
                        time_lin=lin, fields=fields, invalid=invalid)

    def _chain_params(self, addr: int) -> Iterator[tuple[str, tuple[int, ...], tuple]]:
        m = self._m
        for _, links, data, end in self._chain(addr, (b"##CN",)):
            if len(links) < 8 or data + _CN.size > end:
                raise Damaged("CN block too short")
            yield self._text(links[2]), links, _CN.unpack_from(m, data)

    def _field(self, p, rec_id_size: int, nbytes: int, name: str, time_ok: bool = False) -> Field:
        cn_type, _, dtype, bit_off, byte_off, bits = p[:6]
        size = bits // 8
        if bit_off or bits % 8 or size not in _SIZES.get(dtype, ()):
            raise Unsupported(f"{name}: data type {dtype} of {bits} bits at bit {bit_off}")
        if dtype == DT_REAL_LE and not time_ok:
            raise Unsupported(f"{name}: floating-point field")
        if dtype == DT_SINT_LE and not time_ok:
            raise Unsupported(f"{name}: signed field")
        if byte_off + size > nbytes:
            raise Damaged(f"{name} lies past the record ({byte_off}+{size} > {nbytes} bytes)")
        kind = {DT_UINT_LE: "u", DT_SINT_LE: "i", DT_REAL_LE: "f", DT_BYTES: None}[dtype]
        return Field(rec_id_size + byte_off, size, "bytes" if kind is None else f"<{kind}{size}")

    def _linear(self, addr: int, name: str) -> tuple[float, float] | None:
        """(a, b) of a linear conversion, None for none; Unsupported for any other."""
        if addr == 0:
            return None
        _, _, data, end = self._block(addr, (b"##CC",))
        if data + 8 > end:
            raise Damaged("CC block too short")
        cc_type, _, _, _, nval = struct.unpack_from("<BBHHH", self._m, data)
        if cc_type == CC_NONE:
            return None
        if cc_type != CC_LINEAR or nval < 2 or data + 24 + 16 > end:
            raise Unsupported(f"conversion type {cc_type} on the {name}")
        b, a = struct.unpack_from("<dd", self._m, data + 24)
        return float(a), float(b)

    # --- records ----------------------------------------------------------------------

    def _data_blocks(self, addr: int) -> Iterator[tuple[int, int, int]]:
        """(address, first data byte, end) of the DT/DZ blocks holding a group's records."""
        if addr == 0:
            return
        bid = bytes(self._m[addr:addr + 4]) if addr + 4 <= self.size else b""
        if bid == b"##HL":
            _, links, data, end = self._block(addr, (b"##HL",))
            if not links:
                raise Damaged("HL block without a list")
            addr = links[0]
            bid = b"##DL"
        if bid == b"##DL":
            for _, links, _, _ in self._chain(addr, (b"##DL",)):
                for a in links[1:]:
                    yield from self._leaf(a)
            return
        yield from self._leaf(addr)

    def _leaf(self, addr: int) -> Iterator[tuple[int, int, int]]:
        if addr == 0:
            return
        bid, _, data, end = self._block(addr, (b"##DT", b"##DZ", b"##DV", b"##DI", b"##LD",
                                               b"##SD", b"##RD"))
        if bid not in (b"##DT", b"##DZ"):
            raise Unsupported(f"{bid.decode('latin-1')} data blocks")
        yield addr, data, end

    def _check_data(self, g: BusGroup) -> None:
        """Every data block of a group is one this reader inflates: known before the first
        frame is delivered (fewer records than the group counts are found while reading)."""
        for addr, data, end in self._data_blocks(g.data):
            if self._m[addr + 3] == ord("T"):
                continue
            if data + _DZ.size > end:
                raise Damaged(f"DZ block at {addr:#x} too short")
            orig_type, zip_type, _, orig, zsize = _DZ.unpack_from(self._m, data)
            if orig_type != b"DT":
                raise Unsupported(f"compressed {orig_type!r} blocks")
            if zip_type not in (DZ_DEFLATE, DZ_TRANSPOSED):
                raise Unsupported(f"compression type {zip_type}")
            if data + _DZ.size + zsize > end:
                raise Damaged(f"DZ block at {addr:#x}: {zsize} compressed bytes past its end")

    def _payload(self, addr: int, data: int, end: int) -> tuple[np.ndarray, int]:
        """A data block's bytes as stored (uint8), and its transposition width (0: none)."""
        m = self._m
        if m[addr + 3] == ord("T"):  # a copy: no view may pin the map when it is closed
            return np.frombuffer(m[data:end], np.uint8), 0
        if data + _DZ.size > end:
            raise Damaged(f"DZ block at {addr:#x} too short")
        orig_type, zip_type, param, orig, zsize = _DZ.unpack_from(m, data)
        if orig_type != b"DT":
            raise Unsupported(f"compressed {orig_type!r} blocks")
        if zip_type not in (DZ_DEFLATE, DZ_TRANSPOSED):
            raise Unsupported(f"compression type {zip_type}")
        start = data + _DZ.size
        if start + zsize > end:
            raise Damaged(f"DZ block at {addr:#x}: {zsize} compressed bytes past its end")
        try:
            raw = _inflate(m[start:start + zsize], orig)
        except _INFLATE_ERRORS as e:
            raise Damaged(f"DZ block at {addr:#x}: {e or 'bad deflate stream'}") from None
        if len(raw) != orig:
            raise Damaged(f"DZ block at {addr:#x}: {len(raw)} bytes, its header says {orig}")
        return np.frombuffer(raw, np.uint8), (param if zip_type == DZ_TRANSPOSED else 0)

    def _matrices(self, g: BusGroup) -> Iterator[np.ndarray]:
        """The whole records of a group's data blocks, records x bytes, one per block (a
        transposed block that holds whole records is a view, not a copy)."""
        stride = g.stride
        carry = np.empty(0, np.uint8)
        for addr, data, end in self._data_blocks(g.data):
            buf, cols = self._payload(addr, data, end)
            if cols == stride and carry.size == 0 and buf.size % stride == 0:
                yield buf.reshape(stride, buf.size // stride).T  # byte j of each record: row j
                continue
            if cols:
                buf = _untranspose(buf, cols)
            if carry.size:
                buf = np.concatenate([carry, buf])
            n = buf.size // stride
            carry = buf[n * stride:]
            yield buf[:n * stride].reshape(n, stride)

    def blocks(self, g: BusGroup) -> Iterator[tuple[int, np.ndarray]]:
        """(index of the first record, records x bytes) per data block, ``g.cycles``
        records in all (record ids not checked: :meth:`records` and the C reader check
        them); Damaged when the data ends before."""
        left, done = g.cycles, 0
        for mat in self._matrices(g):
            if left <= 0:
                break
            take = min(mat.shape[0], left)
            if take == 0:
                continue
            yield done, mat[:take]
            done += take
            left -= take
        if left > 0:
            raise Damaged(f"{g.kind}: the data ends after {done} of {g.cycles} records")

    def records(self, g: BusGroup) -> Iterator[tuple[int, dict[str, np.ndarray]]]:
        """(index of the first record, {field: array}) per data block, ``g.cycles`` records in
        all ("t" is the master channel as float64 before the header's start time)."""
        for done, mat in self.blocks(g):
            if g.rec_id_size:
                ids = _take(mat, Field(0, g.rec_id_size, f"<u{g.rec_id_size}"))
                if np.any(ids != g.record_id):
                    raise Damaged(OTHER_GROUP.format(g.kind))
            cols = self._columns(g, mat, done)
            if g.invalid is not None:
                keep = (mat[:, g.invalid[0]] & g.invalid[1]) == 0
                if not keep.all():
                    cols = {k: v[keep] for k, v in cols.items()}
            yield done, cols

    def _columns(self, g: BusGroup, mat: np.ndarray, first: int) -> dict[str, np.ndarray]:
        n = mat.shape[0]
        out = {name: _take(mat, f) for name, f in g.fields.items()}
        if g.time is not None:
            t = _take(mat, g.time)
        else:
            t = np.arange(first, first + n, dtype=np.float64)
        if g.time_lin is not None and g.time_lin != (1.0, 0.0):
            a, b = g.time_lin
            t = t * a  # as asammdf converts: value * a, then + b when b is not 0
            if b:
                t += b
        out["t"] = t.astype(np.float64, copy=False)
        return out


class _AnySize(tuple):
    def __contains__(self, n) -> bool:  # a byte array or string of any whole number of bytes
        return isinstance(n, int) and n > 0


_ANY = _AnySize()
_SIZES = {DT_UINT_LE: (1, 2, 4, 8), DT_SINT_LE: (1, 2, 4, 8), DT_REAL_LE: (4, 8), DT_BYTES: _ANY}
_TEXT = (6, 7, 8, 9)  # strings: fields a frame does not read (a Dir stored as "Rx"/"Tx")


def _take(mat: np.ndarray, f: Field) -> np.ndarray:
    """One field of every record of ``mat`` (records x bytes, any strides) as an array."""
    if f.dtype == "bytes":
        return np.array(mat[:, f.pos:f.pos + min(f.size, DATA_BYTES_KEPT)], order="C")
    raw = np.array(mat[:, f.pos:f.pos + f.size], order="C")
    return raw.view(f.dtype).reshape(-1)


def _untranspose(buf: np.ndarray, cols: int) -> np.ndarray:
    """A transposed DZ block's bytes back in record order: the first lines*cols bytes were
    stored column by column, the rest as they were."""
    lines = buf.size // cols
    head = buf[:lines * cols].reshape(cols, lines).T.reshape(-1)
    return np.concatenate([head, buf[lines * cols:]])


def _start_time(abs_ns: int, tz_min: int, dst_min: int, flags: int) -> float:
    """The header's start time in seconds, as python-can takes it from asammdf: a datetime
    (microseconds) from the nanoseconds and offsets, then ``.timestamp()`` (a local-time
    header is read as local time of this machine)."""
    ts = abs_ns / 10**9
    try:
        if flags & HD_LOCAL_TIME:
            dt = datetime.fromtimestamp(ts, timezone.utc).replace(tzinfo=None)
        else:
            dt = datetime.fromtimestamp(ts, timezone(timedelta(minutes=tz_min + dst_min)))
        return dt.timestamp()
    except (OverflowError, OSError, ValueError) as e:
        raise Unsupported(f"header start time out of range ({e})") from None
