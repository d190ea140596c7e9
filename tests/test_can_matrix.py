"""The CAN matrix as the C table: generated C up to date, and equal to the run-time table."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from tool_modules import load_tool

from hybridiag import _hdcore
from hybridiag.can import codec as cd
from hybridiag.can import frames as fr
from hybridiag.can import matrix
from hybridiag.errors import InputError

ROOT = Path(__file__).resolve().parent.parent


def test_generated_can_table_is_up_to_date(tmp_path):
    for f in load_tool("gen_can").generate(tmp_path):
        assert f.read_text() == (ROOT / "csrc" / f.name).read_text(), \
            f"csrc/{f.name} is stale: run tools/gen_can.py"


def test_run_time_table_equals_the_generated_one_field_for_field():
    ffi, lib = _hdcore.ffi, _hdcore.lib
    mx = matrix.fill(ffi, cd.Codec.default())
    gen = lib.hd_can_default_ptr()
    assert (mx.n_msg, mx.n_sig) == (gen.n_msg, gen.n_sig)
    for i in range(mx.n_msg):
        a, b = mx.msg[i], gen.msg[i]
        assert (a.pgn, a.dlc, a.cnt_start, a.crc_start, a.input, a.sig0, a.nsig) == \
            (b.pgn, b.dlc, b.cnt_start, b.crc_start, b.input, b.sig0, b.nsig)
    for i in range(mx.n_sig):
        a, b = mx.sig[i], gen.sig[i]
        assert (a.scale, a.offset, a.raw_max, a.start, a.length, a.slot) == \
            (b.scale, b.offset, b.raw_max, b.start, b.length, b.slot)
    assert lib.hd_can_check(gen) == 0


def test_slots_of_the_diagnosis_inputs_are_the_fields_of_hd_input():
    from hybridiag.signals import DIAG_INPUTS

    assert matrix.slot_names(cd.Codec.default())[: len(DIAG_INPUTS)] == list(DIAG_INPUTS)


def test_c_decode_agrees_with_the_numpy_codec_on_every_frame():
    ffi, lib = _hdcore.ffi, _hdcore.lib
    codec = cd.Codec.default()
    mx = matrix.fill(ffi, codec)
    rng = np.random.default_rng(4)
    f = fr.empty(4000)
    ids = [m.frame_id for m in codec.messages] + [0x18FEF1AA, 0x123]
    f["id"] = rng.choice(ids, len(f))
    f["ext"] = rng.choice([0, 1, 1, 1], len(f))
    f["dlc"] = rng.choice([3, 8, 8, 8], len(f))
    f["flags"] = rng.choice([0, 0, 0, fr.FLAG_ERROR], len(f))
    f["data"] = rng.integers(0, 256, (len(f), 8))
    # half of the proprietary frames with a correct checksum
    for m in codec.messages:
        if m.crc is None:
            continue
        sel = np.flatnonzero(f["id"] == m.frame_id)[::2]
        u = np.ascontiguousarray(f["data"][sel]).view("<u8").reshape(-1)
        u &= ~(np.uint64(0xF) << np.uint64(m.crc.start))
        u |= cd.checksum(u, m.pgn) << np.uint64(m.crc.start)
        f["data"][sel] = u.view(np.uint8).reshape(-1, 8)
    dec = codec.decode(f)
    names = matrix.signal_names(codec)
    table = matrix.rows(codec)
    by_name = {r.name: r for r in table}
    cf = ffi.from_buffer("hd_can_frame[]", f)
    msg, cnt, u = ffi.new("int32_t *"), ffi.new("int32_t *"), ffi.new("uint64_t *")
    v = ffi.new("double *")
    pos = {i: {int(p): q for q, p in enumerate(dec.pos.get(i, []))} for i in range(len(codec.messages))}
    n_ok = 0
    for i in range(len(f)):
        st = lib.hd_can_classify(mx, cf + i, msg, u, cnt)
        assert st == dec.status[i], i
        if st != cd.OK:
            continue
        n_ok += 1
        row = table[msg[0]]
        m = codec.by_name[row.name]
        q = pos[m.index][i]
        sig0 = mx.msg[msg[0]].sig0
        for k, s in enumerate(by_name[row.name].sigs):
            ok = lib.hd_can_signal_value(mx.sig + sig0 + k, u[0], v)
            want = dec.values[m.index][s[0]][q]
            assert names[sig0 + k] == s[0]
            assert (not ok and np.isnan(want)) or (ok and v[0] == want), (row.name, s[0])
        if m.counter is not None:
            assert cnt[0] == dec.counter[m.index][q]
    assert n_ok > 500


def test_a_dbc_too_large_for_the_c_table_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(matrix, "MAX_SLOT", 3)
    with pytest.raises(InputError, match="the C table holds at most"):
        matrix.rows(cd.Codec.default())
