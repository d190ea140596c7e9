"""MCAP output: CAN frames (batch or ROS 2 channel) and tables as JSON channels.

Tables (decoded signals, per-system verdicts) become one JSON message per sample with a
``jsonschema`` schema, which Foxglove and Lichtblick plot with no extension: open the
topic and pick the fields (``/diag/ds1.Tn_ds1_t1``). Their schema reader takes one
``type`` string per field, so a value that is missing (NaN: the test is invalid, the
signal not available) is left out of that message, never written as ``null`` or NaN;
the ``valid_*`` flags say why. Message times are the sample times ``t`` in ns, so a
results MCAP and the log it came from line up on one time axis; each channel numbers
its messages 0, 1, 2 ... (``sequence``).
"""

from __future__ import annotations

import json
import os
import re

import numpy as np

from . import mcap_schema as ms

# a field whose value is missing: dropped from the JSON line (``t`` comes first and is
# never missing, so every dropped field has a comma before it)
_NULL_FIELD = re.compile(r',"[^"\\]*":null(?=[,}])')


def _jsonschema(title: str, columns: dict[str, str]) -> bytes:
    props = {}
    for name, kind in columns.items():
        if kind == "b":
            props[name] = {"type": "boolean"}
        elif kind in "iu":
            props[name] = {"type": "integer"}
        elif kind == "f":
            props[name] = {"type": "number"}  # absent when missing (module docstring)
        else:
            props[name] = {"type": "string"}
    return json.dumps({"title": title, "type": "object", "properties": props}).encode()


