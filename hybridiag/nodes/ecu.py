"""The diagnosis ECU as a bus node.

:class:`EcuNode` is the node without the bus: frames in, frames out. It samples the
received frames (hybridiag.can.sampler), runs the C core on every completed sample
(``Diagnoser.run``, state carried on), and answers with one frame set per sample
(``HD_<SYS>_A/B``: Tn, alarm and valid of every test) and the DM1 of the confirmed
faults (once a second and on change, BAM for more than one DTC). A DM11, or a Request
for it, clears the DTCs between the samples it falls between.

Output frames are stamped on bus time: the closing frame's time + ``ECU_DELAY``, so the
node's behaviour depends on the frames alone (the same in real time and as fast as
possible). :class:`EcuRunner` puts a node on a python-can bus until stopped and writes
the record of the bus (received + sent frames) and the verdict table.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field

import can
import numpy as np
import pandas as pd

from ..can import dm1 as dm
from ..can import frames as fr
from ..can import j1939
from ..can.bus import bus_kind, frames_to_messages, messages_to_frames, send_all
from ..can.codec import STAGGER, Codec
from ..can.j1939 import SA_ECU
from ..can.sampler import Sampler
from ..errors import InputError

ECU_DELAY = 0.2e-3  # s of bus time between a sample's last frame and its verdict frames


def _is_dm11(frames: np.ndarray, sa: int) -> np.ndarray:
    """DM11 frames, or Requests for PGN 65235 sent to us or to everyone."""
    ids = frames["id"].astype(np.int64)
    ok = (frames["ext"] == 1) & ((frames["flags"] & (fr.FLAG_ERROR | fr.FLAG_REMOTE)) == 0)
    pgn = j1939.pgn_of(ids)
    ps = j1939.ps_of(ids)
    direct = pgn == j1939.PGN_DM11
    d = frames["data"].astype(np.int64)
    req_pgn = d[:, 0] | d[:, 1] << 8 | d[:, 2] << 16
    req = ((pgn == j1939.PGN_REQUEST) & ((ps == sa) | (ps == j1939.DA_GLOBAL))
           & (req_pgn == j1939.PGN_DM11) & (frames["dlc"] >= 3))
    return ok & (direct | req)


@dataclass
class EcuStats:
    samples: int = 0
    frames_sent: int = 0
    dm1_sent: int = 0
    dm11_received: int = 0
    sent_per_message: dict[str, int] = field(default_factory=dict)


class EcuNode:
    """Frames in, frames out; see the module docstring."""

    def __init__(self, system: str, diagnoser=None, codec: Codec | None = None,
                 sa: int = SA_ECU, timeout: float | None = None, keep_verdicts: bool = True):
        if diagnoser is None:
            from .. import Diagnoser

            diagnoser = Diagnoser(system)
        self.system = system
        self.diag = diagnoser
        self.codec = codec or Codec.default()
        self.sampler = Sampler(self.codec, timeout=timeout)
        self.sa = sa
        self.out_msgs = self.codec.diag_messages(system)
        if not self.out_msgs:
            raise InputError(f"the DBC has no diagnosis frames for {system}")
        self.dm1 = dm.Dm1Publisher(sa)
        self.keep_verdicts = keep_verdicts
        self.verdicts: list[pd.DataFrame] = []
        self.stats = EcuStats(sent_per_message={m.name: 0 for m in self.out_msgs})
        self._dtc_col = f"dtc_{system}"
        self._k = 0
        self._last_faults: tuple[str, ...] = ()
        self.on_verdicts = None  # optional callback(verdict DataFrame)

    # ---- public -------------------------------------------------------------------------
    def handle(self, frames: np.ndarray) -> np.ndarray:
        """Take received frames; return the frames to send (time-ordered)."""
        out = []
        cuts = np.flatnonzero(_is_dm11(frames, self.sa)) if len(frames) else np.zeros(0, dtype=int)
        start = 0
        for c in cuts:
            out.append(self._diagnose(self.sampler.feed(frames[start:c])))
            self.diag.clear_dtc()
            self.stats.dm11_received += 1
            self._last_faults = ()
            out.append(self._dm1_at(float(frames["t"][c]) + ECU_DELAY, ()))
            start = c + 1
        out.append(self._diagnose(self.sampler.feed(frames[start:])))
        return self._merge(out)

    def flush(self) -> np.ndarray:
        """End of stream: diagnose the open sample."""
        return self._merge([self._diagnose(self.sampler.flush())])

    def verdict_table(self) -> pd.DataFrame:
        if not self.verdicts:
            return pd.DataFrame(columns=["t"] + self.diag.columns())
        return pd.concat(self.verdicts, ignore_index=True)

    # ---- internals ----------------------------------------------------------------------
    def _merge(self, parts: list[np.ndarray]) -> np.ndarray:
        parts = [p for p in parts if len(p)]
        if not parts:
            return fr.empty(0)
        f = np.concatenate(parts)
        f = f[np.argsort(f["t"], kind="stable")]
        self.stats.frames_sent += len(f)
        return f

    def _dm1_at(self, t: float, faults: tuple[str, ...]) -> np.ndarray:
        f = self.dm1.update(faults, t)
        self.stats.dm1_sent = self.dm1.sent
        return f

    def _diagnose(self, smp: pd.DataFrame) -> np.ndarray:
        n = len(smp)
        if n == 0:
            return fr.empty(0)
        v = self.diag.run(smp)
        t_out = smp["t_close"].to_numpy() + ECU_DELAY
        if self.keep_verdicts:
            self.verdicts.append(v)
        if self.on_verdicts is not None:
            self.on_verdicts(v)
        self.stats.samples += n
        vals = {}
        for c in v.columns:
            if c.startswith(("Tn_", "alarm_", "valid_")):
                vals[c] = v[c].to_numpy(dtype=np.float64)
        cnt = (self._k + np.arange(n)) & 0xF
        self._k += n
        out = []
        for j, m in enumerate(self.out_msgs):
            u = self.codec.pack(m, vals, n=n, counter=cnt)
            out.append(self.codec.frames_of(m, u, t_out + j * STAGGER, sa=self.sa))
            self.stats.sent_per_message[m.name] += n
        # DM1: on change, once a second, and while a BAM is running; by bus time
        dtc = v[self._dtc_col].to_numpy()
        t_dm = t_out + len(self.out_msgs) * STAGGER
        change = np.flatnonzero(dtc[1:] != dtc[:-1]) + 1
        todo = set(change.tolist()) | {0}
        period = self.dm1.period
        last = self.dm1._last_t
        for i in range(n):
            busy = self.dm1.bam.busy
            if i in todo or busy or t_dm[i] - last >= period - 1e-9:
                faults = dm.faults_of(dtc[i])
                f = self._dm1_at(float(t_dm[i]), faults)
                last = self.dm1._last_t
                if len(f):
                    out.append(f)
        return np.concatenate(out) if out else fr.empty(0)


class EcuRunner:
    """An EcuNode on a python-can bus until ``stop`` is set (or SIGINT/SIGTERM in the CLI)."""

    def __init__(self, node: EcuNode, bus: can.BusABC, log_path: str | None = None,
                 out_path: str | None = None, stop: threading.Event | None = None,
                 max_batch: int = 8192, idle_stop: float | None = None):
        self.node = node
        self.bus = bus
        self.log_path = log_path
        self.out_path = out_path
        self.stop = stop or threading.Event()
        self.max_batch = max_batch
        self.idle_stop = idle_stop
        self._rx: list[np.ndarray] = []
        self._tx: list[np.ndarray] = []
        self.received = 0
        self.latencies: list[float] = []   # wall s from a batch's arrival to its verdicts sent
        self.verdict_wall: list[float] = []  # per sample: monotonic wall time its verdict went out
        self.error: BaseException | None = None
        self._virtual = bus_kind(bus) == "virtual"
        self.ros2 = False       # --frames ros2: the record's MCAP as ROS 2 can_msgs/Frame
        self.meta: dict | None = None  # provenance for the verdict file

    def run(self) -> None:
        try:
            self._loop()
        except BaseException as e:  # noqa: BLE001 - reported by the caller
            self.error = e
        finally:
            self.close()

    def _loop(self) -> None:
        bus, node = self.bus, self.node
        last_rx = time.monotonic()  # idle since listening began, until a frame comes
        while not self.stop.is_set():
            msg = bus.recv(timeout=0.02)
            if msg is None:
                if self.idle_stop is not None and time.monotonic() - last_rx > self.idle_stop:
                    break
                continue
            t_wall = time.monotonic()
            last_rx = t_wall
            batch = [msg]
            while len(batch) < self.max_batch:
                m = bus.recv(timeout=0.0)
                if m is None:
                    break
                batch.append(m)
            frames = messages_to_frames(batch)
            frames["t"] = quantise_us(frames["t"])
            self.received += len(frames)
            self._rx.append(frames)
            n0 = node.stats.samples
            out = node.handle(frames)
            self._send(out)
            now = time.monotonic()
            self.verdict_wall.extend([now] * (node.stats.samples - n0))
            if len(out):
                self.latencies.append(now - t_wall)

    def _send(self, out: np.ndarray) -> None:
        if not len(out):
            return
        if not self._virtual:
            out = out.copy()
            out["t"] = time.time()  # what the kernel would stamp; the record says when we sent
        self._tx.append(out)
        send_all(self.bus, frames_to_messages(out))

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
        parts = [p for p in self._rx + self._tx if len(p)]
        if not parts:
            return fr.empty(0)
        f = np.concatenate(parts)
        return f[np.argsort(f["t"], kind="stable")]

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
