"""CAN frames from MCAP: the project's batch channel and ROS 2 can_msgs/msg/Frame.

Read with mcap's streaming reader (CRCs checked), so a truncated or corrupted file
delivers every message before the damage and reports where it stopped. Chunks are
taken whole from it, decompressed and CRC-checked as mcap does, and their message
records walked in C (hybridiag/_ext): a batch message is copied as it is, a ROS 2
frame (fixed CDR layout) decoded in place, with no Python object per message; Schema
and Channel records inside a chunk are read by mcap's own record parsers. Channels of
other schemas (results, decoded signals) are ignored; the schemas are documented in
:mod:`hybridiag.formats.mcap_schema`. A file with both conventions is read from the
batch channel (ROS 2 frames seen after it are counted as skipped, not replayed twice).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from hybridiag.can.frames import FRAME_DTYPE
from hybridiag.errors import InputError

from . import _cparse
from . import mcap_schema as ms
from .report import ReadReport

ROS2_BATCH = 50_000


def read(path: str, report: ReadReport) -> Iterator[np.ndarray]:
    from mcap.exceptions import InvalidMagic, McapError
    from mcap.records import Channel, Chunk, Message, Schema
    from mcap.stream_reader import StreamReader

    report.format = "mcap"
    schemas: dict[int, Schema] = {}
    kind: dict[int, str] = {}  # channel id -> 'batch' | 'ros2' | 'other'
    ros: list[bytes] = []
    seen_any = False
    bulk = _cparse.lib is not None
    kinds = np.zeros(1 << 16, dtype=np.uint8)  # channel id -> kind, for the C walk

    def on_channel(rec) -> None:
        kind[rec.id] = _kind(rec, schemas.get(rec.schema_id), report)
        has_batch = "batch" in kind.values()
        for cid, k in kind.items():
            kinds[cid] = {"batch": 1, "ros2": 3 if has_batch else 2}.get(k, 0)

    with open(path, "rb") as f:
        records = _records(f) if bulk else StreamReader(f, validate_crcs=True).records
        try:
            for rec in records:
                seen_any = True
                if isinstance(rec, Chunk):
                    if ros:  # keep file order
                        yield _ros(ros, report)
                        ros = []
                    yield from _chunk(rec, kinds, schemas, on_channel, report)
                elif isinstance(rec, Message):
                    k = kind.get(rec.channel_id, "other")
                    if k == "batch":
                        if len(rec.data) % FRAME_DTYPE.itemsize:
                            report.skip("batch messages of a wrong size", 1)
                            continue
                        yield np.frombuffer(rec.data, dtype=FRAME_DTYPE)
                    elif k == "ros2":
                        if "batch" in kind.values():
                            # the same frames twice would be replayed twice: batch wins
                            report.skip("ROS 2 frames beside the batch channel", 1)
                            continue
                        ros.append(rec.data)
                        if len(ros) >= ROS2_BATCH:
                            yield _ros(ros, report)
                            ros = []
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    on_channel(rec)
        except InvalidMagic:
            if not seen_any:
                raise InputError(f"{path}: not an MCAP file (bad magic)") from None
            report.error = "bad MCAP magic at the end (truncated file?)"
        except (McapError, ValueError, EOFError, OSError, KeyError) as e:
            msg = str(e) or type(e).__name__
            if not seen_any:
                raise InputError(f"{path}: not a readable MCAP file ({msg})") from None
            report.error = f"MCAP file damaged or truncated ({msg})"
        except Exception as e:  # noqa: BLE001 - zstd/lz4 errors of a damaged chunk
            report.error = f"MCAP file damaged ({type(e).__name__}: {e})"
    if ros:
        yield _ros(ros, report)
    if report.format == "mcap" and not any(v in ("batch", "ros2") for v in kind.values()):
        report.skip("MCAP channels without CAN frames", len(kind))


def _kind(ch, schema, report: ReadReport) -> str:
    if ch.message_encoding == ms.BATCH_ENCODING:
        return "batch"
    if schema is not None and schema.name == ms.ROS2_SCHEMA and ch.message_encoding == ms.ROS2_ENCODING:
        return "ros2"
    return "other"


def _ros(payloads: list[bytes], report: ReadReport) -> np.ndarray:
    frames, bad = ms.ros2_decode(payloads)
    report.skip("undecodable can_msgs/Frame messages", bad)
    return frames


LIMIT = 4 << 30  # the largest record mcap's reader accepts

try:  # libdeflate's CRC-32 (the deflate package, asammdf's): zlib's, ~4x as fast
    from deflate import crc32 as _crc32
except ImportError:  # pragma: no cover - without the mdf extra
    from zlib import crc32 as _crc32


def _records(f):
    """The records of an MCAP file as mcap's StreamReader gives them with
    ``emit_chunks=True, validate_crcs=True`` (same checks, same exceptions), without
    parsing the message indexes (one Python object per message: most of its time on a
    ROS 2 file): only the records needed here are parsed, by mcap's own parsers."""
    import io

    from mcap.data_stream import ReadDataStream
    from mcap.exceptions import InvalidMagic, RecordLengthLimitExceeded
    from mcap.opcode import Opcode
    from mcap.records import Channel, Chunk, DataEnd, Message, Schema
    from mcap.stream_reader import CRCValidationError

    magic = f.read(8)
    if magic != b"\x89MCAP0\r\n":
        raise InvalidMagic(tuple(magic))
    crc = _crc32(magic)
    while True:
        head = f.read(9)
        if len(head) < 9:
            raise EOFError("the file ends inside a record")
        op, length = head[0], int.from_bytes(head[1:], "little")
        if length > LIMIT:
            raise RecordLengthLimitExceeded(op, length, LIMIT)
        body = f.read(length)
        if len(body) < length:
            raise EOFError("the file ends inside a record")
        if op == Opcode.DATA_END:
            expect = DataEnd.read(ReadDataStream(io.BytesIO(body))).data_section_crc
            if expect not in (0, crc):
                raise CRCValidationError(expected=expect, actual=crc, record=None)
        crc = _crc32(body, _crc32(head, crc))
        if op == Opcode.CHUNK:
            yield Chunk.read(ReadDataStream(io.BytesIO(body)))
        elif op == Opcode.MESSAGE:
            yield Message.read(ReadDataStream(io.BytesIO(body)), length)
        elif op == Opcode.SCHEMA:
            yield Schema.read(ReadDataStream(io.BytesIO(body)))
        elif op == Opcode.CHANNEL:
            yield Channel.read(ReadDataStream(io.BytesIO(body)))
        elif op == Opcode.FOOTER:
            if f.read(8) != magic:
                raise InvalidMagic(())
            return


