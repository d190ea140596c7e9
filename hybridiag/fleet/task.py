"""One task of a fleet run: replay one log on a worker and write its part of the dataset.

The log streams through the replay pipeline (:func:`hybridiag.replay.pipeline.stream`,
the same decode, sampler and C step as ``hybridiag replay``, bounded memory), its
verdicts go to one Parquet file per day under ``_tmp/``, and on success those are renamed
into ``vehicle=<id>/day=<day>/`` and the log's marker is written (:mod:`.store`). What
goes back to the client is the marker: a few kB of findings, never the table.
"""

from __future__ import annotations

import math
import os
import socket
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from hybridiag.errors import HybridiagError

from .logs import LogEntry
from .store import MARKER_VERSION, Store, new_attempt

# a log whose times are at least this (2001-09-09 UTC) is stamped in epoch seconds
EPOCH_MIN_S = 1e9
UNKNOWN_DAY = "unknown"


@dataclass(frozen=True)
class FleetOptions:
    systems: tuple[str, ...]
    chunk: int
    max_gap: float


def split_faults(names: str) -> set[str]:
    return {n for n in str(names).split("|") if n}


class DtcEvents:
    """When each fault entered (``confirmed``) or left (``cleared``) ``dtc_<sys>``.

    A confirmed DTC stays until a restart (a new segment after a time jump) clears it.
    """

    def __init__(self, systems) -> None:
        self.systems = tuple(systems)
        self.prev = {s: "" for s in self.systems}
        self.events: list[list] = []  # [system, fault, event, t]

    def update(self, v: pd.DataFrame) -> None:
        t = v["t"].to_numpy()
        for s in self.systems:
            d = v[f"dtc_{s}"].to_numpy(dtype=object)
            prev = np.empty(d.size, dtype=object)
            prev[0] = self.prev[s]
            prev[1:] = d[:-1]
            for i in np.flatnonzero(d != prev):
                old, new = split_faults(prev[i]), split_faults(d[i])
                self.events += [[s, f, "confirmed", float(t[i])] for f in sorted(new - old)]
                self.events += [[s, f, "cleared", float(t[i])] for f in sorted(old - new)]
            self.prev[s] = d[-1]


def time_base(entry: LogEntry, t0_log: float | None) -> float | None:
    """Epoch s of output t = 0, or None when the log's time is relative and no start is known."""
    if t0_log is None:
        return None
    if entry.start is not None:
        return entry.start + t0_log
    return t0_log if t0_log >= EPOCH_MIN_S else None


def stamps(base: float | None, t: np.ndarray, index=None) -> pd.Series:
    """UTC time of each sample (microseconds), NaT when the log's time base is unknown."""
    if base is None:
        return pd.Series(pd.NaT, index=index, dtype="datetime64[us, UTC]")
    us = np.rint((base + t) * 1e6).astype("int64")  # samples lie on whole microseconds
    return pd.Series(pd.to_datetime(us, unit="us", utc=True).as_unit("us"), index=index)


def day_numbers(base: float | None, t: np.ndarray) -> np.ndarray | None:
    """Days since 1970-01-01 (UTC) of each sample; None when the time base is unknown."""
    if base is None:
        return None
    return np.floor((base + t) / 86400.0).astype(np.int64)


def day_name(n: int | None) -> str:
    return UNKNOWN_DAY if n is None else str(np.datetime64(int(n), "D"))


class _DayFiles:
    """One Parquet writer per day the log touches, each to a temporary file."""

    def __init__(self, store: Store, entry: LogEntry, attempt: str, systems) -> None:
        self.store, self.entry, self.attempt, self.systems = store, entry, attempt, systems
        self.sinks: dict = {}

    def write(self, inputs: pd.DataFrame, verdicts: pd.DataFrame, base: float | None) -> None:
        from hybridiag.replay.sinks import Sink

        t = verdicts["t"].to_numpy()
        days = day_numbers(base, t)
        # the log and the UTC time in front of the verdicts (concat: no copy of the chunk)
        head = pd.DataFrame({"log": np.full(t.size, self.entry.path, dtype=object),
                             "time": stamps(base, t, verdicts.index)}, index=verdicts.index)
        table = pd.concat([head, verdicts], axis=1)
        if days is None or days[0] == days[-1] and (days.size < 2 or (days == days[0]).all()):
            parts = [(None if days is None else int(days[0]), table)]
        else:  # the chunk crosses midnight (or jumps back a day)
            parts = [(int(n), table[days == n].reset_index(drop=True)) for n in dict.fromkeys(days.tolist())]
        for n, part in parts:
            day = day_name(n)
            if day not in self.sinks:
                self.sinks[day] = Sink(self.store.tmp_path(self.entry.key, self.attempt, f"{day}.parquet"),
                                       self.systems)
            self.sinks[day].write(inputs, part, 0.0)

    def close(self) -> None:
        for s in self.sinks.values():
            s.close()

    def discard(self) -> None:
        self.close()
        for s in self.sinks.values():
            try:
                os.remove(s.path)
            except FileNotFoundError:
                pass


