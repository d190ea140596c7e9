"""The CAN matrix as data, and the writer of ``dbc/hybridiag.dbc`` from it.

The DBC is the one source of message layouts at run time (the codec reads it with
cantools); this module is only how it is produced, so that 14 messages of regular
layout are not typed by hand. ``python -m hybridiag.can.dbcgen`` rewrites the file;
``tests/test_can_dbc.py`` regenerates it and fails on any difference.

Layout rules (docs/can.md):
- SAE J1939, 29-bit ids, 500 kbit/s (J1939-14), little-endian ("Intel") signals.
- Standard PGNs keep their standard layout: EEC1 (61444) SPN 190 engine speed,
  ETC2 (61445) SPN 523 current gear, DM1 (65226), DM11 (65235), TP.CM/TP.DT, Request.
- Proprietary B PGNs (0xFF00-0xFFFF) for the rest; each ends with a 4-bit counter
  (bits 56-59) and a 4-bit checksum (bits 60-63, codec.checksum).
- Raw values use J1939's ranges: for n >= 8 bits, top byte 0xFF = not available,
  0xFE = error, 0xFB..0xFD reserved; for n < 8 bits all ones = not available, all
  ones - 1 = error. The codec decodes all of those to NaN.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from .. import systems as registry
from ..signals import FAULT_UNITS
from . import j1939
from .j1939 import (
    DA_GLOBAL,
    PGN_DM1,
    PGN_DM11,
    PGN_REQUEST,
    PGN_TPCM,
    PGN_TPDT,
    SA_ECU,
    SA_ENGINE,
    SA_PLANT,
    SA_TOOL,
    SA_TRANSMISSION,
)

RPM = 2.0 * math.pi / 60.0  # rad/s per rpm


BITRATE = 500_000  # bit/s, J1939-14
CYCLE_MS = 12.5    # Ts of params.toml [timing], checked by a test


@dataclass(frozen=True)
class Sig:
    name: str
    start: int          # LSB position, little-endian
    length: int
    scale: float = 1.0
    offset: float = 0.0
    unit: str = ""
    spn: int | None = None
    comment: str = ""
    choices: tuple[tuple[int, str], ...] = ()
    na: bool = True     # J1939 not-available/error ranges apply (not to counters, raw fields)


@dataclass(frozen=True)
class Msg:
    name: str
    pgn: int
    sa: int
    priority: int
    sender: str
    signals: tuple[Sig, ...]
    comment: str = ""
    da: int = DA_GLOBAL        # only for PDU1 PGNs (PF < 240)
    proprietary: bool = False  # counter + checksum in the last byte
    cycle_ms: float | None = CYCLE_MS
    dlc: int = 8
    extra: tuple[Sig, ...] = field(default=())

    @property
    def frame_id(self) -> int:
        return j1939.frame_id(self.priority, self.pgn, self.sa, self.da)


def _n_max(length: int) -> int:
    """Largest valid raw value of an n-bit J1939 parameter."""
    if length >= 8:
        return (0xFB << (length - 8)) - 1
    return (1 << length) - 3


def _counter(msg: str) -> tuple[Sig, Sig]:
    return (
        Sig(f"{msg}_cnt", 56, 4, comment="message counter, +1 mod 16 per frame", na=False),
        Sig(f"{msg}_crc", 60, 4, na=False,
            comment="checksum: sum of the other 15 nibbles and the PGN bytes, mod 16"),
    )


def _state_choices() -> tuple[tuple[int, str], ...]:
    return ((0, "off"), (1, "on"), (2, "error"), (3, "not available"))


def _prop(name: str, pgn: int, sa: int, sender: str, signals: tuple[Sig, ...], comment: str,
          priority: int = 3) -> Msg:
    return Msg(name, pgn, sa, priority, sender, signals + _counter(name), comment, proprietary=True)


def _elec(name: str, start: int, offset: float, unit: str, what: str) -> Sig:
    # 0.05 A|V|Nm per bit: quantisation std 0.05/sqrt(12) = 0.014, 1.6 % of the 0.89 noise std
    return Sig(name, start, 16, 0.05, offset, unit, comment=what)


def _speed(name: str, start: int, what: str) -> Sig:
    # 0.02 rad/s per bit, signed range by offset: noise at standstill stays representable
    return Sig(name, start, 16, 0.02, -600.0, "rad/s", comment=what)


def test_names(system: str) -> tuple[str, ...]:
    """Test names of a diagnosis system, in order (from its declaration)."""
    return registry.spec(system).test_names


def _diag_messages(specs=None) -> list[Msg]:
    """The test-quantity frames of every declared system: HD_<SYS>_A, _B, .. on the
    system's PGNs (can_pgn of its declaration), three tests per frame."""
    out: list[Msg] = []
    per = registry.TESTS_PER_FRAME
    for spec in specs or registry.all_specs():
        system, tests = spec.name, spec.test_names
        for part in range(0, len(tests), per):
            chunk = tests[part:part + per]
            sigs: list[Sig] = []
            for slot, test in enumerate(chunk):
                base = 18 * slot
                tag = f"{system}_{test}"
                # Tn = T/J: alarm at 1; 14 bits at 0.001 saturate at 16.06, far past any decision
                sigs.append(Sig(f"Tn_{tag}", base, 14, 0.001, 0.0, "-",
                                comment=f"normalised CUSUM test quantity T/J of {system} {test}"))
                sigs.append(Sig(f"alarm_{tag}", base + 14, 2, comment=f"{system} {test} alarm (Tn >= 1)",
                                choices=_state_choices()))
                sigs.append(Sig(f"valid_{tag}", base + 16, 2, comment=f"{system} {test} valid at this sample",
                                choices=_state_choices()))
            name = f"HD_{system.upper()}_{chr(ord('A') + part // per)}"
            out.append(_prop(name, spec.can_pgns[part // per], SA_ECU, "HD_ECU", tuple(sigs),
                             f"diagnosis ECU, {system}: tests {chunk[0]}..{chunk[-1]}, one frame per sample",
                             priority=6))
    return out


# Fault sizes, 18 bits each: a relative parameter fault at 1e-5 from -1 (up to +1.57:
# 0.03 % of a 3 % fault per bit), a sensor offset at 5e-4 of its unit from -64 (to 64.5).
_SIZE_REL = (1e-5, -1.0)
_SIZE_OFFSET = (5e-4, -64.0)


def _size_messages(specs=None) -> list[Msg]:
    """The fault size frames of every system that estimates sizes ([sizes] of its
    declaration): HD_<SYS>_S1, _S2, .. on its size_pgn, three faults per frame, one frame
    per sample; a fault without an estimate is sent as not available."""
    out: list[Msg] = []
    per = registry.SIZES_PER_FRAME
    for spec in specs or registry.all_specs():
        faults = [z.fault for z in spec.sizes]
        for part in range(0, len(faults), per):
            chunk = faults[part:part + per]
            sigs = []
            for slot, fault in enumerate(chunk):
                sensor = FAULT_UNITS[fault] != "-"
                scale, offset = _SIZE_OFFSET if sensor else _SIZE_REL
                what = "offset, in the sensor's unit" if sensor else "relative: p = (1 + f) p_nom"
                sigs.append(Sig(f"size_{spec.name}_{fault}", 18 * slot, 18, scale, offset,
                                FAULT_UNITS[fault],
                                comment=f"{spec.name}: estimated size of {fault} ({what}); "
                                        "not available while there is no estimate"))
            name = f"HD_{spec.name.upper()}_S{part // per + 1}"
            out.append(_prop(name, spec.size_pgns[part // per], SA_ECU, "HD_ECU", tuple(sigs),
                             f"diagnosis ECU, {spec.name}: fault size estimates {chunk[0]}..{chunk[-1]}, "
                             "one frame per sample", priority=6))
    return out


def messages() -> list[Msg]:
    """The whole CAN matrix, plant messages first (in their send order within a sample)."""
    plant = [
        Msg("EEC1", 61444, SA_ENGINE, 3, "HD_PLANT", (
            Sig("w_e_sens", 24, 16, 0.125 * RPM, 0.0, "rad/s", spn=190,
                comment="SPN 190 engine speed, 0.125 rpm/bit; the DBC factor converts to rad/s"),
        ), "J1939-71 Electronic Engine Controller 1 (standard layout, other SPNs not available)"),
        Msg("ETC2", 61445, SA_TRANSMISSION, 6, "HD_PLANT", (
            Sig("gear", 24, 8, 1.0, -125.0, "-", spn=523,
                comment="SPN 523 transmission current gear, offset -125; 0 = neutral"),
        ), "J1939-71 Electronic Transmission Controller 2 (standard layout)"),
        _prop("HD_EM1", 0xFF10, SA_PLANT, "HD_PLANT", (
            _elec("I_em_sens", 0, -1600.0, "A", "electric machine current"),
            _elec("U_em_sens", 16, -1600.0, "V", "electric machine voltage"),
            _elec("T_em_sens", 32, -1600.0, "Nm", "electric machine torque"),
        ), "electric machine sensors"),
        _prop("HD_BATT1", 0xFF11, SA_PLANT, "HD_PLANT", (
            _elec("I_b_sens", 0, -1600.0, "A", "battery current, positive = discharge"),
            # 0.02 V: DS3 T5/T6 weigh the battery voltages heavily (noise-free check, docs/can.md)
            Sig("U_b_sens_a", 16, 16, 0.02, 0.0, "V", comment="battery voltage, sensor a"),
            Sig("U_b_sens_b", 32, 16, 0.02, 0.0, "V", comment="battery voltage, sensor b (DS3 pair)"),
        ), "battery sensors"),
        _prop("HD_SPD1", 0xFF12, SA_PLANT, "HD_PLANT", (
            # finer than the other speeds: DS3 T4 differentiates it (noise-free check, docs/can.md)
            # range: top speed 24.7 m/s is 147.6 rad/s, + 20 rad/s sensor fault, + noise
            Sig("w_gb_sens", 0, 16, 0.003, -10.0, "rad/s",
                comment="gearbox output shaft speed (not SPN 191: unsigned, noise at standstill would clip)"),
            _speed("w_em_sens", 16, "electric machine speed"),
            _speed("w_w_sens", 32, "wheel speed"),
            Sig("clutch_ped", 48, 8, 0.004, 0.0, "-",
                comment="clutch pedal 0 pressed .. 1 released (0.4 %/bit)"),
        ), "shaft speeds and clutch pedal"),
        # Controls are noise-free, so they get 28 bits: quantisation far below what moves a residual.
        _prop("HD_CTRL1", 0xFF20, SA_PLANT, "HD_PLANT", (
            Sig("U_em_ctrl", 0, 28, 1e-4, -10000.0, "V", comment="requested machine voltage (A.3.4)"),
            Sig("T_em_req", 28, 28, 1e-4, -10000.0, "Nm", comment="machine torque request (3.18)"),
        ), "electric machine controls"),
        _prop("HD_CTRL2", 0xFF21, SA_PLANT, "HD_PLANT", (
            Sig("T_e_req", 0, 28, 1e-4, -10000.0, "Nm", comment="engine torque request (3.18)"),
            Sig("ice_ctrl", 28, 28, 1e-3, -10000.0, "J", comment="engine control p_mf V_d (A.3.2)"),
        ), "engine controls"),
        _prop("HD_CTRL3", 0xFF22, SA_PLANT, "HD_PLANT", (
            Sig("T_b_ctrl", 0, 28, 0.01, -100000.0, "Nm", comment="mechanical brake torque at the wheels"),
            Sig("m_f_r", 28, 28, 1e-5, 0.0, "kg", comment="fuel used since start m_f,r (2.30)"),
        ), "brake control and fuel used"),
        _prop("HD_KNOWN1", 0xFF23, SA_PLANT, "HD_PLANT", (
            Sig("alpha", 0, 28, 1e-8, -1.0, "rad", comment="road grade angle (navigation map)"),
            Sig("soc_ctrl", 28, 28, 1e-8, -1.0, "-", comment="battery controller's SoC estimate (A.3.3)"),
        ), "known signals"),
    ]
    dm_lamps = (
        Sig("DM1_PL", 0, 2, spn=987, comment="protect lamp", choices=_state_choices()),
        Sig("DM1_AWL", 2, 2, spn=624, comment="amber warning lamp: on while a DTC is confirmed",
            choices=_state_choices()),
        Sig("DM1_RSL", 4, 2, spn=623, comment="red stop lamp", choices=_state_choices()),
        Sig("DM1_MIL", 6, 2, spn=1213, comment="malfunction indicator lamp", choices=_state_choices()),
        Sig("DM1_flash", 8, 8, comment="lamp flash codes (not used: 0xFF)", na=False),
        Sig("DM1_SPN1_lo", 16, 16, spn=1214, comment="DTC 1: SPN bits 0-15", na=False),
        Sig("DM1_FMI1", 32, 5, spn=1215, comment="DTC 1: failure mode identifier", na=False),
        Sig("DM1_SPN1_hi", 37, 3, comment="DTC 1: SPN bits 16-18", na=False),
        Sig("DM1_OC1", 40, 7, spn=1706, comment="DTC 1: occurrence count", na=False),
        Sig("DM1_CM1", 47, 1, comment="DTC 1: SPN conversion method (0 = version 4)", na=False),
    )
    ecu = _diag_messages() + _size_messages() + [
        Msg("DM1", PGN_DM1, SA_ECU, 6, "HD_ECU", dm_lamps,
            "J1939-73 DM1 active DTCs: the confirmed faults dtc_<sys>; more than one DTC goes by BAM",
            cycle_ms=1000.0),
        Msg("TPCM_BAM", PGN_TPCM, SA_ECU, 7, "HD_ECU", (
            Sig("TPCM_control", 0, 8, comment="32 = BAM", na=False),
            Sig("TPCM_size", 8, 16, unit="byte", comment="message size", na=False),
            Sig("TPCM_packets", 24, 8, comment="number of TP.DT packets", na=False),
            Sig("TPCM_PGN", 40, 24, comment="PGN of the packeted message", na=False),
        ), "J1939-21 TP.CM broadcast announce", cycle_ms=None),
        Msg("TPDT", PGN_TPDT, SA_ECU, 7, "HD_ECU", (
            Sig("TPDT_seq", 0, 8, comment="sequence number 1..255", na=False),
            Sig("TPDT_data", 8, 56, comment="7 data bytes", na=False),
        ), "J1939-21 TP.DT data transfer", cycle_ms=None),
    ]
    tool = [
        Msg("DM11", PGN_DM11, SA_TOOL, 6, "HD_TOOL", (
            Sig("DM11_unused", 0, 64, comment="all 0xFF", na=False),
        ), "J1939-73 DM11: clear active DTCs", cycle_ms=None),
        Msg("RQST", PGN_REQUEST, SA_TOOL, 6, "HD_TOOL", (
            Sig("RQST_PGN", 0, 24, comment="requested PGN (65235 = DM11)", na=False),
        ), "J1939-21 Request, to the diagnosis ECU", da=SA_ECU, cycle_ms=None, dlc=3),
    ]
    return plant + ecu + tool


def _num(x: float) -> str:
    return repr(float(x)) if x != int(x) or abs(x) >= 1e15 else str(int(x))


def _sig_line(s: Sig, receivers: str) -> str:
    raw_max = _n_max(s.length) if s.na else (1 << s.length) - 1
    lo = s.offset
    hi = s.offset + raw_max * s.scale
    return (f' SG_ {s.name} : {s.start}|{s.length}@1+ ({_num(s.scale)},{_num(s.offset)}) '
            f'[{_num(round(lo, 9))}|{_num(round(hi, 9))}] "{s.unit}" {receivers}')


def render() -> str:
    """The DBC text."""
    msgs = messages()
    nodes = ("HD_PLANT", "HD_ECU", "HD_TOOL")
    lines = [
        'VERSION "hybridiag 1"', "", "NS_ :", "", "BS_:", "",
        "BU_: " + " ".join(nodes), "",
    ]
    for m in msgs:
        receivers = "HD_ECU" if m.sender != "HD_ECU" else "HD_PLANT,HD_TOOL"
        lines.append(f"BO_ {m.frame_id | 0x80000000} {m.name}: {m.dlc} {m.sender}")
        lines.extend(_sig_line(s, receivers) for s in m.signals)
        lines.append("")
    lines.append(f'CM_ "hybridiag CAN matrix: SAE J1939, 29-bit ids, {BITRATE // 1000} kbit/s. '
                 'Generated by hybridiag.can.dbcgen; see docs/can.md.";')
    for m in msgs:
        lines.append(f'CM_ BO_ {m.frame_id | 0x80000000} "{m.comment}";')
        for s in m.signals:
            if s.comment:
                lines.append(f'CM_ SG_ {m.frame_id | 0x80000000} {s.name} "{s.comment}";')
    lines += [
        'BA_DEF_ BO_ "GenMsgCycleTime" FLOAT 0 3600000;',
        'BA_DEF_ BO_ "VFrameFormat" ENUM "StandardCAN","ExtendedCAN","reserved","J1939PG";',
        'BA_DEF_ BO_ "GenMsgSendType" ENUM "Cyclic","NotUsed","IfActive","OnEvent";',
        'BA_DEF_ SG_ "SPN" INT 0 524287;',
        'BA_DEF_ "ProtocolType" STRING ;',
        'BA_DEF_ "Baudrate" INT 0 1000000;',
        'BA_DEF_DEF_ "GenMsgCycleTime" 0;',
        'BA_DEF_DEF_ "VFrameFormat" "J1939PG";',
        'BA_DEF_DEF_ "GenMsgSendType" "Cyclic";',
        'BA_DEF_DEF_ "SPN" 0;',
        'BA_DEF_DEF_ "ProtocolType" "";',
        'BA_DEF_DEF_ "Baudrate" 500000;',
        'BA_ "ProtocolType" "J1939";',
        f'BA_ "Baudrate" {BITRATE};',
    ]
    for m in msgs:
        fid = m.frame_id | 0x80000000
        lines.append(f'BA_ "VFrameFormat" BO_ {fid} 3;')
        if m.cycle_ms is not None:
            lines.append(f'BA_ "GenMsgCycleTime" BO_ {fid} {_num(m.cycle_ms)};')
        else:
            lines.append(f'BA_ "GenMsgSendType" BO_ {fid} 3;')
        for s in m.signals:
            if s.spn is not None:
                lines.append(f'BA_ "SPN" SG_ {fid} {s.name} {s.spn};')
    for m in msgs:
        for s in m.signals:
            if s.choices:
                vals = " ".join(f'{v} "{t}"' for v, t in s.choices)
                lines.append(f"VAL_ {m.frame_id | 0x80000000} {s.name} {vals} ;")
    return "\n".join(lines) + "\n"


def dbc_path() -> Path:
    return Path(str(resources.files("hybridiag.dbc") / "hybridiag.dbc"))


def main() -> int:
    path = Path(sys.argv[1]) if len(sys.argv) > 1 else dbc_path()
    path.write_text(render())
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