def _chunk(chunk, kinds: np.ndarray, schemas: dict, on_channel, report: ReadReport):
    """Frames of one chunk: decompressed and CRC-checked as mcap's reader does, the
    records walked in C; Schema and Channel records in it read by mcap's parsers."""
    import io

    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Schema
    from mcap.stream_reader import CRCValidationError, get_chunk_data_stream

    if chunk.compression in ("", "zstd", "lz4"):
        if chunk.compression == "lz4":
            import lz4.frame

            data = lz4.frame.decompress(chunk.data)
        elif chunk.compression == "zstd":
            import zstandard

            data = zstandard.decompress(chunk.data, chunk.uncompressed_size)
        else:
            data = chunk.data
        if chunk.uncompressed_crc != 0:
            crc = _crc32(data)
            if crc != chunk.uncompressed_crc:
                raise CRCValidationError(expected=chunk.uncompressed_crc, actual=crc, record=chunk)
    else:  # let mcap raise its own error for a compression it does not know
        stream, _ = get_chunk_data_stream(chunk, validate_crc=True)
        data = stream.read(chunk.uncompressed_size)
    pos = 0
    while True:
        frames, pos, counts = _cparse.mcap_chunk(data, pos, kinds)
        report.skip("batch messages of a wrong size", counts[0])
        report.skip("undecodable can_msgs/Frame messages", counts[1])
        report.skip("ROS 2 frames beside the batch channel", counts[2])
        if frames.size:
            yield frames
        if counts[3] == 0:
            return
        if counts[3] < 0:
            raise ValueError(f"a record overruns its chunk (at byte {pos} of the chunk)")
        length = int.from_bytes(data[pos + 1 : pos + 9], "little")
        body = ReadDataStream(io.BytesIO(data[pos + 9 : pos + 9 + length]))
        if counts[3] == 0x03:
            rec = Schema.read(body)
            schemas[rec.id] = rec
        else:
            on_channel(Channel.read(body))
        pos += 9 + length
