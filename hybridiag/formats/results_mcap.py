"""MCAP output: CAN frames (batch or ROS 2 channel) and tables as JSON channels.

Tables (decoded signals, per-system verdicts) become one JSON message per sample with a
``jsonschema`` schema, which Foxglove plots with no extension: open the topic and pick
the fields (``/diag/ds1.Tn_ds1_t1``). Message times are the sample times ``t`` in ns,
so a results MCAP and the log it came from line up on one time axis.
"""

from __future__ import annotations

import json
import os

import numpy as np

from . import mcap_schema as ms


def _jsonschema(title: str, columns: dict[str, str]) -> bytes:
    props = {}
    for name, kind in columns.items():
        if kind == "b":
            props[name] = {"type": "boolean"}
        elif kind in "iu":
            props[name] = {"type": "integer"}
        elif kind == "f":
            props[name] = {"type": ["number", "null"]}
        else:
            props[name] = {"type": "string"}
    return json.dumps({"title": title, "type": "object", "properties": props}).encode()


class McapOut:
    """An MCAP file being written; use as a context manager."""

    # Small chunks: a chunk is what a truncated or corrupted file loses (~10k frames).
    CHUNK_BYTES = 256 << 10

    def __init__(self, path: str | os.PathLike, compression: str = "zstd") -> None:
        from mcap.writer import CompressionType, Writer

        kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}[compression]
        self._f = open(os.fspath(path), "wb")  # noqa: SIM115 - closed in close()
        self._w = Writer(self._f, compression=kind, chunk_size=self.CHUNK_BYTES)
        self._w.start(profile="", library="hybridiag")
        self._closed = False

    def __enter__(self) -> McapOut:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._w.finish()
            self._f.close()

    def frames(self, chunks, *, ros2: bool = False) -> int:
        """Write frame arrays; the batch channel by default, or ROS 2 can_msgs/Frame."""
        w = self._w
        if ros2:
            sid = w.register_schema(ms.ROS2_SCHEMA, ms.ROS2_SCHEMA_ENCODING, ms.ROS2_SCHEMA_DATA)
            cid = w.register_channel(ms.ROS2_TOPIC, ms.ROS2_ENCODING, sid)
        else:
            sid = w.register_schema(ms.BATCH_SCHEMA, ms.BATCH_ENCODING, ms.BATCH_SCHEMA_DATA)
            cid = w.register_channel(
                ms.BATCH_TOPIC, ms.BATCH_ENCODING, sid,
                metadata={"record_size": str(ms.FRAME_DTYPE.itemsize)},
            )
        n = 0
        for a in chunks:
            if a.size == 0:
                continue
            ns = np.maximum(np.round(a["t"] * 1e9), 0).astype(np.int64)
            if ros2:
                for payload, t_ns in zip(ms.ros2_encode(a), ns.tolist()):
                    w.add_message(cid, log_time=t_ns, data=payload, publish_time=t_ns)
            else:
                step = ms.BATCH_FRAMES_PER_MESSAGE
                for i in range(0, a.size, step):
                    part = np.ascontiguousarray(a[i : i + step])
                    w.add_message(
                        cid, log_time=int(ns[i]), data=part.tobytes(),
                        publish_time=int(ns[min(i + step, a.size) - 1]),
                    )
            n += a.size
        return n

    def channel(self, topic: str, df, *, title: str) -> int:
        """Register a JSON channel for rows shaped like ``df``; returns its id."""
        kinds = {c: df[c].dtype.kind for c in df.columns}
        sid = self._w.register_schema(title, "jsonschema", _jsonschema(title, kinds))
        return self._w.register_channel(topic, "json", sid)

    def rows(self, cid: int, df, *, t0: float = 0.0) -> int:
        """One JSON message per row of ``df`` (``t`` column, s; log time = t + t0)."""
        if df is None or len(df) == 0:
            return 0
        ns = np.maximum(np.round((df["t"].to_numpy(float) + t0) * 1e9), 0).astype(np.int64)
        text = df.to_json(orient="records", lines=True, double_precision=15)
        add = self._w.add_message
        for line, t_ns in zip(text.splitlines(), ns.tolist()):
            add(cid, log_time=t_ns, data=line.encode(), publish_time=t_ns)
        return len(df)

    def table(self, topic: str, df, *, title: str, t0: float = 0.0) -> int:
        """A whole table as one JSON channel."""
        if df is None or len(df) == 0:
            return 0
        return self.rows(self.channel(topic, df, title=title), df, t0=t0)
