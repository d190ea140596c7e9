"""SAE J1939 identifiers: addresses, PGNs and the 29-bit id arithmetic, in one place.

A 29-bit id is priority (3 bits) | data page (2 bits: EDP, DP) | PDU format PF (8) |
PDU specific PS (8) | source address SA (8) (J1939-21). For PDU1 PGNs (PF < 240) PS is
the destination address and not part of the PGN; for PDU2 (PF >= 240) it is the
group extension. Every function works on Python ints and on numpy arrays alike.
"""

from __future__ import annotations

import numpy as np

# Source addresses (J1939-81): engine #1 and transmission #1 are the standard ones; the
# simulated hybrid powertrain and the diagnosis ECU take addresses from the
# self-configurable range 128-247; the off-board tool #1 (0xF9) sends DM11.
SA_ENGINE = 0x00
SA_TRANSMISSION = 0x03
SA_PLANT = 0x90
SA_ECU = 0x8C
SA_TOOL = 0xF9
DA_GLOBAL = 0xFF

PGN_DM1 = 65226      # J1939-73 active diagnostic trouble codes
PGN_DM11 = 65235     # J1939-73 clear active DTCs
PGN_TPCM = 0xEC00    # J1939-21 transport protocol, connection management (BAM)
PGN_TPDT = 0xEB00    # J1939-21 transport protocol, data transfer
PGN_REQUEST = 0xEA00  # J1939-21 request

PDU2_MIN_PF = 240


def pf_of(frame_id):
    """PDU format of 29-bit ids."""
    return (frame_id >> 16) & 0xFF


def ps_of(frame_id):
    """PDU specific of 29-bit ids (destination address for PDU1, group extension for PDU2)."""
    return (frame_id >> 8) & 0xFF


def sa_of(frame_id):
    """Source address of 29-bit ids."""
    return frame_id & 0xFF


def pgn_of(frame_id):
    """PGN of 29-bit ids (as cantools.j1939.pgn_from_frame_id; vectorised on arrays)."""
    if isinstance(frame_id, np.ndarray):
        fid = frame_id.astype(np.uint32)
        pf = pf_of(fid)
        ge = np.where(pf >= PDU2_MIN_PF, ps_of(fid), 0)
        return (((fid >> 24) & 0x3) << 16 | pf << 8 | ge).astype(np.uint32)
    fid = int(frame_id)
    pf = pf_of(fid)
    return ((fid >> 24) & 0x3) << 16 | pf << 8 | (ps_of(fid) if pf >= PDU2_MIN_PF else 0)


def frame_id(priority: int, pgn: int, sa: int, da: int = DA_GLOBAL) -> int:
    """The 29-bit id of ``pgn`` sent by ``sa`` (to ``da`` when the PGN is PDU1)."""
    pf = (pgn >> 8) & 0xFF
    ps = pgn & 0xFF if pf >= PDU2_MIN_PF else da
    return (priority << 26) | (((pgn >> 16) & 0x3) << 24) | (pf << 16) | (ps << 8) | sa


def pgn_bytes(pgn: int) -> bytes:
    """A PGN as the 3 little-endian bytes that TP.CM and Request carry."""
    return bytes((pgn & 0xFF, (pgn >> 8) & 0xFF, (pgn >> 16) & 0xFF))
