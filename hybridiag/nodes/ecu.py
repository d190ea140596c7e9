"""The diagnosis ECU as a bus node.

:class:`EcuNode` is the node without the bus: frames in, frames out. All of its
per-sample work is the C core's real-time node (csrc/hd_node.h through
:mod:`hybridiag.can.node`): the sampler, ``hd_step``, the verdict frames
(``HD_<SYS>_A/B``: Tn, alarm and valid of every test, one set per sample) and the DM1
of the confirmed faults (once a second and on change, BAM for more than one DTC). A
DM11, or a Request for it, clears the DTCs between the samples it falls between.
Python moves the frame arrays and, when asked, turns the kept verdict records into a
table (``Diagnoser``'s columns) after the fact.

Output frames are stamped on bus time: the closing frame's time + ``ECU_DELAY``, so the
node's behaviour depends on the frames alone (the same in real time and as fast as
possible). A node given the wall clock (``now``, on the frames' clock) counts the
verdicts it computed later than a period after their closing frame; see
:class:`hybridiag.can.node.NodeStats` for what else it counts. :class:`EcuRunner` puts a
node on a python-can bus until stopped and writes the record of the bus (received + sent
frames) and the verdict table.
"""

from __future__ import annotations

import math
import os
import threading
import time
from dataclasses import dataclass, field

import can
import numpy as np
import pandas as pd

from ..can import frames as fr
from ..can.bus import carries_bus_time, frame_io
from ..can.codec import Codec
from ..can.j1939 import SA_ECU
from ..can.node import DEFAULT_DEADLINE, ECU_DELAY, CoreNode, NodeStats
from ..errors import InputError

__all__ = ["ECU_DELAY", "EcuNode", "EcuRunner", "EcuStats"]


@dataclass
class EcuStats:
    samples: int = 0
    frames_sent: int = 0
    dm1_sent: int = 0
    dm11_received: int = 0
    sent_per_message: dict[str, int] = field(default_factory=dict)
    overruns: int = 0        # samples not computed (the queue between the C tasks was full)
    late_verdicts: int = 0   # verdicts computed more than a period after their closing frame
    gap_steps: int = 0       # all-invalid steps after an overrun or a time gap
    off_schedule: int = 0    # samples with inputs invalid: their frames came off schedule (a stall)


class EcuNode:
    """Frames in, frames out; see the module docstring."""

    def __init__(self, system: str, diagnoser=None, codec: Codec | None = None,
                 sa: int = SA_ECU, timeout: float | None = None, keep_verdicts: bool = True,
                 deadline: float = DEFAULT_DEADLINE, schedule: bool = True):
        if diagnoser is None:
            from .. import Diagnoser

            diagnoser = Diagnoser(system)
        if diagnoser.precision != "float":
            raise InputError("the ECU node runs the float core (hd_real = float)")
        self.system = system
        self.diag = diagnoser
        self.codec = codec or Codec.default()
        self.core = CoreNode(system, self.codec, sa=sa, timeout=timeout, calib=diagnoser._cal,
                             deadline=deadline, schedule=schedule)
        self.sampler = self.core.sampler
        self.sa = sa
        self.out_msgs = self.core.out_msgs
        self.keep_verdicts = keep_verdicts
        self._records: list[np.ndarray] = []
        self.on_verdicts = None  # optional callback(verdict DataFrame)

    # ---- public -------------------------------------------------------------------------
    def handle(self, frames: np.ndarray, now: float = math.nan) -> np.ndarray:
        """Take received frames; return the frames to send (time-ordered).
        now: the clock of the frames' timestamps when they are wall time (late verdicts
        are counted), NaN on bus time."""
        return self._publish(*self.core.run(frames, now))

    def flush(self, now: float = math.nan) -> np.ndarray:
        """End of stream: diagnose the open sample."""
        return self._publish(*self.core.flush(now))

    @property
    def stats(self) -> EcuStats:
        c: NodeStats = self.core.stats
        return EcuStats(samples=c.samples, frames_sent=c.frames_tx, dm1_sent=c.dm1_sent,
                        dm11_received=c.dm11_received, sent_per_message=self.core.verdict_frames(),
                        overruns=c.overruns, late_verdicts=c.late_verdicts, gap_steps=c.gap_steps,
                        off_schedule=self.sampler.stats.off_schedule_samples)

    def verdict_table(self) -> pd.DataFrame:
        recs = [r for r in self._records if len(r)]
        if not recs:
            return pd.DataFrame(columns=["t"] + self.diag.columns())
        return self._table(np.concatenate(recs))

    # ---- internals ----------------------------------------------------------------------
    def _table(self, v: np.ndarray) -> pd.DataFrame:
        res = self.diag._unpack(self.core.unpack_outputs(v, self.diag._out_dtype))
        res.insert(0, "t", self.core.field(v, "t", np.float64))
        return res

    def _publish(self, tx: np.ndarray, v: np.ndarray) -> np.ndarray:
        if len(v):
            if self.keep_verdicts:
                self._records.append(v)
            if self.on_verdicts is not None:
                self.on_verdicts(self._table(v))
        if len(tx) > 1:
            tx = tx[np.argsort(tx["t"], kind="stable")]
        return tx


