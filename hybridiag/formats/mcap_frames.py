"""CAN frames from MCAP: the project's batch channel and ROS 2 can_msgs/msg/Frame.

Read with mcap's streaming reader (CRCs checked), so a truncated or corrupted file
delivers every message before the damage and reports where it stopped. Channels of
other schemas (results, decoded signals) are ignored; the schemas are documented in
:mod:`hybridiag.formats.mcap_schema`. A file with both conventions is read from the
batch channel (ROS 2 frames seen after it are counted as skipped, not replayed twice).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from hybridiag.can.frames import FRAME_DTYPE
from hybridiag.errors import InputError

from . import mcap_schema as ms
from .report import ReadReport

ROS2_BATCH = 50_000


def read(path: str, report: ReadReport) -> Iterator[np.ndarray]:
    from mcap.exceptions import InvalidMagic, McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    report.format = "mcap"
    schemas: dict[int, Schema] = {}
    kind: dict[int, str] = {}  # channel id -> 'batch' | 'ros2' | 'other'
    ros: list[bytes] = []
    seen_any = False
    with open(path, "rb") as f:
        reader = StreamReader(f, validate_crcs=True)
        try:
            for rec in reader.records:
                seen_any = True
                if isinstance(rec, Message):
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
                    kind[rec.id] = _kind(rec, schemas.get(rec.schema_id), report)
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