LOG_TOPIC = "/diag/log"
# foxglove.Log as Foxglove's schema describes it (timestamp, level enum, message, name,
# file, line), written here as JSON schema; levels: 1 debug, 2 info, 3 warning, 4 error
LOG_LEVELS = {"UNKNOWN": 0, "DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5}
LOG_SCHEMA = json.dumps({
    "title": "foxglove.Log",
    "description": "A log message",
    "type": "object",
    "properties": {
        "timestamp": {"type": "object", "title": "time",
                      "properties": {"sec": {"type": "integer", "minimum": 0},
                                     "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}},
        "level": {"title": "foxglove.LogLevel",
                  "oneOf": [{"title": k, "const": v} for k, v in LOG_LEVELS.items()]},
        "message": {"type": "string"},
        "name": {"type": "string"},
        "file": {"type": "string"},
        "line": {"type": "integer", "minimum": 0},
    },
}).encode()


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
        self._seq: dict[int, int] = {}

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
        seq = 0
        for a in chunks:
            if a.size == 0:
                continue
            ns = np.maximum(np.round(a["t"] * 1e9), 0).astype(np.int64)
            if ros2:
                for payload, t_ns in zip(ms.ros2_encode(a), ns.tolist()):
                    w.add_message(cid, log_time=t_ns, data=payload, publish_time=t_ns, sequence=seq)
                    seq += 1
            else:
                step = ms.BATCH_FRAMES_PER_MESSAGE
                for i in range(0, a.size, step):
                    part = np.ascontiguousarray(a[i : i + step])
                    w.add_message(
                        cid, log_time=int(ns[i]), data=part.tobytes(),
                        publish_time=int(ns[min(i + step, a.size) - 1]), sequence=seq,
                    )
                    seq += 1
            n += a.size
        return n

    def metadata(self, name: str, values: dict) -> None:
        """An MCAP Metadata record (string keys and values)."""
        self._w.add_metadata(name, {str(k): str(v) for k, v in values.items()})

    def json_channel(self, topic: str, title: str, schema: bytes) -> int:
        sid = self._w.register_schema(title, "jsonschema", schema)
        return self._w.register_channel(topic, "json", sid)

    def message(self, cid: int, t_ns: int, obj: dict) -> None:
        """One JSON message (strict JSON: a NaN or inf is refused, not written)."""
        seq = self._seq.get(cid, 0)
        self._seq[cid] = seq + 1
        data = json.dumps(obj, allow_nan=False, separators=(",", ":")).encode()
        self._w.add_message(cid, log_time=t_ns, data=data, publish_time=t_ns, sequence=seq)

    def channel(self, topic: str, df, *, title: str) -> int:
        """Register a JSON channel for rows shaped like ``df``; returns its id."""
        kinds = {c: df[c].dtype.kind for c in df.columns}
        return self.json_channel(topic, title, _jsonschema(title, kinds))

    def rows(self, cid: int, df, *, t0: float = 0.0) -> int:
        """One JSON message per row of ``df`` (``t`` column, s; log time = t + t0)."""
        if df is None or len(df) == 0:
            return 0
        ns = np.maximum(np.round((df["t"].to_numpy(float) + t0) * 1e9), 0).astype(np.int64)
        # pandas writes NaN and inf as null: those fields are dropped (module docstring)
        text = _NULL_FIELD.sub("", df.to_json(orient="records", lines=True, double_precision=15))
        add = self._w.add_message
        seq = self._seq.get(cid, 0)
        for line, t_ns in zip(text.splitlines(), ns.tolist()):
            add(cid, log_time=t_ns, data=line.encode(), publish_time=t_ns, sequence=seq)
            seq += 1
        self._seq[cid] = seq
        return len(df)

    def table(self, topic: str, df, *, title: str, t0: float = 0.0) -> int:
        """A whole table as one JSON channel."""
        if df is None or len(df) == 0:
            return 0
        return self.rows(self.channel(topic, df, title=title), df, t0=t0)


class DiagLog:
    """The changes of alarms, diagnoses and confirmed DTCs as ``foxglove.Log`` messages on
    ``/diag/log`` (Foxglove's Log panel lists them), carried across chunks."""

    def __init__(self, out: McapOut, systems) -> None:
        self.out = out
        self.systems = tuple(systems)
        self.cid = out.json_channel(LOG_TOPIC, "foxglove.Log", LOG_SCHEMA)
        self._last: dict[str, object] = {}
        self.count = 0

    def update(self, verdicts, t0: float = 0.0) -> int:
        if len(verdicts) == 0:
            return 0
        t = verdicts["t"].to_numpy(dtype=float) + t0
        events: list[tuple[int, int, str, str]] = []
        for s in self.systems:
            for c in verdicts.columns:
                if c.startswith(f"alarm_{s}_"):
                    kind, level = "alarm", LOG_LEVELS["WARNING"]
                elif c == f"diag_{s}":
                    kind, level = "diagnosis", LOG_LEVELS["INFO"]
                elif c == f"dtc_{s}":
                    kind, level = "DTC", LOG_LEVELS["ERROR"]
                else:
                    continue
                x = verdicts[c].to_numpy()
                prev = self._last.get(c, False if kind == "alarm" else "")
                changed = np.flatnonzero(np.concatenate(([x[0] != prev], x[1:] != x[:-1])))
                for i in changed.tolist():
                    events.append((i, level, c, self._text(kind, s, c, x[i])))
                self._last[c] = x[-1]
        events.sort(key=lambda e: e[0])
        for i, level, c, msg in events:
            t_ns = max(int(round(t[i] * 1e9)), 0)
            self.out.message(self.cid, t_ns, {
                "timestamp": {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000},
                "level": int(level), "message": msg, "name": c, "file": "", "line": 0})
        self.count += len(events)
        return len(events)

    @staticmethod
    def _text(kind: str, system: str, col: str, value) -> str:
        if kind == "alarm":
            test = col.split("_")[-1]
            return f"{system.upper()} test {test} {'ALARM' if bool(value) else 'clear'}"
        v = "" if value is None or (isinstance(value, float) and value != value) else str(value)
        if kind == "diagnosis":
            return f"{system.upper()} diagnosis: {v or '(no fault)'}"
        return f"{system.upper()} confirmed DTC: {v or '(none)'}"
