"""DBC encode/decode of whole frame arrays (hybridiag.can.frames), vectorised with numpy.

The DBC (``dbc/hybridiag.dbc``, read with cantools) is the one source of layouts; this
module turns each message into shift/mask/scale tables once and then packs or unpacks
all frames of a message in a few numpy operations, never one cantools call per frame
(tests/test_can_codec.py checks every message against cantools' own decode).

J1939 semantics the codec applies (docs/can.md):
- a message is looked up by PGN (priority and source address ignored; for PDU1 PGNs the
  destination byte is ignored too);
- raw values above a signal's valid maximum (J1939 reserved, error 0xFE.., not
  available 0xFF..) decode to NaN; NaN encodes to "not available" (all ones); values
  outside the range saturate at its ends;
- proprietary messages carry ``<MSG>_cnt`` (4-bit counter) and ``<MSG>_crc`` (4-bit
  checksum, :func:`checksum`); a frame whose checksum fails is counted, not used.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pandas only where a table is made (encode, decode_table)
    import pandas as pd

from ..errors import InputError
from ..params import load as load_params
from ..systems import SYSTEMS
from . import frames as fr
from . import j1939

U64 = np.uint64
ALL_ONES = np.uint64(0xFFFF_FFFF_FFFF_FFFF)

# frame status codes (Decoded.status)
OK, UNKNOWN_ID, ERROR_FRAME, BAD_DLC, BAD_CRC = 0, 1, 2, 3, 4

TS = float(load_params()["timing"]["Ts"])
STAGGER = 0.3e-3  # s between the frames of one sample: one 8-byte 29-bit frame at 500 kbit/s


def dbc_path() -> Path:
    from hybridiag import dbc  # the package's folder (as importlib.resources.files gives it)

    return Path(dbc.__file__).parent / "hybridiag.dbc"


def pgn_of(frame_id) -> np.ndarray:
    """PGN of 29-bit ids, as an array."""
    return j1939.pgn_of(np.asarray(frame_id, dtype=np.uint32))


def checksum(payload: np.ndarray, pgn: int) -> np.ndarray:
    """4-bit checksum: sum of nibbles 0..14 of the payload and the PGN's bytes, mod 16."""
    u = np.ascontiguousarray(payload, dtype="<u8")
    b = u.view(np.uint8).reshape(-1, 8).astype(np.uint16)
    s = (b & 0xF).sum(axis=1) + (b[:, :7] >> 4).sum(axis=1)   # nibble 15 is the checksum
    s += (pgn & 0xFF) + ((pgn >> 8) & 0xFF) + ((pgn >> 16) & 0xFF)
    return (s & 0xF).astype(U64).reshape(np.shape(payload))


@dataclass(frozen=True)
class SignalLayout:
    name: str
    start: int
    length: int
    scale: float
    offset: float
    raw_max: int        # largest valid raw value; above it = NaN
    unit: str

    @property
    def mask(self) -> np.uint64:
        return ALL_ONES if self.length == 64 else U64((1 << self.length) - 1)

    @property
    def na_raw(self) -> int:
        return (1 << self.length) - 1

    @property
    def quantum(self) -> float:
        return self.scale


@dataclass(frozen=True)
class MessageLayout:
    index: int
    name: str
    frame_id: int
    pgn: int
    dlc: int
    sender: str
    signals: tuple[SignalLayout, ...]          # physical signals (no counter/checksum)
    counter: SignalLayout | None
    crc: SignalLayout | None
    cycle_s: float | None
    used_bits: int = 0

    def signal(self, name: str) -> SignalLayout:
        for s in self.signals:
            if s.name == name:
                return s
        raise KeyError(name)


@dataclass
class Decoded:
    """Result of :meth:`Codec.decode` on a frame array of length n."""

    status: np.ndarray                 # uint8 per frame: OK, UNKNOWN_ID, ...
    msg: np.ndarray                    # int16 per frame: message index, -1 if unknown
    pos: dict[int, np.ndarray] = field(default_factory=dict)      # msg -> frame positions (OK frames)
    values: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)
    counter: dict[int, np.ndarray] = field(default_factory=dict)
    invalid_values: dict[str, int] = field(default_factory=dict)  # NaN raw (NA/error) per signal

    def count(self, status: int) -> int:
        return int(np.count_nonzero(self.status == status))


