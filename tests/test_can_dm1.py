"""DM1 payloads and the J1939-21 BAM: packetisation, reassembly, errors, timeouts."""

from __future__ import annotations

import numpy as np
import pytest

from hybridiag.can import dm1
from hybridiag.can.codec import Codec


def test_dtc_mapping_is_manufacturer_range_and_unique():
    spns = [s for s, _ in dm1.FAULT_DTC.values()]
    assert len(set(spns)) == len(spns)
    assert all(520192 <= s <= 524287 for s in spns)
    assert dm1.FAULT_DTC["f_em_U_sens"][1] == 13 and dm1.FAULT_DTC["f_em_R"][1] == 31


def test_single_dtc_dm1_decodes_with_cantools():
    data = dm1.dm1_payload(("f_em_R",))
    assert len(data) == 8
    db = Codec.default().db
    d = db.get_message_by_name("DM1").decode(data, decode_choices=False)
    spn = d["DM1_SPN1_lo"] + (d["DM1_SPN1_hi"] << 16)
    assert (spn, d["DM1_FMI1"]) == dm1.FAULT_DTC["f_em_R"]
    assert d["DM1_AWL"] == 1 and d["DM1_OC1"] == 1
    assert dm1.parse_dm1(data).faults == ("f_em_R",)
    none = dm1.parse_dm1(dm1.dm1_payload(()))
    assert none.faults == () and not none.amber


def _run_bam(payload, t0=10.0):
    tx = dm1.BamSender()
    frames = [tx.start(dm1.PGN_DM1, payload, t0)]
    t = t0
    while tx.busy:
        t += 0.0125
        frames.append(tx.poll(t))
    return np.concatenate(frames)


@pytest.mark.parametrize("n", [2, 3, 8])
def test_bam_roundtrip_and_packet_spacing(n):
    faults = dm1.ALL_FAULTS[:n]
    payload = dm1.dm1_payload(faults)
    f = _run_bam(payload)
    assert f["data"][0][0] == 32 and f["data"][0][3] == len(f) - 1
    assert np.all(np.diff(f["t"][1:]) >= dm1.BAM_GAP - 1e-9) and f["t"][1] - f["t"][0] >= dm1.BAM_GAP - 1e-9
    assert list(f["data"][1:, 0]) == list(range(1, len(f)))
    got = dm1.dm1_timeline(f)
    assert len(got) == 1 and got[0].faults == faults and got[0].amber


def test_bam_sequence_error_and_timeout_abort():
    payload = dm1.dm1_payload(dm1.ALL_FAULTS[:3])  # 14 bytes, 2 packets
    f = _run_bam(payload)
    rx = dm1.BamReceiver()
    swapped = f[[0, 2, 1]]
    assert all(rx.feed(float(x["t"]), int(x["id"]), bytes(x["data"])) is None for x in swapped)
    assert rx.sequence_errors == 1
    late = f.copy()
    late["t"][2] += 1.0
    rx2 = dm1.BamReceiver()
    assert [rx2.feed(float(x["t"]), int(x["id"]), bytes(x["data"])) for x in late][-1] is None
    assert rx2.timeouts == 1
    rx3 = dm1.BamReceiver()          # a new announce restarts
    two = np.concatenate([f[:2], f])
    res = [rx3.feed(float(x["t"]), int(x["id"]), bytes(x["data"])) for x in two]
    assert rx3.restarts == 1 and res[-1] is not None and res[-1][2] == payload


def test_publisher_sends_on_change_and_once_a_second():
    p = dm1.Dm1Publisher()
    sent = []
    for k in range(400):
        t = k * 0.0125
        faults = () if k < 100 else (("f_em_R",) if k < 200 else ("f_em_R", "f_pe"))
        sent.append(p.update(faults, t))
    f = np.concatenate(sent)
    tl = dm1.dm1_timeline(f)
    ts = [d.t for d in tl]
    assert tl[0].faults == () and ts[0] == 0.0
    change = [d for d in tl if d.faults == ("f_em_R",)]
    assert change[0].t == pytest.approx(100 * 0.0125)
    assert tl[-1].faults == ("f_em_R", "f_pe")
    gaps = np.diff(ts)
    assert gaps.max() <= 1.0 + 0.11 and len(tl) >= 5
