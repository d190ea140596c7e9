"""The zero-order-hold 80 Hz sampler, clocked by frame timestamps alone (DESIGN.md "Time").

Frames in, samples out, between the bus (or a log) and the diagnosis. The work is done
by the C core's sampler, ``csrc/hd_sampler.c`` (its header states the rules: the grid
anchored at the first input frame, windows that close when a later frame comes or as
soon as every input message is in, zero-order hold, staleness, time jumps, lost
frames), on the CAN matrix of the codec's DBC as a table (:mod:`.matrix`). This class
feeds it frame arrays and turns what it emits into tables and statistics.

Both closing rules look at the frame sequence only, so the same frames give the same
samples whether they come in one array, in chunks, or frame by frame.

Usage::

    s = Sampler()
    for chunk in chunks:            # frame arrays (hybridiag.can.frames)
        table = s.feed(chunk)       # completed samples: t, t_close, DIAG_INPUTS, ...
    table = s.flush()               # end of stream: the open window too
    s.stats                         # frames used, unknown ids, lost frames, stale spans
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the tables are made on demand: the replay pipeline takes the arrays
    import pandas as pd

from ..signals import STEPPED
from . import codec as cd
from . import frames as fr
from . import matrix

DEFAULT_TIMEOUT_CYCLES = 5
DEFAULT_MAX_GAP = 60.0  # s: a longer silence of the inputs (or a jump back) anchors the grid anew
DEFAULT_GRACE = cd.TS / 4  # s after a window's end that its missing messages may still come in
DEFAULT_ALIGN_LAG = 2 * cd.TS  # s: the common instant is never older than this before the sample
# s: input frames at most this far apart were sent back to back (one sender's messages, a
# plant's burst: 0.26-0.32 ms per 8-byte frame at 500 kbit/s) and are taken as one instant
DEFAULT_ALIGN_TOL = 1.5 * cd.STAGGER
# s: a message whose frames came off its sender's schedule (csrc/hd_sampler.h "Schedule")
# is invalid this long after the last such frame: its next frame on schedule, and one more
# for the alignment's frame before it
DEFAULT_SCHED_HOLD = 2 * cd.TS
_MIN_CAP = 1 << 15      # samples the output buffers hold at least
# key of the (samples x slots) value block in feed_arrays' tables (no signal's name)
BLOCK = ":block"


@dataclass
class SamplerStats:
    frames_in: int = 0
    frames_used: int = 0
    frames_other: int = 0          # known, OK, but not an input (the ECU's own outputs, DM1, ...)
    unknown_ids: int = 0
    bad_dlc: int = 0
    bad_checksum: int = 0
    bad_time: int = 0              # frames with a NaN/inf timestamp (not used)
    restarts: int = 0              # time jumps over max_gap: the grid was anchored anew
    error_frames: int = 0
    late_frames: int = 0           # stamped before their window (time went back, or after early close)
    samples: int = 0
    off_schedule_frames: int = 0   # frames received off their sender's schedule (a stalled receiver)
    off_schedule_samples: int = 0  # samples with a message invalid for it
    received: dict[str, int] = field(default_factory=dict)      # used frames per input message
    lost: dict[str, int] = field(default_factory=dict)          # per message, from counter/time gaps
    invalid_values: dict[str, int] = field(default_factory=dict)  # NA/error raw values per signal
    stale_samples: dict[str, int] = field(default_factory=dict)
    stale_spans: dict[str, list[list[float]]] = field(default_factory=dict)  # [t_first, t_last]

    def as_dict(self) -> dict:
        return {k: (dict(v) if isinstance(v, dict) else v) for k, v in self.__dict__.items()}


_COUNTS = ("frames_in", "frames_used", "frames_other", "unknown_ids", "bad_dlc", "bad_checksum",
           "bad_time", "restarts", "error_frames", "late_frames", "samples", "off_schedule_frames",
           "off_schedule_samples")


class Sampler:
    """Stateful ZOH sampler on the C core's hd_sampler; see the module docstring."""

    def __init__(self, codec: cd.Codec | None = None, Ts: float = cd.TS,
                 timeout: float | None = None, close_early: bool = True,
                 max_gap: float = DEFAULT_MAX_GAP, grace: float = DEFAULT_GRACE,
                 align: bool = True, align_tol: float | None = None,
                 align_lag: float = DEFAULT_ALIGN_LAG, schedule: bool = True,
                 sched_hold: float = DEFAULT_SCHED_HOLD):
        from .._core import load_core

        self._ffi, self._lib = load_core("float")
        ffi = self._ffi
        if ffi.sizeof("hd_can_frame") != fr.FRAME_DTYPE.itemsize or any(
            ffi.offsetof("hd_can_frame", f) != fr.FRAME_DTYPE.fields[f][1] for f in fr.FRAME_DTYPE.names
        ):
            raise RuntimeError("hd_can_frame does not have the layout of FRAME_DTYPE")
        self.codec = codec or cd.Codec.default()
        self.Ts = float(Ts)
        self.timeout = float(timeout) if timeout is not None else DEFAULT_TIMEOUT_CYCLES * self.Ts
        self.max_gap = float(max_gap)
        self.close_early = close_early
        self.inputs = self.codec.plant_messages()
        self.columns = matrix.slot_names(self.codec)
        self._signals = matrix.signal_names(self.codec)
        self._mx = matrix.fill(ffi, self.codec)
        self._cfg = ffi.new("hd_smp_config *", {
            "Ts": self.Ts, "timeout": self.timeout, "max_gap": self.max_gap,
            "close_early": 1 if close_early else 0, "n_in": len(self.inputs),
            "n_slot": len(self.columns), "grace": float(grace),
            "align": 1 if align else 0,
            "align_tol": float(DEFAULT_ALIGN_TOL if align_tol is None else align_tol),
            "align_lag": min(float(align_lag), self.timeout),
            "hold": sum(1 << i for i, c in enumerate(self.columns) if c in STEPPED),
            # the DBC's cycle time of each input message: the schedule its frames keep
            "cycle": [float(m.cycle_s or 0.0) if schedule else 0.0 for m in self.inputs],
            "sched_hold": float(sched_hold),
        })
        self._st = ffi.new("hd_smp_state *")
        rc = self._lib.hd_smp_init(self._st, self._cfg, self._mx)
        if rc != 0:
            from ..errors import InputError

            raise InputError(f"sampler: the CAN matrix or the timing is not usable (hd_smp_init {rc})")
        self._grow(_MIN_CAP)
        self._stale_open = [False] * len(self.inputs)
        self._stale_samples: dict[str, int] = {}
        self._stale_spans: dict[str, list[list[float]]] = {}

    # ---- public -------------------------------------------------------------------------
    def feed(self, frames: np.ndarray) -> pd.DataFrame:
        """Take a frame array; return the samples it completed (maybe none)."""
        return self._table([p for p in self._feed_parts(frames)])

    def feed_batches(self, frames: np.ndarray) -> Iterator[pd.DataFrame]:
        """As :meth:`feed`, in tables of at most the output capacity (``_MIN_CAP``
        samples, or one frame's worth after a long silence), so that memory stays bounded
        however many empty windows sparse frames open."""
        for p in self._feed_parts(frames):
            yield self._table([p])

    def feed_arrays(self, frames: np.ndarray | list[np.ndarray]) -> Iterator[dict[str, np.ndarray]]:
        """As :meth:`feed_batches`, each batch as the table's columns (no pandas);
        ``frames`` may be a list of arrays in time order, fed as one."""
        for b in self.feed_raw(frames):
            yield b.columns()

    def flush_arrays(self) -> dict[str, np.ndarray]:
        """As :meth:`flush`, as the table's columns."""
        return self.flush_raw().columns()

    def feed_raw(self, frames: np.ndarray | list[np.ndarray]) -> Iterator[Batch]:
        """As :meth:`feed_arrays`, each batch as the sampler's output (:class:`Batch`:
        its values and validity bits as the core wrote them, the columns on demand)."""
        for p in self._feed_parts(frames):
            yield self._batch([p])

    def flush_raw(self) -> Batch:
        """As :meth:`flush_arrays`, as a :class:`Batch`."""
        self._out.n = 0
        self._lib.hd_smp_flush(self._st, self._cfg, self._out)
        return self._batch([self._take()])

    def _feed_parts(self, frames: np.ndarray | list[np.ndarray]) -> Iterator[dict[str, np.ndarray]]:
        """The samples of a frame array (or of several in order, as if joined: they fill
        one output batch without being copied together), a batch whenever the output
        is full."""
        self._out.n = 0
        for piece in ([frames] if isinstance(frames, np.ndarray) else frames):
            f = np.ascontiguousarray(piece, dtype=fr.FRAME_DTYPE)
            n = len(f)
            if n == 0:
                continue
            cf = self._ffi.from_buffer("hd_can_frame[]", f)
            done = 0
            while done < n:
                got = self._lib.hd_smp_feed(self._st, self._cfg, self._mx, cf + done, n - done, self._out)
                if got < 0:  # an empty output could not take one frame's samples: make it larger
                    self._grow(2 * int(self._out.cap))
                    continue
                done += got
                if done < n:  # the output is full: hand it on
                    yield self._take()
                    self._out.n = 0
        if self._out.n:
            yield self._take()

    def flush(self) -> pd.DataFrame:
        """End of stream: close the open window if it holds any frame."""
        self._out.n = 0
        self._lib.hd_smp_flush(self._st, self._cfg, self._out)
        return self._table([self._take()])

    def attach(self, state) -> None:
        """Report on another ``hd_smp_state *`` from now on: the one inside the C node
        (hybridiag.can.node), which feeds it itself; stale samples come by count_stale."""
        self._st = state

    def count_stale(self, stale_bits: np.ndarray, t: np.ndarray) -> None:
        """Account stale samples (bit per input message, at sample times t)."""
        self._count_stale(np.asarray(stale_bits, dtype=np.uint32), np.asarray(t, dtype=np.float64))

    @property
    def anchor(self) -> float | None:
        return float(self._st.anchor) if self._st.anchored else None

    @property
    def k_open(self) -> int:
        return int(self._st.k_open)

    def t_of(self, k: np.ndarray) -> np.ndarray:
        assert self._st.anchored
        return (float(self._st.anchor) - self.Ts / 2) + np.asarray(k) * self.Ts

    @property
    def stats(self) -> SamplerStats:
        c = self._st.stats
        names = [m.name for m in self.inputs]
        inv = np.frombuffer(self._ffi.buffer(c.invalid_values), dtype=np.int64)[: len(self._signals)]
        invalid: dict[str, int] = {}
        for i in np.flatnonzero(inv):
            invalid[self._signals[i]] = invalid.get(self._signals[i], 0) + int(inv[i])
        return SamplerStats(
            **{k: int(getattr(c, k)) for k in _COUNTS},
            received={m: int(c.received[j]) for j, m in enumerate(names)},
            lost={m: int(c.lost[j]) for j, m in enumerate(names)},
            invalid_values=invalid,
            stale_samples=dict(self._stale_samples),
            stale_spans={k: [list(s) for s in v] for k, v in self._stale_spans.items()},
        )

    # ---- internals ----------------------------------------------------------------------
    def _grow(self, cap: int) -> None:
        cap = max(cap, int(np.ceil(self.max_gap / self.Ts)) + 8)
        ns = len(self.columns)
        self._buf = {
            "k": np.empty(cap, np.int64), "t": np.empty(cap), "t_close": np.empty(cap),
            "value": np.empty((cap, max(ns, 1))), "valid": np.empty(cap, np.uint32),
            "stale": np.empty(cap, np.uint32), "window": np.empty(cap, np.uint32),
        }
        ffi = self._ffi
        self._out = ffi.new("hd_smp_out *")
        self._keep = {k: ffi.from_buffer(v) for k, v in self._buf.items()}
        self._out.cap = cap
        self._out.k = ffi.cast("int64_t *", self._keep["k"])
        for k in ("t", "t_close", "value"):
            setattr(self._out, k, ffi.cast("double *", self._keep[k]))
        for k in ("valid", "stale", "window"):
            setattr(self._out, k, ffi.cast("uint32_t *", self._keep[k]))

    def _take(self) -> dict[str, np.ndarray]:
        n = int(self._out.n)
        return {k: v[:n].copy() for k, v in self._buf.items() if k != "window"}

    def _table(self, parts: list[dict[str, np.ndarray]]) -> pd.DataFrame:
        import pandas as pd

        data = self._columns(parts)
        del data[BLOCK]
        return pd.DataFrame(data)

    def _columns(self, parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
        """``t``, ``t_close`` and a column per slot (NaN where not valid)."""
        return self._batch(parts).columns()

    def _batch(self, parts: list[dict[str, np.ndarray]]) -> Batch:
        """The parts as one :class:`Batch`, its stale samples counted."""
        parts = [p for p in parts if len(p["t"])]
        if not parts:
            return Batch(None, self.columns)
        p = parts[0] if len(parts) == 1 else {k: np.concatenate([q[k] for q in parts]) for k in parts[0]}
        self._count_stale(p["stale"], p["t"])
        return Batch(p, self.columns)

    def _count_stale(self, stale_bits: np.ndarray, t: np.ndarray) -> None:
        """Stale samples and spans [t_first, t_last] per signal (those of a message go
        stale together), carried across calls."""
        for j, m in enumerate(self.inputs):
            stale = ((stale_bits >> np.uint32(j)) & 1).astype(bool)
            ns = int(np.count_nonzero(stale))
            if ns == 0:
                self._stale_open[j] = False
                continue
            edges = np.flatnonzero(np.diff(np.concatenate([[0], stale.astype(np.int8), [0]])))
            for s in m.signals:
                c = s.name
                self._stale_samples[c] = self._stale_samples.get(c, 0) + ns
                spans = self._stale_spans.setdefault(c, [])
                for a, e in zip(edges[::2], edges[1::2]):
                    if a == 0 and self._stale_open[j] and spans:
                        spans[-1][1] = float(t[e - 1])
                    else:
                        spans.append([float(t[a]), float(t[e - 1])])
            self._stale_open[j] = bool(stale[-1])


class Batch:
    """One batch of the sampler's output: ``t``, ``t_close``, ``value`` (samples x
    slots, the batch's own copy, as the core wrote it: a slot not valid holds whatever
    the core left there) and ``valid`` (bit i = slot i); :meth:`columns` gives the
    table's columns, the values NaN where not valid."""

    def __init__(self, p: dict[str, np.ndarray] | None, names: list[str]) -> None:
        ns = len(names)
        self.names = names
        if p is None:
            self.t, self.t_close = np.zeros(0), np.zeros(0)
            self.value, self.valid = np.zeros((0, ns)), np.zeros(0, np.uint32)
        else:
            self.t, self.t_close, self.valid = p["t"], p["t_close"], p["valid"]
            self.value = p["value"][:, :ns]
        self._cols: dict[str, np.ndarray] | None = None

    def __len__(self) -> int:
        return len(self.t)

    def columns(self) -> dict[str, np.ndarray]:
        """``t``, ``t_close``, a column per slot (NaN where not valid) and BLOCK, the
        slots as one (samples x slots) block (made NaN in place: made once)."""
        if self._cols is None:
            ns = len(self.names)
            value = self.value
            if len(self.t):
                bits = np.unpackbits(self.valid.astype("<u4", copy=False).view(np.uint8).reshape(-1, 4),
                                     axis=1, bitorder="little")[:, :ns]
                np.copyto(value, np.nan, where=bits == 0)
            data = {"t": self.t, "t_close": self.t_close}
            data.update({c: value[:, i] for i, c in enumerate(self.names)})
            data[BLOCK] = value
            self._cols = data
        return self._cols