def _load_dbc(path: Path):
    """The database of a DBC file, or one line saying why not (a UTF-8 byte-order mark,
    which editors on Windows write, is read through)."""
    if path.suffix.lower() != ".dbc":
        raise InputError(f"cannot load DBC {path}: the CAN matrix must be a .dbc file")
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except OSError as e:
        raise InputError(f"cannot load DBC {path}: {e.strerror}") from None
    except UnicodeDecodeError:
        try:
            text = path.read_bytes().decode("cp1252")  # cantools' own default for DBC
        except UnicodeDecodeError as e:
            raise InputError(f"cannot load DBC {path}: not text ({e.reason})") from None
    import cantools  # here, not at the top: it imports python-can, which imports asammdf

    try:
        return cantools.database.load_string(text, database_format="dbc", strict=True)
    except Exception as e:  # noqa: BLE001 - any parse error of a user's file is one line
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise InputError(f"cannot load DBC {path}: {first}") from None


def _check_signal(path: Path, m, s) -> None:
    """A signal the codec (and the C table) can carry: unsigned little-endian integers
    with a finite, non-zero scale and a range that holds at least one raw value."""
    where = f"DBC {path}: {m.name}.{s.name}"
    if s.byte_order != "little_endian" or s.is_signed or s.is_float:
        raise InputError(f"{where}: only unsigned little-endian signals")
    scale, offset = float(s.scale), float(s.offset)
    if not (math.isfinite(scale) and scale > 0 and math.isfinite(offset)):
        raise InputError(f"{where}: scale {s.scale} and offset {s.offset} must be finite, scale > 0")
    lo = s.minimum if s.minimum is not None else offset
    hi = s.maximum if s.maximum is not None else offset + ((1 << s.length) - 1) * scale
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi < offset or hi < lo:
        raise InputError(f"{where}: range [{lo}, {hi}] holds no raw value (offset {offset})")


def _layouts_of(path: Path, db) -> list[dict]:
    """The checked layouts of a cantools database, as plain data (what the cache keeps)."""
    out = []
    for m in db.messages:
        sigs = []
        for s in m.signals:
            _check_signal(path, m, s)
            full = (1 << s.length) - 1
            hi = s.maximum if s.maximum is not None else s.offset + full * s.scale
            raw_max = min(full, int(round((hi - s.offset) / s.scale)))
            sigs.append([s.name, s.start, s.length, float(s.scale), float(s.offset), raw_max,
                         s.unit or ""])
        out.append({"name": m.name, "frame_id": m.frame_id, "dlc": m.length,
                    "sender": str(m.senders[0]) if m.senders else "", "signals": sigs,
                    "cycle_s": m.cycle_time / 1000.0 if m.cycle_time else None})
    return out


# The layouts of a DBC once checked, by the SHA-256 of its bytes: a replay then needs no
# cantools import (which pulls in python-can and, through it, asammdf and sympy: ~0.5 s
# of a 1 s replay). JSON, not pickle: the cache is a user-writable folder. Bump the
# version when _check_signal or _layouts_of change what they accept or keep.
_CACHE_VERSION = 1
_KEYS = {"name": str, "frame_id": int, "dlc": int, "sender": str, "signals": list}


def _well_formed(got) -> bool:
    """A cache entry of the shape _layouts_of writes (anything else is parsed again)."""
    if not isinstance(got, list):
        return False
    for m in got:
        if not isinstance(m, dict) or any(not isinstance(m.get(k), t) for k, t in _KEYS.items()):
            return False
        if not (m.get("cycle_s") is None or isinstance(m["cycle_s"], (int, float))):
            return False
        for sig in m["signals"]:
            if not (isinstance(sig, list) and len(sig) == 7 and isinstance(sig[0], str)
                    and all(isinstance(x, int) for x in (sig[1], sig[2], sig[5]))
                    and all(isinstance(x, (int, float)) for x in (sig[3], sig[4]))
                    and isinstance(sig[6], str)):
                return False
    return True


