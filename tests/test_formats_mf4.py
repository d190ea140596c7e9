"""The raw MDF 4 block reader (hybridiag.formats.mf4_blocks) against python-can's MF4Reader
(asammdf underneath) on files written by python-can, by asammdf directly, by
``hybridiag sim --out x.mf4``, and on files re-blocked by hand the way other writers
block them; frames bit for bit, times included. What the reader does not take goes to
asammdf with the reason in the report; damage is one line, never a traceback."""

from __future__ import annotations

import datetime
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("asammdf", reason="asammdf is in the mdf and dev extras")

import can  # noqa: E402

from hybridiag.errors import InputError  # noqa: E402
from hybridiag.formats import mf4  # noqa: E402
from hybridiag.formats.mf4_blocks import Mdf4  # noqa: E402
from hybridiag.formats.registry import read_all  # noqa: E402
from hybridiag.formats.report import ReadReport  # noqa: E402
from hybridiag.formats.writers import frames_equal, to_messages  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from test_replay_readers import python_can_frames, synthetic  # noqa: E402


def python_can_file(frames, path, compression=2):
    with can.MF4Writer(str(path), compression_level=compression) as w:
        for msg in to_messages(frames):
            w.on_message_received(msg)
    return path


def asammdf_file(frames, path, dtype, compression, start=None, kind="CAN_DataFrame", garbage=False,
                 version="4.10", invalid=None):
    """Bus logging written with asammdf's own API: one structure group of ``dtype``
    (``garbage``: random bytes past each frame's DataLength, which a reader must drop)."""
    from asammdf import MDF, Signal
    from asammdf.blocks.v4_blocks import SourceInformation
    from asammdf.blocks.v4_constants import BUS_TYPE_CAN, SOURCE_BUS

    start = start or datetime.datetime(2026, 3, 1, 12, 0, 0, 250_000,
                                       tzinfo=datetime.timezone(datetime.timedelta(hours=2)))
    rec = np.zeros(frames.size, dtype=dtype)
    names = dtype.names
    for field, value in (("ID", frames["id"]), ("IDE", frames["ext"]), ("BusChannel", frames["channel"]),
                         ("DataLength", frames["dlc"]), ("DLC", frames["dlc"])):
        if f"{kind}.{field}" in names:
            rec[f"{kind}.{field}"] = value
    if f"{kind}.DataBytes" in names:
        width = rec[f"{kind}.DataBytes"].shape[1]
        if garbage:
            rec[f"{kind}.DataBytes"] = np.random.default_rng(5).integers(1, 256, (frames.size, width))
        rec[f"{kind}.DataBytes"][:, :min(8, width)] = frames["data"][:, :width]
        if garbage:  # a length past the field's width too
            rec[f"{kind}.DataLength"][::97] = width + 3
    if f"{kind}.Dir" in names and rec[f"{kind}.Dir"].dtype.kind == "S":
        rec[f"{kind}.Dir"] = b"Rx"
    with MDF(version=version) as mdf:
        mdf.header.start_time = start
        t = frames["t"] - frames["t"][0] + 0.001
        mdf.append(Signal(name=kind, samples=rec, timestamps=t, invalidation_bits=invalid,
                          source=SourceInformation(source_type=SOURCE_BUS, bus_type=BUS_TYPE_CAN)))
        mdf.save(path, compression=compression, overwrite=True)
    return path


def ours(path) -> tuple[np.ndarray, ReadReport]:
    report = ReadReport(str(path))
    return read_all(path, report), report


def assert_raw_equals_python_can(path):
    got, report = ours(path)
    ref = python_can_frames(path)
    assert report.note is None, report.note  # read by the block reader, not asammdf
    assert report.error is None and report.n_skipped == 0
    assert got.size == ref.size
    assert frames_equal(got, ref)
    return got


@pytest.mark.parametrize("compression", [0, 1, 2])
def test_python_can_writer_bit_for_bit(tmp_path, compression):
    frames = synthetic(3000)  # both id kinds, every length, a remote and an error frame
    path = python_can_file(frames, tmp_path / "pc.mf4", compression)
    got = assert_raw_equals_python_can(path)
    assert np.array_equal(got["id"], frames["id"]) and np.array_equal(got["data"], frames["data"])


