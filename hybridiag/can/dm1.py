"""DM1 (J1939-73, PGN 65226) of the confirmed faults, and the J1939-21 BAM that carries it.

DTC mapping (docs/can.md): every fault gets a manufacturer SPN in the proprietary range
520192-524287 and an FMI: 13 "out of calibration" for the sensor offsets, 31 "condition
exists" for the component faults. While any DTC is active the amber warning lamp is on.

BAM is implemented here rather than taken from the PyPI package can-j1939: that stack
runs its own threads and paces TP.DT on the wall clock, while this project's nodes run
on bus time (the plant's timestamps on the virtual bus, DESIGN.md "Time"), and the ECU
must produce the same frames whether the run is real time or as fast as possible.
Sender and receiver are small state machines driven by frame timestamps:

- sender: TP.CM_BAM (control 32, size, packets, 0xFF, PGN), then TP.DT packets
  (sequence 1..n + 7 bytes, last one padded with 0xFF) ``BAM_GAP`` = 50 ms apart
  (J1939-21: 50-200 ms);
- receiver: per source address; a new TP.CM_BAM restarts, a wrong sequence number or a
  gap over T1 = 750 ms aborts (counted), a complete message is returned.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import signals as S
from . import frames as fr
from . import j1939
from .j1939 import PGN_DM1, PGN_TPCM, PGN_TPDT, SA_ECU

BAM_CONTROL = 32
BAM_GAP = 0.050      # s between TP.DT packets (J1939-21: 50..200 ms)
T1 = 0.750           # s, receiver timeout between packets
SPN_BASE = 520192    # first manufacturer-specific SPN
FMI_OUT_OF_CALIBRATION = 13
FMI_CONDITION_EXISTS = 31

ALL_FAULTS: tuple[str, ...] = S.FAULTS
FAULT_DTC: dict[str, tuple[int, int]] = {
    f: (SPN_BASE + i, FMI_OUT_OF_CALIBRATION if f.endswith("_sens") or "_sens_" in f
        else FMI_CONDITION_EXISTS)
    for i, f in enumerate(ALL_FAULTS)
}
DTC_FAULT: dict[tuple[int, int], str] = {v: k for k, v in FAULT_DTC.items()}


_id = j1939.frame_id


@dataclass(frozen=True)
class Dtc:
    spn: int
    fmi: int
    oc: int = 1
    cm: int = 0

    @property
    def fault(self) -> str | None:
        return DTC_FAULT.get((self.spn, self.fmi))

    def pack(self) -> bytes:
        return bytes((self.spn & 0xFF, (self.spn >> 8) & 0xFF,
                      ((self.spn >> 16) & 0x7) << 5 | (self.fmi & 0x1F),
                      (self.cm & 1) << 7 | (self.oc & 0x7F)))

    @classmethod
    def unpack(cls, b: bytes) -> Dtc:
        return cls(b[0] | b[1] << 8 | (b[2] >> 5) << 16, b[2] & 0x1F, b[3] & 0x7F, b[3] >> 7)


def faults_of(dtc_text: str) -> tuple[str, ...]:
    """``dtc_<sys>`` ("f_a|f_b", "" when none) as a tuple of fault names."""
    return tuple(f for f in str(dtc_text).split("|") if f) if dtc_text == dtc_text else ()


def dm1_payload(faults: tuple[str, ...] | list[str], occurrences: dict[str, int] | None = None) -> bytes:
    """DM1 data: lamp byte, flash byte, 4 bytes per DTC (no DTC: zeros, J1939-73)."""
    dtcs = [Dtc(*FAULT_DTC[f], oc=min(127, (occurrences or {}).get(f, 1))) for f in faults
            if f in FAULT_DTC]
    lamps = (0b01 << 2) if dtcs else 0  # amber warning lamp on
    body = b"".join(d.pack() for d in dtcs) or b"\x00\x00\x00\x00"
    data = bytes((lamps | 0x00, 0xFF)) + body
    return data.ljust(8, b"\xff")


@dataclass(frozen=True)
class Dm1:
    t: float
    sa: int
    lamps: int            # byte 1: MIL(7-6) RSL(5-4) AWL(3-2) PL(1-0)
    dtcs: tuple[Dtc, ...]

    @property
    def amber(self) -> bool:
        return (self.lamps >> 2) & 3 == 1

    @property
    def faults(self) -> tuple[str, ...]:
        return tuple(d.fault or f"SPN{d.spn}/FMI{d.fmi}" for d in self.dtcs)


def parse_dm1(data: bytes, t: float = 0.0, sa: int = 0) -> Dm1:
    dtcs = []
    for i in range(2, len(data) - 3, 4):
        d = Dtc.unpack(data[i:i + 4])
        if d.spn == 0 and d.fmi == 0:
            continue
        if data[i:i + 4] == b"\xff\xff\xff\xff":
            continue
        dtcs.append(d)
    return Dm1(t, sa, data[0], tuple(dtcs))


def _frame(t: float, fid: int, data: bytes) -> np.ndarray:
    f = fr.empty(1)
    f["t"], f["id"], f["ext"], f["dlc"] = t, fid, 1, 8
    f["data"][0] = np.frombuffer(data.ljust(8, b"\xff")[:8], dtype=np.uint8)
    return f


class BamSender:
    """Announce + packets of one multi-packet message at a time, on bus time."""

    def __init__(self, sa: int = SA_ECU, priority: int = 7):
        self.sa = sa
        self.priority = priority
        self._packets: list[bytes] = []
        self._next_t = 0.0

    @property
    def busy(self) -> bool:
        return bool(self._packets)

    def start(self, pgn: int, payload: bytes, t: float) -> np.ndarray:
        """TP.CM_BAM now; the packets come from :meth:`poll`."""
        if len(payload) <= 8:
            raise ValueError("BAM is for more than 8 bytes")
        n = -(-len(payload) // 7)
        if n > 255:
            raise ValueError("BAM carries at most 1785 bytes")
        self._packets = [bytes((i + 1,)) + payload[7 * i:7 * i + 7].ljust(7, b"\xff") for i in range(n)]
        self._next_t = t + BAM_GAP
        cm = bytes((BAM_CONTROL, len(payload) & 0xFF, len(payload) >> 8, n, 0xFF,
                    )) + j1939.pgn_bytes(pgn)
        return _frame(t, _id(self.priority, PGN_TPCM, self.sa), cm)

    def poll(self, t: float) -> np.ndarray:
        """The packets due by bus time ``t`` (at most one per BAM_GAP)."""
        out = []
        while self._packets and t >= self._next_t - 1e-9:
            out.append(_frame(self._next_t, _id(self.priority, PGN_TPDT, self.sa), self._packets.pop(0)))
            self._next_t += BAM_GAP
        return np.concatenate(out) if out else fr.empty(0)


@dataclass
class _Rx:
    pgn: int
    size: int
    packets: int
    t_last: float
    data: bytearray = field(default_factory=bytearray)
    seq: int = 0


class BamReceiver:
    """Reassembles BAM transfers from any source address."""

    def __init__(self) -> None:
        self._rx: dict[int, _Rx] = {}
        self.completed = 0
        self.sequence_errors = 0
        self.timeouts = 0
        self.restarts = 0

    def feed(self, t: float, frame_id: int, data: bytes) -> tuple[int, int, bytes] | None:
        """One frame; returns (sa, pgn, payload) when a transfer completes."""
        pf = j1939.pf_of(frame_id)
        sa = j1939.sa_of(frame_id)
        rx = self._rx.get(sa)
        if rx is not None and t - rx.t_last > T1:
            self.timeouts += 1
            del self._rx[sa]
            rx = None
        if pf == 0xEC and len(data) >= 8 and data[0] == BAM_CONTROL:
            if rx is not None:
                self.restarts += 1
            size = data[1] | data[2] << 8
            n = data[3]
            if size > 8 and n == -(-size // 7):
                self._rx[sa] = _Rx(data[5] | data[6] << 8 | data[7] << 16, size, n, t)
            return None
        if pf == 0xEB and rx is not None and len(data) >= 8:
            if data[0] != rx.seq + 1:
                self.sequence_errors += 1
                del self._rx[sa]
                return None
            rx.seq += 1
            rx.t_last = t
            rx.data += data[1:8]
            if rx.seq == rx.packets:
                del self._rx[sa]
                self.completed += 1
                return sa, rx.pgn, bytes(rx.data[:rx.size])
        return None


def dm1_timeline(frames: np.ndarray) -> list[Dm1]:
    """Every DM1 in a frame array (single frames and BAM transfers), in order."""
    out: list[Dm1] = []
    rx = BamReceiver()
    ids = frames["id"]
    pgn = j1939.pgn_of(ids)
    sel = np.flatnonzero((frames["ext"] == 1) & ((frames["flags"] & fr.FLAG_ERROR) == 0) &
                         ((pgn == PGN_DM1) | (pgn == PGN_TPCM) | (pgn == PGN_TPDT)))
    for i in sel:
        fid = int(ids[i])
        data = bytes(frames["data"][i][: frames["dlc"][i]])
        t = float(frames["t"][i])
        if j1939.pgn_of(fid) == PGN_DM1:
            if len(data) == 8:
                out.append(parse_dm1(data, t, j1939.sa_of(fid)))
            continue
        got = rx.feed(t, fid, data)
        if got is not None and got[1] == PGN_DM1:
            out.append(parse_dm1(got[2], t, got[0]))
    return out


class Dm1Publisher:
    """DM1 of the confirmed faults once a second and on change, BAM when > 1 DTC."""

    def __init__(self, sa: int = SA_ECU, period: float = 1.0):
        self.sa = sa
        self.period = period
        self.bam = BamSender(sa)
        self._last: tuple[str, ...] | None = None
        self._pending: tuple[str, ...] | None = None
        self._last_t = -np.inf
        self.sent = 0
        self.occurrences: dict[str, int] = {}

    def update(self, faults: tuple[str, ...], t: float) -> np.ndarray:
        """Frames to send at bus time ``t`` for the confirmed set ``faults``."""
        out = [self.bam.poll(t)]
        if faults != self._last:
            for f in set(faults) - set(self._last or ()):
                self.occurrences[f] = self.occurrences.get(f, 0) + 1
            self._pending = faults
            self._last = faults
        elif t - self._last_t >= self.period - 1e-9:
            self._pending = faults
        if self._pending is not None and not self.bam.busy:
            payload = dm1_payload(self._pending, self.occurrences)
            if len(self._pending) <= 1:
                out.append(_frame(t, _id(6, PGN_DM1, self.sa), payload))
            else:
                out.append(self.bam.start(PGN_DM1, payload, t))
            self._pending = None
            self._last_t = t
            self.sent += 1
        return np.concatenate(out)