def _cache_file(data: bytes) -> Path | None:
    import hashlib

    from ..params import cache_root

    root = cache_root()
    if root is None:
        return None
    digest = hashlib.sha256(data).hexdigest()
    return root / "dbc" / f"{digest}.v{_CACHE_VERSION}.json"


def cached_layouts(path: Path) -> list[dict]:
    """The DBC's checked layouts: from the cache when this exact file was read before,
    else parsed and checked with cantools (errors: one line) and cached."""
    import json
    import os

    if path.suffix.lower() != ".dbc":
        raise InputError(f"cannot load DBC {path}: the CAN matrix must be a .dbc file")
    try:
        data = path.read_bytes()
    except OSError as e:
        raise InputError(f"cannot load DBC {path}: {e.strerror}") from None
    cache = _cache_file(data)
    if cache is not None:
        try:
            got = json.loads(cache.read_text())
            if _well_formed(got):
                return got
        except (OSError, ValueError):
            pass
    layouts = _layouts_of(path, _load_dbc(path))
    if cache is not None:
        try:  # written whole, then renamed: a reader never sees half a file
            cache.parent.mkdir(parents=True, exist_ok=True)
            tmp = cache.with_name(f"{cache.name}.{os.getpid()}.tmp")
            tmp.write_text(json.dumps(layouts))
            os.replace(tmp, cache)
        except OSError:
            pass  # no cache: the next run parses again
    return layouts