@pytest.mark.parametrize(("version", "compression"), [("4.10", 0), ("4.20", 2)])
def test_asammdf_writer_python_can_layout(tmp_path, version, compression):
    """python-can's record layout, 60 000 frames: more than one data block (a DL list;
    an HL header over it when compressed)."""
    from can.io.mf4 import STD_DTYPE

    frames = synthetic(60_000, special=False)
    path = asammdf_file(frames, tmp_path / "a.mf4", STD_DTYPE, compression, version=version)
    with Mdf4(str(path)) as f:
        assert len(list(f._data_blocks(f.groups[0].data))) >= 2
    assert_raw_equals_python_can(path)


@pytest.mark.parametrize("compression", [0, 2])
def test_records_marked_invalid_are_dropped_as_asammdf_drops_them(tmp_path, compression):
    """Invalidation bits: python-can (asammdf's get) leaves out the records whose
    structure is marked invalid, and so does the block reader."""
    from can.io.mf4 import STD_DTYPE

    frames = synthetic(3000, special=False)
    invalid = np.zeros(frames.size, bool)
    invalid[::7] = True
    path = asammdf_file(frames, tmp_path / "i.mf4", STD_DTYPE, compression, invalid=invalid)
    got = assert_raw_equals_python_can(path)
    assert got.size == (~invalid).sum()


@pytest.mark.parametrize("compression", [0, 2])
def test_asammdf_writer_other_layout(tmp_path, compression):
    """Fields in another order and size, 8 data bytes, no IDE (python-can then says
    extended), a 16-bit bus channel, the direction as text."""
    dtype = np.dtype([("CAN_DataFrame.DataBytes", "(8,)u1"), ("CAN_DataFrame.Dir", "S2"),
                      ("CAN_DataFrame.BusChannel", "<u2"), ("CAN_DataFrame.ID", "<u4"),
                      ("CAN_DataFrame.DataLength", "<u1")])
    frames = synthetic(2000, special=False)
    path = asammdf_file(frames, tmp_path / "b.mf4", dtype, compression)
    got = assert_raw_equals_python_can(path)
    assert (got["ext"] == 1).all()


@pytest.mark.parametrize("width", [4, 8, 64])
def test_bytes_past_the_length_are_dropped(tmp_path, width):
    """Random bytes past DataLength (and DataLength past the field) in the file: frames
    as python-can makes them, data zero past the length."""
    dtype = np.dtype([("CAN_DataFrame.ID", "<u4"), ("CAN_DataFrame.IDE", "u1"),
                      ("CAN_DataFrame.DataLength", "u1"), ("CAN_DataFrame.DataBytes", f"({width},)u1")])
    frames = synthetic(1500, special=False)
    path = asammdf_file(frames, tmp_path / "g.mf4", dtype, 2, garbage=True)
    got = assert_raw_equals_python_can(path)
    past = np.arange(8)[None, :] >= np.minimum(got["dlc"], 8)[:, None]
    assert (got["data"][past] == 0).all() and (got["dlc"][::97] == width).all()


def test_local_time_header_in_another_time_zone(tmp_path, monkeypatch):
    """python-can writes a local-time header (naive datetime) and reads it back as local
    time of the reading machine: both readers agree whatever the zone."""
    import time

    path = python_can_file(synthetic(500), tmp_path / "tz.mf4")
    monkeypatch.setenv("TZ", "America/New_York")
    time.tzset()
    try:
        assert_raw_equals_python_can(path)
    finally:
        monkeypatch.undo()
        time.tzset()


