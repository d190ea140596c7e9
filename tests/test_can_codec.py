"""Vectorised encode/decode against cantools, J1939 special values, bad frames."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hybridiag import signals as S
from hybridiag.can import codec as cd
from hybridiag.can import frames as fr


@pytest.fixture(scope="module")
def c():
    return cd.Codec.default()


def _table(n=400, seed=1):
    rng = np.random.default_rng(seed)
    df = pd.DataFrame({"t": np.arange(n) * cd.TS})
    for s in S.SENSORS:
        df[s] = rng.normal(50, 30, n)
    for s in ("U_em_ctrl", "T_em_req", "T_e_req", "ice_ctrl", "T_b_ctrl"):
        df[s] = rng.uniform(-500, 3000, n)
    df["T_b_ctrl"] = np.abs(df["T_b_ctrl"])
    for s in ("w_e_sens", "U_b_sens_a", "U_b_sens_b", "w_gb_sens"):  # ranges from 0 or -10
        df[s] = np.abs(df[s])
    df["gear"] = rng.integers(0, 13, n).astype(float)
    df["clutch_ped"] = rng.choice([0.0, 1.0], n)
    df["alpha"] = rng.uniform(-0.05, 0.05, n)
    df["soc_ctrl"] = rng.uniform(0.3, 0.8, n)
    df["m_f_r"] = np.linspace(0, 20, n)
    return df


def test_decode_matches_cantools_on_every_message(c):
    rng = np.random.default_rng(2)
    for m in c.messages:
        n = 300
        u = rng.integers(0, 2**63, n, dtype=np.uint64) * np.uint64(2) + rng.integers(0, 2, n, dtype=np.uint64)
        f = c.frames_of(m, u, np.arange(n) * 0.01)
        dec = c.decode(f)
        cm = c.db.get_message_by_name(m.name)
        for i in range(n):
            if dec.status[i] != cd.OK:
                assert dec.status[i] == cd.BAD_CRC and m.crc is not None
                continue
            ref = cm.decode(bytes(f["data"][i][: m.dlc]), decode_choices=False, scaling=True)
            k = int(np.searchsorted(dec.pos[m.index], i))
            for s in m.signals:
                mine = dec.values[m.index][s.name][k]
                raw = (int(u[i]) >> s.start) & ((1 << s.length) - 1)
                if raw > s.raw_max:
                    assert np.isnan(mine), (m.name, s.name, raw)
                else:
                    assert mine == pytest.approx(ref[s.name], rel=1e-12, abs=1e-12), (m.name, s.name)


def test_encode_roundtrip_within_half_a_quantum_and_cantools_agrees(c):
    df = _table()
    f = c.encode(df)
    dec = c.decode(f)
    assert (dec.status == cd.OK).all()
    for m in c.plant_messages():
        for s in m.signals:
            got = dec.values[m.index][s.name]
            assert np.max(np.abs(got - df[s.name].to_numpy())) <= s.scale / 2 * (1 + 1e-9) + 1e-12, s.name
    # cantools decodes what we encoded
    for i in range(0, len(f), 97):
        ref = c.db.decode_message(int(f["id"][i]), bytes(f["data"][i]))
        m = c.messages[c.lookup(f["id"][i:i + 1])[0]]
        k = int(np.searchsorted(dec.pos[m.index], i))
        for s in m.signals:
            assert dec.values[m.index][s.name][k] == pytest.approx(ref[s.name], abs=1e-9)


def test_frames_are_stamped_half_a_period_off_the_grid(c):
    df = _table(10)
    f = c.encode(df).reshape(10, -1)
    off = f["t"] - df["t"].to_numpy()[:, None]
    assert np.all(off >= cd.TS / 2 - 1e-12) and np.all(off < cd.TS - 1e-3)


def test_not_available_and_error_decode_to_nan_nan_encodes_to_not_available(c):
    m = c.by_name["HD_EM1"]
    df = pd.DataFrame({"t": [0.0, 0.0125], "I_em_sens": [np.nan, 1.0], "U_em_sens": [1.0, 1e9]})
    u = c.pack(m, {k: df[k].to_numpy() for k in ("I_em_sens", "U_em_sens")}, n=2)
    v = c.unpack(m, u)
    assert np.isnan(v["I_em_sens"][0]) and v["I_em_sens"][1] == pytest.approx(1.0)
    assert np.isnan(v["T_em_sens"]).all()                 # missing column = not available
    assert v["U_em_sens"][1] == pytest.approx(-1600 + 64255 * 0.05)  # saturates
    s = m.signal("I_em_sens")
    for raw in (0xFE00, 0xFEFF, 0xFB00, 0xFF00):        # error, reserved, not available
        uu = np.array([raw << s.start], dtype=np.uint64)
        assert np.isnan(c.unpack(m, uu)["I_em_sens"][0])


def test_lookup_ignores_priority_and_source_address(c):
    eec1 = c.by_name["EEC1"]
    ids = np.array([eec1.frame_id, (eec1.frame_id & ~0xFF) | 0x17, (eec1.frame_id & 0x03FFFFFF) | (6 << 26),
                    0x18FEF100, 0x123], dtype=np.uint32)
    got = c.lookup(ids, np.array([1, 1, 1, 1, 0]))
    assert list(got[:3]) == [eec1.index] * 3
    assert got[3] == -1 and got[4] == -1
    rq = c.by_name["RQST"]
    assert c.lookup(np.array([(rq.frame_id & ~0xFF00) | 0x2100]))[0] == rq.index  # other DA


def test_bad_frames_are_counted_never_raise(c):
    f = c.encode(_table(5))
    f["dlc"][1] = 5
    f["flags"][2] = fr.FLAG_ERROR
    f["id"][3] = 0x18FEF1AA
    f["data"][4][0] ^= 0x01     # HD_EM1 of sample 0: checksum no longer matches
    dec = c.decode(f)
    assert dec.status[1] == cd.BAD_DLC and dec.status[2] == cd.ERROR_FRAME
    assert dec.status[3] == cd.UNKNOWN_ID and dec.status[4] == cd.BAD_CRC
    garbage = fr.empty(1000)
    rng = np.random.default_rng(0)
    garbage["id"] = rng.integers(0, 2**29, 1000)
    garbage["ext"] = 1
    garbage["dlc"] = rng.integers(0, 16, 1000)
    garbage["data"] = rng.integers(0, 256, (1000, 8))
    c.decode(garbage)
    c.decode(fr.empty(0))