class Codec:
    """The CAN matrix: lookup, pack and unpack. Build once (``Codec.default()``)."""

    def __init__(self, dbc: Path | str | None = None, aliases: dict[str, str] | None = None):
        """``aliases`` maps a DBC's own signal names to the vocabulary's (--signal-map)."""
        path = Path(dbc) if dbc is not None else dbc_path()
        aliases = dict(aliases or {})
        self.aliases = aliases
        self.path = path
        self._db = None
        self.messages: list[MessageLayout] = []
        for i, m in enumerate(cached_layouts(path)):
            sigs, cnt, crc, used = [], None, None, 0
            for name, start, length, scale, offset, raw_max, unit in m["signals"]:
                lay = SignalLayout(aliases.get(name, name), start, length, scale, offset,
                                   raw_max, unit)
                used |= ((1 << length) - 1) << start
                if name.endswith("_cnt"):
                    cnt = lay
                elif name.endswith("_crc"):
                    crc = lay
                else:
                    sigs.append(lay)
            fid = m["frame_id"]
            self.messages.append(MessageLayout(
                i, m["name"], fid, int(pgn_of(np.array([fid]))[0]), m["dlc"], m["sender"],
                tuple(sigs), cnt, crc, m["cycle_s"], used))
        self.by_name = {m.name: m for m in self.messages}
        self.by_pgn = {m.pgn: m for m in self.messages}
        if len(self.by_pgn) != len(self.messages):
            raise InputError(f"DBC {path}: two messages share a PGN")
        self.signal_message = {s.name: m for m in self.messages for s in m.signals}
        pgns = np.array(sorted(self.by_pgn), dtype=np.uint32)
        self._pgns = pgns
        self._pgn_index = np.array([self.by_pgn[int(p)].index for p in pgns], dtype=np.int16)

    @property
    def db(self):
        """The cantools database of the DBC (parsed on first use)."""
        if self._db is None:
            self._db = _load_dbc(self.path)
        return self._db

    @classmethod
    @functools.cache
    def default(cls) -> Codec:
        return cls()

    # ---- lookup -------------------------------------------------------------------------
    def lookup(self, frame_id: np.ndarray, ext: np.ndarray | None = None) -> np.ndarray:
        """Message index of each id, ignoring priority and source address; -1 if unknown."""
        fid = np.asarray(frame_id, dtype=np.uint32)
        pgn = pgn_of(fid)
        i = np.searchsorted(self._pgns, pgn)
        i = np.minimum(i, len(self._pgns) - 1)
        out = np.where(self._pgns[i] == pgn, self._pgn_index[i], -1).astype(np.int16)
        if ext is not None:
            out[np.asarray(ext) == 0] = -1  # J1939 is 29-bit only
        return out

    def plant_messages(self) -> list[MessageLayout]:
        """What the plant sends every sample, in its send order."""
        return [m for m in self.messages if m.sender == "HD_PLANT"]

    def diag_messages(self, system: str) -> list[MessageLayout]:
        tag = f"HD_{system.upper()}_"
        return [m for m in self.messages if m.name.startswith(tag)]

    # ---- pack / unpack ------------------------------------------------------------------
    def pack(self, msg: MessageLayout | str, values: dict[str, np.ndarray] | pd.DataFrame,
             n: int | None = None, counter: np.ndarray | None = None) -> np.ndarray:
        """Payloads (uint64, byte 0 = least significant) of ``n`` frames of ``msg``.

        ``values`` maps signal names to arrays (a missing signal or NaN = not available).
        Values outside a signal's range saturate at its ends.
        """
        m = self.by_name[msg] if isinstance(msg, str) else msg
        if n is None:
            n = len(next(iter(values.values()))) if len(values) else 1
        u = np.full(n, ALL_ONES ^ U64(m.used_bits & 0xFFFF_FFFF_FFFF_FFFF), dtype=U64)
        for s in m.signals:
            x = values[s.name] if s.name in values else None
            if x is None:
                raw = np.full(n, s.na_raw, dtype=U64)
            else:
                xv = np.asarray(x, dtype=np.float64)
                with np.errstate(invalid="ignore"):
                    r = np.round((xv - s.offset) / s.scale)
                bad = ~np.isfinite(r)
                r = np.clip(np.where(bad, 0.0, r), 0, s.raw_max)
                raw = np.where(bad, U64(s.na_raw), r.astype(U64))
            u |= (raw & s.mask) << U64(s.start)
        if m.counter is not None:
            c = np.zeros(n, dtype=U64) if counter is None else np.asarray(counter, dtype=U64)
            u |= (c & U64(0xF)) << U64(m.counter.start)
        if m.crc is not None:
            u &= ~(U64(0xF) << U64(m.crc.start))
            u |= checksum(u, m.pgn) << U64(m.crc.start)
        return u

    def unpack(self, msg: MessageLayout, u: np.ndarray) -> dict[str, np.ndarray]:
        """Physical values of payloads ``u`` (NaN where not available/error/reserved)."""
        out = {}
        for s in msg.signals:
            raw = (u >> U64(s.start)) & s.mask
            v = raw.astype(np.float64) * s.scale + s.offset
            v[raw > U64(s.raw_max)] = np.nan
            out[s.name] = v
        return out

    # ---- frame arrays -------------------------------------------------------------------
    def frames_of(self, msg: MessageLayout, payload: np.ndarray, t: np.ndarray,
                  sa: int | None = None) -> np.ndarray:
        f = fr.empty(len(payload))
        f["t"] = t
        fid = msg.frame_id if sa is None else (msg.frame_id & ~0xFF) | sa
        f["id"] = fid
        f["ext"] = 1
        f["dlc"] = msg.dlc
        f["data"] = np.ascontiguousarray(payload, dtype="<u8").view(np.uint8).reshape(-1, 8)
        return f

    def encode(self, df: pd.DataFrame, messages: list[MessageLayout] | list[str] | None = None,
               counter0: int = 0, stagger: float = STAGGER) -> np.ndarray:
        """Frames of every sample of ``df`` (column ``t`` = the plant's sample times).

        The frames of sample k are stamped ``t_k + Ts/2 + j*stagger`` (message j of the
        burst): half a period off the grid (DESIGN.md "Time"). Sample-major order.
        """
        if "t" not in df.columns:
            raise InputError("encode: the table has no column 't'")
        msgs = [self.by_name[m] if isinstance(m, str) else m
                for m in (messages if messages is not None else self.plant_messages())]
        n = len(df)
        t = df["t"].to_numpy(dtype=np.float64)
        cnt = (np.arange(n) + counter0) & 0xF
        cols = {c: df[c].to_numpy(dtype=np.float64) for c in df.columns if c != "t"
                and c in self.signal_message and df[c].dtype.kind in "biuf"}
        out = fr.empty(n * len(msgs)).reshape(n, len(msgs))
        for j, m in enumerate(msgs):
            u = self.pack(m, cols, n=n, counter=cnt)
            out[:, j] = self.frames_of(m, u, t + TS / 2 + j * stagger)
        return out.reshape(-1)

    def decode(self, frames: np.ndarray) -> Decoded:
        """Decode a frame array: status per frame, and per message the values of its OK frames."""
        n = len(frames)
        msg = self.lookup(frames["id"], frames["ext"])
        status = np.where(msg < 0, UNKNOWN_ID, OK).astype(np.uint8)
        status[(frames["flags"] & (fr.FLAG_ERROR | fr.FLAG_REMOTE)) != 0] = ERROR_FRAME
        msg[status == ERROR_FRAME] = -1
        dec = Decoded(status=status, msg=msg)
        if n == 0:
            return dec
        payload = np.ascontiguousarray(frames["data"]).view("<u8").reshape(-1)
        for i in np.unique(msg[msg >= 0]):
            m = self.messages[int(i)]
            pos = np.flatnonzero(msg == i)
            dlc_bad = frames["dlc"][pos] != m.dlc
            status[pos[dlc_bad]] = BAD_DLC
            pos = pos[~dlc_bad]
            u = payload[pos]
            if m.dlc < 8:  # bytes past the DLC are not the sender's
                u = u & U64((1 << (8 * m.dlc)) - 1)
            if m.crc is not None:
                crc_ok = ((u >> U64(m.crc.start)) & U64(0xF)) == checksum(u, m.pgn)
                status[pos[~crc_ok]] = BAD_CRC
                pos, u = pos[crc_ok], u[crc_ok]
            vals = self.unpack(m, u)
            for k, v in vals.items():
                nbad = int(np.count_nonzero(np.isnan(v)))
                if nbad:
                    dec.invalid_values[k] = dec.invalid_values.get(k, 0) + nbad
            dec.pos[int(i)] = pos
            dec.values[int(i)] = vals
            if m.counter is not None:
                dec.counter[int(i)] = ((u >> U64(m.counter.start)) & U64(0xF)).astype(np.int16)
        return dec

    def decode_table(self, frames: np.ndarray, message: str) -> pd.DataFrame:
        """The OK frames of one message as a table (t + its signals): for inspection."""
        m = self.by_name[message]
        dec = self.decode(frames)
        pos = dec.pos.get(m.index, np.zeros(0, dtype=np.int64))
        d = {"t": frames["t"][pos]}
        d.update(dec.values.get(m.index, {s.name: np.zeros(0) for s in m.signals}))
        import pandas as pd

        return pd.DataFrame(d)


