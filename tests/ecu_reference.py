"""The ECU node as it was written in Python (pandas per batch, Diagnoser.run, the DM1
publisher of hybridiag.can.dm1): the tests' reference model for the C node
(csrc/hd_node.c, hybridiag.nodes.ecu.EcuNode), which must send the same frames."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from hybridiag.can import dm1 as dm
from hybridiag.can import frames as fr
from hybridiag.can import j1939
from hybridiag.can.codec import STAGGER, Codec
from hybridiag.can.j1939 import SA_ECU
from hybridiag.can.sampler import Sampler
from hybridiag.errors import InputError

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


class ReferenceEcuNode:
    """Frames in, frames out; see the module docstring."""

    def __init__(self, system: str, diagnoser=None, codec: Codec | None = None,
                 sa: int = SA_ECU, timeout: float | None = None, keep_verdicts: bool = True):
        if diagnoser is None:
            from hybridiag import Diagnoser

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
            if c.startswith(("Tn_", "alarm_", "valid_", "size_")):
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