def test_sim_out_mf4(tmp_path):
    out = tmp_path / "drive.mf4"
    r = subprocess.run([sys.executable, "-m", "hybridiag", "sim", "--cycle", "ftp75", "--duration", "10",
                        "--seed", "3", "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    got = assert_raw_equals_python_can(out)
    assert got.size > 500


# --- files blocked by hand as other writers block them -------------------------------

def _block(bid: bytes, links: list[int], data: bytes) -> bytes:
    body = struct.pack("<4s4xQQ", bid, 24 + 8 * len(links) + len(data), len(links))
    body += struct.pack(f"<{len(links)}Q", *links) + data
    return body + b"\0" * (-len(body) % 8)


def _data_group(buf: bytearray) -> tuple[int, int, int]:
    """(address of the first DG, of its CG, its records as one DT's bytes) of an
    uncompressed python-can file."""
    hd_links = struct.unpack_from("<6Q", buf, 64 + 24)
    dg = hd_links[0]
    dg_links = struct.unpack_from("<4Q", buf, dg + 24)
    dt = dg_links[2]
    assert buf[dt:dt + 4] == b"##DT"
    length = struct.unpack_from("<Q", buf, dt + 8)[0]
    return dg, dg_links[1], bytes(buf[dt + 24:dt + length])


def _append(buf: bytearray, blocks: list[bytes]) -> list[int]:
    """Append ``blocks`` 8-byte aligned; their addresses."""
    buf += b"\0" * (-len(buf) % 8)
    addr = []
    for b in blocks:
        addr.append(len(buf))
        buf += b
    return addr


def _relink(buf: bytearray, dg: int, blocks: list[bytes], top: int) -> tuple[bytearray, list[int]]:
    """Append ``blocks`` and point the DG's data link at block ``top``."""
    addr = _append(buf, blocks)
    struct.pack_into("<Q", buf, dg + 24 + 16, addr[top])
    return buf, addr


def _dz(raw: bytes, param: int) -> bytes:
    """A transposed-deflate DZ block of ``raw`` with row width ``param``."""
    lines = len(raw) // param
    a = np.frombuffer(raw[:lines * param], np.uint8).reshape(lines, param).T.tobytes()
    z = zlib.compress(a + raw[lines * param:])
    return _block(b"##DZ", [], struct.pack("<2sBxIQQ", b"DT", 1, param, len(raw), len(z)) + z)


@pytest.mark.parametrize("layout", ["dl-mid-record", "dz-other-width", "record-id"])
def test_blocks_as_other_writers_lay_them(tmp_path, layout):
    """A DL list cut in the middle of a record, DZ blocks transposed with a width that is
    not the record size (rows left over), and a data group with a record id: asammdf
    reads each, and the block reader gives python-can's frames from it."""
    frames = synthetic(1500, special=False)
    src = python_can_file(frames, tmp_path / "src.mf4", compression=0)
    buf = bytearray(src.read_bytes())
    dg, cg, raw = _data_group(buf)
    if layout == "dl-mid-record":
        cut = [0, 1001, 50_007, len(raw)]
        dts = [_block(b"##DT", [], raw[a:b]) for a, b in zip(cut, cut[1:])]
        # the DL's links are patched after the DTs have addresses
        buf, addr = _relink(buf, dg, dts + [_block(b"##DL", [0, 0, 0, 0],
                                                   struct.pack("<BxxxI3Q", 0, 3, *cut[:3]))], 3)
        struct.pack_into("<3Q", buf, addr[3] + 24 + 8, *addr[:3])
    elif layout == "dz-other-width":
        half = len(raw) // 2 + 5
        blocks = [_dz(raw[:half], 7), _dz(raw[half:], 84 * 3)]
        buf, addr = _relink(buf, dg, blocks + [_block(b"##DL", [0, 0, 0],
                                                      struct.pack("<BxxxI2Q", 0, 2, 0, half))], 2)
        struct.pack_into("<2Q", buf, addr[2] + 24 + 8, *addr[:2])
    else:
        stride = 84
        rec = np.frombuffer(raw, np.uint8).reshape(-1, stride)
        with_id = np.hstack([np.full((rec.shape[0], 1), 3, np.uint8), rec]).tobytes()
        buf, _ = _relink(buf, dg, [_block(b"##DT", [], with_id)], 0)
        buf[dg + 24 + 32] = 1                        # dg_rec_id_size
        struct.pack_into("<Q", buf, cg + 24 + 6 * 8, 3)  # cg_record_id
    path = tmp_path / f"{layout}.mf4"
    path.write_bytes(bytes(buf))
    got = assert_raw_equals_python_can(path)
    assert got.size == frames.size


def test_groups_out_of_time_order_merge_as_python_can_merges(tmp_path):
    """Several groups (data, error, remote frames) are merged as python-can's heapq.merge
    merges them, also when a group's own times go backwards."""
    frames = synthetic(1000)  # with an error and a remote frame: three groups
    src = python_can_file(frames, tmp_path / "src.mf4", compression=0)
    buf = bytearray(src.read_bytes())
    dg, _, raw = _data_group(buf)
    dt = struct.unpack_from("<4Q", buf, dg + 24)[2] + 24
    for rec, t in ((5, 0.0), (400, 1e9), (401, -3.0)):  # record times at byte 0
        struct.pack_into("<d", buf, dt + 84 * rec, t)
    path = tmp_path / "order.mf4"
    path.write_bytes(bytes(buf))
    got = assert_raw_equals_python_can(path)
    assert not np.all(np.diff(got["t"]) >= 0)


# --- what goes to asammdf, and damage -------------------------------------------------

def test_unfinalized_file_goes_to_asammdf_with_the_reason(tmp_path):
    frames = synthetic(800)
    path = python_can_file(frames, tmp_path / "u.mf4")
    buf = bytearray(path.read_bytes())
    struct.pack_into("<H", buf, 60, 1)  # id_unfin_flags: a logger that did not finalize
    path.write_bytes(bytes(buf))
    got, report = ours(path)
    assert report.note == "read through asammdf (unfinalized MDF file)"
    assert frames_equal(got, python_can_frames(path))


def test_unsupported_conversion_goes_to_asammdf(tmp_path):
    """A group this reader does not take (here: a value-to-text table on the time
    channel's place, i.e. a conversion other than linear) is read by asammdf instead."""
    frames = synthetic(400, special=False)
    path = python_can_file(frames, tmp_path / "c.mf4", compression=0)
    buf = bytearray(path.read_bytes())
    dg, cg, _ = _data_group(buf)
    time_cn = struct.unpack_from("<Q", buf, cg + 24 + 8)[0]
    # a rational conversion (type 2) that is the identity: P2 = P6 = 1
    cc = _block(b"##CC", [0, 0, 0, 0], struct.pack("<BBHHHdd6d", 2, 0, 0, 0, 6, 0.0, 0.0,
                                                   0.0, 1.0, 0.0, 0.0, 0.0, 1.0))
    addr = _append(buf, [cc])
    struct.pack_into("<Q", buf, time_cn + 24 + 4 * 8, addr[0])  # cn_cc_conversion
    path.write_bytes(bytes(buf))
    got, report = ours(path)
    assert report.note and "conversion type 2" in report.note
    assert frames_equal(got, python_can_frames(path))


def _mutants(data: bytes, seed: int = 7):
    rng = np.random.default_rng(seed)
    n = len(data)
    for cut in sorted({64, 200, n // 3, n // 2, n - 700, n - 100, n - 1}):
        yield f"truncated at {cut}", data[:cut]
    for _ in range(24):
        b = bytearray(data)
        for i in rng.integers(0, n, 3):
            b[i] ^= 1 << int(rng.integers(0, 8))
        yield "bits flipped", bytes(b)


def test_damaged_files_are_one_line_or_a_prefix(tmp_path):
    """Truncated and bit-flipped files: a one-line InputError, or frames with the damage
    reported; a frame delivered from a truncated file is one of the intact file's."""
    frames = synthetic(3000, special=False)
    src = python_can_file(frames, tmp_path / "ok.mf4")
    intact, _ = ours(src)
    for i, (what, data) in enumerate(_mutants(src.read_bytes())):
        path = tmp_path / f"m{i}.mf4"
        path.write_bytes(data)
        try:
            got, report = ours(path)
        except InputError as e:
            assert "\n" not in str(e), what
            continue
        if what.startswith("truncated"):
            assert frames_equal(got, intact[:got.size]), what


def test_a_damaged_block_keeps_the_frames_before_it(tmp_path):
    """Bits flipped in the second of two DZ blocks: the first block's frames are
    delivered, the damage is reported where reading stopped."""
    from can.io.mf4 import STD_DTYPE

    frames = synthetic(60_000, special=False)
    path = asammdf_file(frames, tmp_path / "a.mf4", STD_DTYPE, 2)
    intact, _ = ours(path)
    with Mdf4(str(path)) as f:
        blocks = list(f._data_blocks(f.groups[0].data))
    assert len(blocks) == 2
    buf = bytearray(path.read_bytes())
    second = blocks[1][1] + 24  # the compressed bytes after the DZ header
    for i in range(200, 240):
        buf[second + i] ^= 0x5A
    path.write_bytes(bytes(buf))
    got, report = ours(path)
    assert report.error and "damaged MDF data" in report.error and "DZ block" in report.error
    assert 0 < got.size < intact.size
    assert frames_equal(got, intact[:got.size])


def test_no_asammdf_import_on_the_raw_path(tmp_path):
    path = python_can_file(synthetic(200), tmp_path / "x.mf4")
    code = ("import sys\nfrom hybridiag.formats.registry import read_all\n"
            f"read_all({str(path)!r})\nprint('asammdf' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False"


def test_asammdf_path_reads_what_the_block_reader_reads(tmp_path):
    """The fallback and the block reader make the same frames from one file."""
    path = python_can_file(synthetic(1200), tmp_path / "same.mf4", compression=1)
    a, _ = ours(path)
    b = np.concatenate(list(mf4._read_asammdf(str(path), ReadReport(str(path)))))
    assert frames_equal(a, b)


def _both_ways(path, monkeypatch):
    """The frames (or the damage) of a file read by the C records reader and by numpy."""
    got = []
    for use_c in (True, False):
        monkeypatch.setattr(mf4, "USE_C", use_c)
        got.append(ours(path))
    monkeypatch.undo()
    return got


def test_c_records_reader_is_numpys_bit_for_bit(tmp_path, monkeypatch):
    """hybridiag/_ext/hd_mf4.c makes the frames mf4._frames makes, byte for byte, on the
    layouts above: python-can's three groups, other field orders and sizes, bytes past
    the length, invalidation bits, transposed blocks of other widths, record ids, and a
    record id of another group (the same damage, the same frames before it)."""
    from can.io.mf4 import STD_DTYPE

    assert mf4._cparse.lib is not None, "make ext builds the extension"
    frames = synthetic(3000)
    files = [python_can_file(frames, tmp_path / "pc.mf4", 2)]
    for width in (4, 64):
        dtype = np.dtype([("CAN_DataFrame.ID", "<u4"), ("CAN_DataFrame.IDE", "u1"),
                          ("CAN_DataFrame.DataLength", "u1"),
                          ("CAN_DataFrame.DataBytes", f"({width},)u1")])
        files.append(asammdf_file(synthetic(1500, special=False), tmp_path / f"g{width}.mf4",
                                  dtype, 2, garbage=True))
    dtype = np.dtype([("CAN_DataFrame.DataBytes", "(8,)u1"), ("CAN_DataFrame.Dir", "S2"),
                      ("CAN_DataFrame.BusChannel", "<u2"), ("CAN_DataFrame.ID", "<u4"),
                      ("CAN_DataFrame.DataLength", "<u2")])
    files.append(asammdf_file(synthetic(2000, special=False), tmp_path / "o.mf4", dtype, 0))
    invalid = np.zeros(4000, bool)
    invalid[::7] = True
    files.append(asammdf_file(synthetic(4000, special=False), tmp_path / "i.mf4", STD_DTYPE, 2,
                              invalid=invalid))
    src = python_can_file(synthetic(1500, special=False), tmp_path / "src.mf4", compression=0)
    buf = bytearray(src.read_bytes())
    dg, cg, raw = _data_group(buf)
    half = len(raw) // 2 + 5
    blocks = [_dz(raw[:half], 7), _dz(raw[half:], 84 * 3)]
    dz, addr = _relink(bytearray(buf), dg, blocks + [_block(b"##DL", [0, 0, 0],
                                                           struct.pack("<BxxxI2Q", 0, 2, 0, half))], 2)
    struct.pack_into("<2Q", dz, addr[2] + 24 + 8, *addr[:2])
    (tmp_path / "dz.mf4").write_bytes(bytes(dz))
    files.append(tmp_path / "dz.mf4")
    rec = np.frombuffer(raw, np.uint8).reshape(-1, 84)
    ids = np.full((rec.shape[0], 1), 3, np.uint8)
    for name, other in (("rid.mf4", None), ("rid_bad.mf4", 700)):
        if other is not None:
            ids[other] = 4
        b, _ = _relink(bytearray(buf), dg, [_block(b"##DT", [], np.hstack([ids, rec]).tobytes())], 0)
        b[dg + 24 + 32] = 1
        struct.pack_into("<Q", b, cg + 24 + 6 * 8, 3)
        (tmp_path / name).write_bytes(bytes(b))
        files.append(tmp_path / name)
    for path in files:
        (c, rc), (n, rn) = _both_ways(path, monkeypatch)
        assert c.tobytes() == n.tobytes(), path.name
        assert (rc.note, rc.error, rc.n_skipped) == (rn.note, rn.error, rn.n_skipped), path.name
    assert rc.error and "records of another group" in rc.error and c.size == 0