def bus_load(codec: Codec | None = None, systems: int = 1, bitrate: int = 500_000) -> dict[str, float]:
    """Worst-case bus load of the cyclic traffic (plant + one ECU), with bit stuffing.

    An extended data frame with 8 bytes has 131 bits incl. 3 bits interframe space; worst-case
    stuffing adds one bit per 4 of the 118 stuffable bits (floor(117/4) = 29): 160 bits.
    """
    c = codec or Codec.default()
    plant = len(c.plant_messages())
    ecu = sum(len(c.diag_messages(s)) for s in SYSTEMS) / len(SYSTEMS) * systems
    bits = 160.0
    fps = (plant + ecu) / TS + 1.0  # + DM1 once a second
    return {"frames_per_s": fps, "bits_per_s": fps * bits, "load": fps * bits / bitrate}


def encode(df: pd.DataFrame, dbc: Path | str | None = None, **kw) -> np.ndarray:
    """``Codec.encode`` with the default (or the given) DBC."""
    return (Codec(dbc) if dbc is not None else Codec.default()).encode(df, **kw)


def decode(frames: np.ndarray, dbc: Path | str | None = None) -> Decoded:
    """``Codec.decode`` with the default (or the given) DBC."""
    return (Codec(dbc) if dbc is not None else Codec.default()).decode(frames)