class EcuRunner:
    """An EcuNode on a python-can bus until ``stop`` is set (or SIGINT/SIGTERM in the CLI)."""

    def __init__(self, node: EcuNode, bus: can.BusABC, log_path: str | None = None,
                 out_path: str | None = None, stop: threading.Event | None = None,
                 max_batch: int = 8192, idle_stop: float | None = None,
                 rt_priority: int | None = None):
        self.node = node
        self.rt_priority = rt_priority  # SCHED_FIFO priority of the loop's thread (None: off)
        self.bus = bus
        self.log_path = log_path
        self.out_path = out_path
        self.stop = stop or threading.Event()
        self.max_batch = max_batch
        self.idle_stop = idle_stop
        self._rx: list[np.ndarray] = []
        self._tx: list[np.ndarray] = []
        self._events: list[np.ndarray] = []  # rx and tx batches in the order they happened
        self.stamps_backward = 0  # received frames stamped before the frame received before them
        self._last_t = -math.inf
        self.received = 0
        self.latencies: list[float] = []   # wall s from a batch's arrival to its verdicts sent
        self.verdict_wall: list[float] = []  # per sample: monotonic wall time its verdict went out
        self.cpu_s = 0.0  # thread CPU time spent on the received frames: node + sending
        self.loop_cpu_s = 0.0  # thread CPU time of the whole loop (waiting, receiving, recording too)
        # per batch, when a list: (wall when received, after the C node, after sending,
        # samples completed, frames) on the monotonic clock
        self.trace: list[tuple[float, float, float, int, int]] | None = None
        self.error: BaseException | None = None
        self.ready = threading.Event()  # set when the loop listens
        self._virtual = carries_bus_time(bus)  # virtual or loopback: frames keep bus time
        self.io = frame_io(bus)
        self.ros2 = False       # --frames ros2: the record's MCAP as ROS 2 can_msgs/Frame
        self.meta: dict | None = None  # provenance for the verdict file

    def run(self) -> None:
        from .rt import normal_thread, quiet_gc, realtime_thread

        try:
            rt = realtime_thread(self.rt_priority)
            quiet_gc()
            try:
                self._loop()
            finally:
                if rt:
                    normal_thread()
        except BaseException as e:  # noqa: BLE001 - reported by the caller
            self.error = e
        finally:
            self.close()

    def _loop(self) -> None:
        io, node = self.io, self.node
        last_rx = time.monotonic()  # idle since listening began, until a frame comes
        self.ready.set()
        loop0 = time.thread_time()
        try:
            self._loop_body(io, node, last_rx)
        finally:
            self.loop_cpu_s = time.thread_time() - loop0

    def _loop_body(self, io, node, last_rx: float) -> None:
        while not self.stop.is_set():
            frames = io.recv(0.02, self.max_batch)
            if not len(frames):
                if self.idle_stop is not None and time.monotonic() - last_rx > self.idle_stop:
                    break
                continue
            t_wall = time.monotonic()
            last_rx = t_wall
            frames["t"] = quantise_us(frames["t"])
            self.received += len(frames)
            self._rx.append(frames)
            self._events.append(frames)
            t = frames["t"]
            self.stamps_backward += int(np.count_nonzero(np.diff(t) < 0)) + int(t[0] < self._last_t)
            self._last_t = float(t[-1])
            n0 = node.stats.samples
            c0 = time.thread_time()
            out = node.handle(frames, math.nan if self._virtual else time.time())
            t_step = time.monotonic()
            self._send(out)
            self.cpu_s += time.thread_time() - c0
            now = time.monotonic()
            self.verdict_wall.extend([now] * (node.stats.samples - n0))
            if len(out):
                self.latencies.append(now - t_wall)
            if self.trace is not None:
                self.trace.append((t_wall, t_step, now, node.stats.samples - n0, len(frames)))

    def _send(self, out: np.ndarray) -> None:
        if not len(out):
            return
        if not self._virtual:
            out = out.copy()
            out["t"] = time.time()  # what the kernel would stamp; the record says when we sent
        self._tx.append(out)
        self._events.append(out)
        self.io.send(out)

    def close(self) -> None:
        if getattr(self, "_closed", False):
            return
        self._closed = True
        try:
            self._send(self.node.flush())
        except Exception as e:  # noqa: BLE001
            self.error = self.error or e
        try:  # in a thread too: a failed write is the caller's error, not a traceback
            self.write()
        except BaseException as e:  # noqa: BLE001 - reported by the caller
            self.error = self.error or e

    def record(self) -> np.ndarray:
        # On the virtual bus every stamp is bus time: the record in time order. On a real
        # interface the received frames carry the kernel's stamps and the sent ones the
        # wall clock after the node ran: the record in the order things happened, so a
        # replay meets the frames in the order the node did even where the kernel's stamps
        # step back (counted in stamps_backward).
        parts = [p for p in (self._rx + self._tx if self._virtual else self._events) if len(p)]
        if not parts:
            return fr.empty(0)
        f = np.concatenate(parts)
        return f[np.argsort(f["t"], kind="stable")] if self._virtual else f

    def write(self) -> None:
        """The record and the verdicts, each under a temporary name renamed when whole;
        the verdicts are written even when the record fails, then the first error raised."""
        from ..formats.outfile import replacing

        first: BaseException | None = None
        if self.log_path:
            try:
                with replacing(self.log_path, "--log") as tmp:
                    write_log(self.record(), tmp, ros2=self.ros2)
            except BaseException as e:  # noqa: BLE001
                first = e
        if self.out_path:
            try:
                with replacing(self.out_path, "--out") as tmp:
                    write_table(self.node.verdict_table(), tmp, system=self.node.system,
                                meta=self.meta)
            except BaseException as e:  # noqa: BLE001
                first = first or e
        if first is not None:
            raise first


def quantise_us(t: np.ndarray) -> np.ndarray:
    """Timestamps as a candump/ASC log writes and reads them back (6 decimals).

    The ECU samples by these, so that replaying its log gives its verdicts bit for bit
    (SocketCAN stamps in nanoseconds; a log keeps microseconds).
    """
    return np.array([float(f"{x:f}") for x in t.tolist()], dtype=np.float64)


def write_log(frames: np.ndarray, path: str, ros2: bool = False) -> None:
    from ..formats.writers import write_frames

    write_frames(frames, path, ros2=ros2)


def write_table(df: pd.DataFrame, path: str, system: str | None = None, meta: dict | None = None) -> None:
    """The verdicts through the writer replay uses (same dtypes, same /diag/<sys> topic)."""
    from ..formats.results import write_results

    suffix = os.path.splitext(path)[1].lower()
    if suffix not in (".parquet", ".csv", ".mcap"):
        raise InputError(f"{path}: unknown table format '{suffix}' (choose .parquet, .csv or .mcap)")
    if system is None:
        system = next((c[len("dtc_"):] for c in df.columns if c.startswith("dtc_")), "ds1")
    write_results(df, path, [system], meta=meta)