def replay_log(entry: LogEntry, out: str, opt: FleetOptions) -> dict:
    """Replay ``entry`` into the dataset under ``out``; its marker, or an error record.

    A bad log gives a record with ``error`` (one line), never an exception: it costs
    that log only. A dying worker is the engine's business: the scheduler runs the
    task again elsewhere, and the new attempt's files replace or outlive the old.
    """
    t_start = (time.perf_counter(), time.process_time())
    try:
        rec = _replay_log(entry, out, opt, t_start)
    except HybridiagError as e:
        rec = error_record(entry, str(e))
    except OSError as e:
        rec = error_record(entry, f"{entry.path}: {e.strerror or e}")
    except Exception as e:  # noqa: BLE001 - one line per log, the run goes on
        rec = error_record(entry, f"{entry.path}: internal error: {type(e).__name__}: {e}")
    rec.setdefault("worker", _worker())
    if "seconds" not in rec:
        rec.update(_elapsed(t_start))
    return rec


def _elapsed(t_start: tuple[float, float]) -> dict:
    """Wall and CPU seconds of the task (CPU of the worker process, its threads included)."""
    return {"seconds": round(time.perf_counter() - t_start[0], 3),
            "cpu_seconds": round(time.process_time() - t_start[1], 3)}


def _worker() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def error_record(entry: LogEntry, message: str) -> dict:
    return {"version": MARKER_VERSION, "key": entry.key, "log": entry.path,
            "vehicle": entry.vehicle, "error": message}


def _replay_log(entry: LogEntry, out: str, opt: FleetOptions, t_start: tuple[float, float]) -> dict:
    from hybridiag.formats.report import ReadReport
    from hybridiag.replay.pipeline import ReplayInfo, stream
    from hybridiag.replay.summary import Summary

    store = Store(out)
    size, mtime = entry.stat()
    # an earlier marker of this key describes another version of the file (the client
    # submits only logs that are not done): the old results go before any new one
    store.retire(entry.key)
    attempt = new_attempt()
    started = store.tmp_path(entry.key, attempt, "started")
    open(started, "w").close()  # left behind if this worker dies: counted by the client
    info = ReplayInfo(entry.path, opt.systems, ReadReport(entry.path))
    summary = Summary(opt.systems)
    dtc = DtcEvents(opt.systems)
    files = _DayFiles(store, entry, attempt, opt.systems)
    base = None
    try:
        for inputs, verdicts in stream(entry.path, opt.systems, dbc=entry.dbc, chunk=opt.chunk,
                                       max_gap=opt.max_gap, info=info):
            if base is None:
                base = time_base(entry, info.t0_log)
            summary.update(verdicts)
            dtc.update(verdicts)
            files.write(inputs, verdicts, base)
        files.close()
    except BaseException:
        files.discard()
        os.remove(started)
        raise
    final = {}
    for day, sink in files.sinks.items():
        dst = store.part_path(entry.vehicle, day, entry.path, entry.key)
        os.makedirs(os.path.dirname(dst), exist_ok=True)
        final[dst] = sink.path
    for dst, src in final.items():
        os.replace(src, dst)
    rec = _record(entry, info, summary, dtc, base, size, mtime, opt)
    rec["files"] = sorted(os.path.relpath(p, store.root) for p in final)
    rec["worker"] = _worker()
    rec.update(_elapsed(t_start))
    store.write_marker(rec)
    os.remove(started)
    return rec


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def _record(entry, info, summary, dtc: DtcEvents, base, size, mtime, opt) -> dict:
    r, s = info.read, info.sampler
    systems = {}
    for name, ss in summary.systems.items():
        systems[name] = {
            "tests": list(ss.tests), "samples": ss.samples,
            "first_alarm": {k: float(v) for k, v in ss.first_alarm.items()},
            "invalid": {k: int(v) for k, v in ss.invalid.items()},
            "final_dtc": ss.final_dtc, "final_diag": ss.final_diag, "changes": ss.n_changes,
        }
    return {
        "version": MARKER_VERSION, "key": entry.key, "log": entry.path, "vehicle": entry.vehicle,
        "dbc": entry.dbc, "start": entry.start, "size": size, "mtime_ns": mtime,
        "systems": list(opt.systems), "chunk": opt.chunk, "max_gap": opt.max_gap,
        "format": r.format, "frames": r.frames, "skipped": r.n_skipped,
        "stopped_early": r.error or "",
        "samples": sum(g.samples for g in info.segments),
        "t_end": max((g.t_end for g in info.segments), default=0.0),
        "t0_log": _finite(info.t0_log), "t0": _finite(base),
        "lost": int(sum(s.get("lost", {}).values())), "unknown_ids": int(s.get("unknown_ids", 0)),
        "time_jumps": [[float(a), float(b)] for a, b in info.time_jumps],
        "diag": systems, "dtc_events": dtc.events,
    }


def is_current(rec: dict | None, entry: LogEntry, opt: FleetOptions) -> bool:
    """A marker that still describes this log as it is on disk, replayed as asked."""
    if rec is None or rec.get("error"):
        return False
    try:
        size, mtime = entry.stat()
    except OSError:
        return False
    return (rec.get("size"), rec.get("mtime_ns")) == (size, mtime) and rec.get("vehicle") == entry.vehicle \
        and rec.get("dbc") == entry.dbc and rec.get("start") == entry.start \
        and tuple(rec.get("systems", ())) == opt.systems and rec.get("max_gap") == opt.max_gap
