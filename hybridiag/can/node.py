"""The C real-time node (``csrc/hd_node.h``) from Python: frames in, frames out.

:class:`CoreNode` builds the node's configuration from a DBC (the sampler's, the verdict
messages with the role of every signal, the DM1 trouble codes), owns one ``hd_node``
and moves frame arrays (:mod:`.frames`) in and out of it. All per-sample work — the
sampler, ``hd_step``, packing the verdict frames, DM1 and its BAM — is C; Python only
hands over the bytes. :meth:`run` is both C tasks in one call (a log or a batch read
from a socket); :meth:`rx` and :meth:`task` are the two tasks apart, as an ECU calls
them.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from .. import signals as S
from . import codec as cd
from . import frames as fr
from . import matrix
from .dm1 import BAM_GAP, FAULT_DTC
from .j1939 import SA_ECU
from .sampler import DEFAULT_TIMEOUT_CYCLES, Sampler

ECU_DELAY = 0.2e-3   # s of bus time between a sample's closing frame and its verdict frames
NODE_MAX_GAP = 0.5   # s: a silence of all inputs this long anchors the node's grid anew
DM1_PERIOD = 1.0     # s (J1939-73)
DEFAULT_DEADLINE = cd.TS  # s: a verdict later than one period after its closing frame is late
_ROLE = {"Tn": 1, "alarm": 2, "valid": 3}
_ROLE_SIZE = 4
_SIG = re.compile(r"^(Tn|alarm|valid)_([a-z][a-z0-9_]*?)_t(\d+)$")
_SIZE = re.compile(r"^size_([a-z][a-z0-9_]*?)_(f_\w+)$")
_TX_CAP = 1 << 15
_V_CAP = 1 << 12

_STAT_NAMES = ("samples", "overruns", "gap_steps", "late_verdicts", "frames_tx", "dm1_sent",
               "dm11_received", "queue_max")


@dataclass
class NodeStats:
    samples: int = 0          # samples stepped and published
    overruns: int = 0         # samples not computed: the queue between the tasks was full
    gap_steps: int = 0        # all-invalid steps after an overrun or a sampler restart
    late_verdicts: int = 0    # computed later than the deadline after their closing frame
    frames_tx: int = 0
    dm1_sent: int = 0
    dm11_received: int = 0
    queue_max: int = 0


class CoreNode:
    """One ``hd_node`` for ``system``; see the module docstring.

    calib: a cdata ``hd_calib *`` (e.g. a Diagnoser's), kept alive here; None = default.
    """

    def __init__(self, system: str, codec: cd.Codec | None = None, sa: int = SA_ECU,
                 timeout: float | None = None, calib=None, deadline: float = DEFAULT_DEADLINE,
                 max_gap: float = NODE_MAX_GAP, schedule: bool = True):
        from .._core import load_core
        from ..errors import InputError

        self._ffi, self._lib = load_core("float")
        ffi, lib = self._ffi, self._lib
        self.system = system
        self.codec = codec or cd.Codec.default()
        self.Ts = cd.TS
        self.timeout = float(timeout) if timeout is not None else DEFAULT_TIMEOUT_CYCLES * self.Ts
        self.out_msgs = self.codec.diag_messages(system)
        if not self.out_msgs:
            raise InputError(f"the DBC has no diagnosis frames for {system}")
        # schedule=False: no sender schedule to check (csrc/hd_sampler.h "Schedule"), as in
        # a lockstep HIL whose plant sends each window when the last one's verdicts came
        self.sampler = Sampler(self.codec, timeout=self.timeout, max_gap=max_gap, schedule=schedule)
        self._mx = self.sampler._mx  # one matrix for both
        rows = matrix.rows(self.codec)
        index = {r.name: i for i, r in enumerate(rows)}
        slots = {c: i for i, c in enumerate(self.sampler.columns)}
        cfg = ffi.new("hd_node_config *")
        cfg.smp = self.sampler._cfg[0]
        for i, name in enumerate(S.DIAG_INPUTS):
            cfg.slot_of_input[i] = slots.get(name, -1)
        if len(self.out_msgs) > int(lib.HD_NODE_MAX_OUT):
            raise InputError(f"{system}: {len(self.out_msgs)} verdict messages, the node sends at most "
                             f"{int(lib.HD_NODE_MAX_OUT)}")
        cfg.n_out = len(self.out_msgs)
        for j, m in enumerate(self.out_msgs):
            o = cfg.out[j]
            o.msg = index[m.name]
            o.id = m.frame_id
            sigs = rows[index[m.name]].sigs
            if len(sigs) > int(lib.HD_NODE_MAX_OUT_SIG):
                raise InputError(f"{m.name}: more than {int(lib.HD_NODE_MAX_OUT_SIG)} signals")
            for k, s in enumerate(sigs):
                g = _SIG.match(s[0])
                z = _SIZE.match(s[0])
                if g and g.group(2) == system and 1 <= int(g.group(3)) <= int(lib.HD_MAX_TESTS):
                    o.role[k] = _ROLE[g.group(1)]
                    o.test[k] = int(g.group(3)) - 1
                elif z and z.group(1) == system and z.group(2) in S.FAULTS:
                    o.role[k] = _ROLE_SIZE
                    o.test[k] = S.FAULTS.index(z.group(2))
        cfg.sa = sa
        cfg.delay = ECU_DELAY
        cfg.stagger = cd.STAGGER
        cfg.dm1_period = DM1_PERIOD
        cfg.bam_gap = BAM_GAP
        cfg.deadline = float(deadline)
        for i, f in enumerate(S.FAULTS):
            cfg.spn[i], cfg.fmi[i] = FAULT_DTC[f]
        self._cfg = cfg
        if calib is None:
            calib = lib.hd_calib_default_ptr()
        self._cal = calib
        self._nd = ffi.new("hd_node *")
        from ..runtime import core_systems

        ids = core_systems(lib)
        if system not in ids:
            choices = ", ".join(sorted(ids, key=ids.get))
            raise InputError(f"unknown diagnosis system {system!r} (choose from {choices})")
        rc = lib.hd_node_init(self._nd, cfg, self._mx, calib, ids[system])
        if rc != 0:
            raise InputError(f"hd_node_init failed for {system} (code {rc})")
        self.sampler.attach(ffi.addressof(self._nd[0], "smp"))
        self._tx = fr.empty(_TX_CAP)
        self._tx_c = ffi.from_buffer("hd_can_frame[]", self._tx)
        self._v_size = ffi.sizeof("hd_node_verdict")
        self._off = {f: ffi.offsetof("hd_node_verdict", f) for f in ("t", "t_close", "stale", "out")}
        self._v = np.zeros((_V_CAP, self._v_size), dtype=np.uint8)  # records as raw bytes
        self._v_c = ffi.from_buffer("hd_node_verdict[]", self._v)
        self._n_tx = ffi.new("int32_t *")
        self._n_v = ffi.new("int32_t *")

    # ---- both tasks ----------------------------------------------------------------------
    def run(self, frames: np.ndarray, now: float = math.nan) -> tuple[np.ndarray, np.ndarray]:
        """Frames in bus order -> (frames to send, verdict records); now: the frames' clock."""
        f = np.ascontiguousarray(frames, dtype=fr.FRAME_DTYPE)
        cf = self._ffi.from_buffer("hd_can_frame[]", f) if len(f) else self._ffi.NULL
        tx, vs, done = [], [], 0
        while done < len(f) or not tx:
            got = self._lib.hd_node_run(self._nd, cf + done if len(f) else cf, len(f) - done, float(now),
                                        self._tx_c, _TX_CAP, self._n_tx, self._v_c, _V_CAP, self._n_v)
            if got < 0:
                raise RuntimeError(f"hd_node_run failed ({got})")
            done += got
            tx.append(self._tx[: self._n_tx[0]].copy())
            vs.append(self._v[: self._n_v[0]].copy())
            if not len(f):
                break
        return self._done(tx, vs)

    def flush(self, now: float = math.nan) -> tuple[np.ndarray, np.ndarray]:
        """End of stream: the open window's sample too."""
        self._lib.hd_node_flush(self._nd)
        return self.task(now)

    # ---- the two tasks apart -------------------------------------------------------------
    def rx(self, frames: np.ndarray) -> None:
        """Receive task: queue what the frames complete (never waits; overruns counted)."""
        f = np.ascontiguousarray(frames, dtype=fr.FRAME_DTYPE)
        if len(f):
            self._lib.hd_node_rx(self._nd, self._ffi.from_buffer("hd_can_frame[]", f), len(f))

    def task(self, now: float = math.nan) -> tuple[np.ndarray, np.ndarray]:
        """12.5 ms task: step every queued event; (frames to send, verdict records)."""
        tx, vs = [], []
        while True:
            got = self._lib.hd_node_task(self._nd, float(now), self._tx_c, _TX_CAP, self._n_tx,
                                         self._v_c, _V_CAP)
            tx.append(self._tx[: self._n_tx[0]].copy())
            vs.append(self._v[: got].copy())
            if self._lib.hd_node_pending(self._nd) == 0:
                break
        return self._done(tx, vs)

    @property
    def pending(self) -> int:
        return int(self._lib.hd_node_pending(self._nd))

    @property
    def stats(self) -> NodeStats:
        c = self._nd.stats
        return NodeStats(**{k: int(getattr(c, k)) for k in _STAT_NAMES})

    def verdict_frames(self) -> dict[str, int]:
        c = self._nd.stats
        return {m.name: int(c.verdict_frames[j]) for j, m in enumerate(self.out_msgs)}

    def clear_dtc(self) -> None:
        self._lib.hd_clear_dtc(self._ffi.addressof(self._nd[0], "diag"))

    # ---- internals -----------------------------------------------------------------------
    def _done(self, tx: list[np.ndarray], vs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        t = np.concatenate(tx) if len(tx) > 1 else (tx[0] if tx else fr.empty(0))
        v = np.concatenate(vs) if len(vs) > 1 else (vs[0] if vs else self._v[:0].copy())
        if len(v):
            self.sampler.count_stale(self.field(v, "stale", np.uint32), self.field(v, "t", np.float64))
        return t, v

    def field(self, records: np.ndarray, name: str, dtype) -> np.ndarray:
        """One scalar field (t, t_close, stale) of verdict records (raw bytes, n x size)."""
        o = self._off[name]
        w = np.dtype(dtype).itemsize
        return np.ascontiguousarray(records[:, o:o + w]).view(dtype).reshape(-1)

    def unpack_outputs(self, records: np.ndarray, out_dtype: np.dtype) -> np.ndarray:
        """The hd_output of each verdict record, as ``out_dtype`` (Diagnoser's)."""
        o = self._off["out"]
        part = np.ascontiguousarray(records[:, o:o + out_dtype.itemsize])
        return part.view(out_dtype).reshape(-1)
