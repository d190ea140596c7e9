"""Batch replay: reader chunks -> DBC decode + ZOH sampler -> C diagnosis -> verdicts.

The same decode, sampler (:class:`hybridiag.can.sampler.Sampler`) and C step as the ECU
node, fed chunk by chunk: the sampler and the C state carry across chunks, so a chunked
replay gives the verdicts of an unchunked one, and memory is bounded by the chunk size
(plus whatever the caller keeps: :func:`replay` keeps the table, the CLI streams it).

Times. The output ``t`` is the sample time relative to the log's first sample
(``k * Ts``), so absolute and relative log times give the same table; the log time of
sample 0 is ``attrs['t0_log']``. ``start``/``end`` are seconds from the first frame.

Time jumps. A gap (or a step back) of more than ``max_gap`` seconds between frames
starts a new segment: the sampler and the diagnosis restart there, as they would after
a key-off (the signals were not on the bus in between, so no test may use them).
Shorter gaps stay inside the sampler, whose timeout makes the dependent tests invalid.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from hybridiag.can.frames import join
from hybridiag.can.sampler import DEFAULT_MAX_GAP
from hybridiag.errors import InputError
from hybridiag.formats.registry import DEFAULT_CHUNK, read_frames
from hybridiag.formats.report import ReadReport
from hybridiag.runtime import Diagnoser

from .columns import Fields, Inputs, Verdicts
from .passes import frame_scan, pack_inputs

if TYPE_CHECKING:  # tables are made on demand (stream(columnar=False), replay())
    import pandas as pd
from hybridiag.signals import DIAG_INPUTS
from hybridiag.systems import SYSTEMS, spec, systems_for

MAX_GAP_S = DEFAULT_MAX_GAP  # the sampler's rule, one value
# a gap shorter than a few periods would restart on every sample; a longer one than
# this makes the sampler hold (and emit) that many empty samples per frame
MAX_GAP_RANGE = (0.5, 600.0)
# |t| beyond this (~3000 years) is no clock's: at that magnitude a float64 cannot even
# tell 12.5 ms apart, so such frames are skipped and counted instead of sampled.
MAX_ABS_TIME_S = 1e11


def systems_of(system: str | Sequence[str], machine: str | None = None) -> tuple[str, ...]:
    """The systems to run: ``'all'`` is every system of the truck's ``machine`` (default
    'dc', the simulator's); a system named whose model is another machine than a
    ``machine`` given is an error (its tests would alarm on that truck, not diagnose it)."""
    if machine not in (None, "dc", "map"):
        raise InputError(f"unknown machine {machine!r} (choose from dc, map)")
    if isinstance(system, str):
        if system == "all":
            return systems_for(machine or "dc")
        system = (system,)
    bad = [s for s in system if s not in SYSTEMS]
    if bad or not system:
        raise InputError(
            f"unknown diagnosis system {', '.join(bad) or '(none)'} "
            f"(choose from {', '.join(SYSTEMS)}, all)"
        )
    if machine is not None:
        other = [s for s in system if spec(s).machine != machine]
        if other:
            raise InputError(
                f"{', '.join(other)} diagnose{'s' if len(other) == 1 else ''} the "
                f"{spec(other[0]).machine} machine, not the {machine} machine of --machine "
                f"(systems of the {machine} machine: {', '.join(systems_for(machine))})"
            )
    return tuple(system)


@dataclass
class Segment:
    t_start: float      # output time of its first sample, s
    t_end: float
    samples: int = 0


@dataclass
class ReplayInfo:
    """Everything learned besides the verdicts: what was read, skipped, lost, invalid."""

    path: str
    systems: tuple[str, ...]
    read: ReadReport
    t0_log: float | None = None
    sampler: dict = field(default_factory=dict)
    segments: list[Segment] = field(default_factory=list)
    time_jumps: list[tuple[float, float]] = field(default_factory=list)  # (t at, jump s)
    frames_outside: int = 0  # before --start / after --end
    reordered: int = 0       # frames out of time order, sorted back into place
    frame_kinds: dict = field(default_factory=dict)  # CAN FD / remote / error frames read

    def as_dict(self) -> dict:
        import dataclasses

        d = dataclasses.asdict(self)
        d["read"]["n_skipped"] = self.read.n_skipped
        return d

    def add_sampler_stats(self, stats) -> None:
        d = stats.as_dict()
        # the sampler's spans are in log time; the output's in time from sample 0
        t0 = self.t0_log or 0.0
        d["stale_spans"] = {k: [[a - t0, b - t0] for a, b in v]
                            for k, v in d.get("stale_spans", {}).items()}
        acc = self.sampler
        for k, v in d.items():
            if isinstance(v, dict):
                tgt = acc.setdefault(k, {})
                for kk, vv in v.items():
                    if isinstance(vv, list):
                        tgt.setdefault(kk, []).extend(vv)
                    else:
                        tgt[kk] = tgt.get(kk, 0) + vv
            else:
                acc[k] = acc.get(k, 0) + v


class _Segment:
    """One sampler + one Diagnoser per system, from a restart to the next."""

    def __init__(self, codec, systems, offset: float | None, info: ReplayInfo, max_gap: float) -> None:
        from hybridiag.can.sampler import Sampler

        self.sampler = Sampler(codec, max_gap=max_gap)
        self.diags = [Diagnoser(s) for s in systems]
        self.offset = offset    # output time of this segment's sample 0 (None: the first)
        self.info = info
        self.seg: Segment | None = None

    def run(self, frames: list[np.ndarray] | None) -> Iterator[tuple[Inputs, Verdicts]]:
        """(inputs, verdicts) of the samples these frames (pieces in order) complete
        (None: end of stream), in batches of bounded size."""
        s = self.sampler
        for batch in ([s.flush_raw()] if frames is None else s.feed_raw(frames)):
            if len(batch):
                yield self._diagnose(batch)

    def _diagnose(self, batch) -> tuple[Inputs, Verdicts]:
        s = self.sampler
        info = self.info
        t_log0 = float(s.t_of(0))
        if info.t0_log is None:
            info.t0_log = t_log0
        if self.offset is None:
            self.offset = t_log0 - info.t0_log
        k = np.rint((batch.t - t_log0) / s.Ts)
        t = self.offset + k * s.Ts

        def columns(t=t, batch=batch):  # the sampled inputs, made when asked for
            table = batch.columns()
            cols = {"t": t}
            for c in DIAG_INPUTS:
                cols[c] = table[c] if c in table else np.full(len(t), np.nan)
            return cols

        inputs = Inputs(("t", *DIAG_INPUTS), len(t), columns)
        # what Diagnoser.run does, with the C inputs packed once for all systems, from the
        # sampler's output, every system stepped in one call (one front end per sample)
        # and its verdicts written as columns
        packed = pack_inputs(self.diags[0], batch)
        rows = Diagnoser._run_all_columns(self.diags, packed)
        # None: calibrations of their own, each system stepped alone (as _run_all would)
        parts = [Fields(d, columns=c) for d, c in zip(self.diags, rows)] if rows is not None else \
            [Fields(d, records=d._run_packed(packed)) for d in self.diags]
        verdicts = Verdicts(t, list(zip(self.diags, parts)))
        if self.seg is None:
            self.seg = Segment(float(t[0]), float(t[-1]))
            info.segments.append(self.seg)
        self.seg.t_end = float(t[-1])
        self.seg.samples += len(t)
        return inputs, verdicts

    def close(self) -> Iterator[tuple[Inputs, Verdicts]]:
        yield from self.run(None)
        self.info.add_sampler_stats(self.sampler.stats)


def stream(
    path: str | os.PathLike,
    system: str | Sequence[str] = "ds1",
    *,
    start: float | None = None,
    end: float | None = None,
    dbc: str | None = None,
    chunk: int = DEFAULT_CHUNK,
    max_gap: float = MAX_GAP_S,
    info: ReplayInfo | None = None,
    progress: Callable[[int], None] | None = None,
    signal_map: dict[str, str] | None = None,
    columnar: bool = False,
) -> Iterator[tuple[pd.DataFrame, pd.DataFrame]]:
    """Yield (inputs, verdicts) tables chunk by chunk; fills ``info`` as it goes.

    ``columnar=True`` yields :class:`.columns.Inputs` and :class:`.columns.Verdicts`
    instead of DataFrames (their ``to_pandas()`` gives the tables): what the command
    uses, so that a replay to parquet builds no DataFrame.

    Raises InputError when nothing usable was found (no frames, none of the DBC's ids),
    and before reading the log when the DBC lacks a signal a system needs
    (hybridiag.can.dbccheck; ``signal_map`` maps a DBC's names onto the vocabulary).
    """
    chunks = _stream(path, system, start, end, dbc, chunk, max_gap, info, progress, signal_map)
    if columnar:
        return chunks
    return ((i.to_pandas(), v.to_pandas()) for i, v in chunks)


def _stream(path, system, start, end, dbc, chunk, max_gap, info, progress, signal_map):
    from hybridiag.can.codec import Codec
    from hybridiag.can.dbccheck import check_systems

    path = os.fspath(path)
    systems = systems_of(system)
    if start is not None and end is not None and end <= start:
        raise InputError(f"--end ({end}) must be after --start ({start})")
    codec = Codec(dbc, signal_map) if (dbc or signal_map) else Codec.default()
    if not codec.plant_messages():
        raise InputError(f"DBC {dbc}: it defines none of the plant's input messages")
    check_systems(codec, systems)
    report = ReadReport(path)
    info = info if info is not None else ReplayInfo(path, systems, report)
    info.read = report
    if not MAX_GAP_RANGE[0] <= max_gap <= MAX_GAP_RANGE[1]:  # NaN fails too
        raise InputError(f"max_gap must be in [{MAX_GAP_RANGE[0]:g}, {MAX_GAP_RANGE[1]:g}] s, not {max_gap}")
    seg = _Segment(codec, systems, None, info, max_gap)
    order = _Reorder(info)
    t_first: float | None = None
    t_prev: float | None = None
    probe: np.ndarray | None = None  # the first frames, to say what did not match if none is used
    for frames in read_frames(path, chunk=chunk, report=report):
        if progress is not None:
            progress(frames.size)
        if frames.size == 0:
            continue
        # one pass: the time range, the range of the steps between frames, the flags
        t_lo, t_hi, d_lo, d_hi, flags = frame_scan(frames)
        if flags:
            _count_kinds(info, frames)
        if probe is None or (probe.size < 20_000 and not info.segments):
            probe = frames[:20_000] if probe is None else join((probe, frames[:20_000]))
        t = frames["t"]
        # NaN, inf, or beyond any clock (the range says when none is: NaN fails it too)
        bad = None if (t_lo >= -MAX_ABS_TIME_S and t_hi <= MAX_ABS_TIME_S) else \
            ~(np.abs(t) <= MAX_ABS_TIME_S)
        cut = False  # frames were left out: the steps' range is the remaining frames'
        if bad is not None and bad.any():
            report.skip("frames with an impossible time", int(bad.sum()))
            frames, t = frames[~bad], t[~bad]
            cut = True
            if frames.size == 0:
                continue
        if t_first is None:
            t_first = float(t[0])
        if start is not None or end is not None:
            rel = t - t_first
            keep = np.ones(t.size, dtype=bool)
            if start is not None:
                keep &= rel >= start
            if end is not None:
                keep &= rel < end
            info.frames_outside += int((~keep).sum())
            if end is not None and (rel >= end).all():
                break  # past --end: the rest of the file is not read
            frames, t = frames[keep], t[keep]
            cut = True
            if frames.size == 0:
                continue
        if cut:
            d = np.diff(t)
            d_lo, d_hi = (float(d.min()), float(d.max())) if d.size else (0.0, 0.0)
        # the usual chunk: no step between consecutive frames beyond max_gap (the
        # steps' range; its sign also says whether it is in order)
        if (t_prev is None or abs(float(t[0]) - t_prev) <= max_gap) and -max_gap <= d_lo and d_hi <= max_gap:
            t_prev = float(t[-1])
            yield from _fed(seg, order.push(frames, ordered=d_lo >= 0))
            continue
        # segment boundaries: |step| > max_gap between consecutive frames (file order)
        prev = np.concatenate(([t_prev if t_prev is not None else t[0]], t[:-1]))
        jumps = np.flatnonzero(np.abs(t - prev) > max_gap)
        if jumps.size:
            out = _time_outliers(t, prev, jumps, max_gap)
            if out.any():  # a few frames stamped far off, the rest on time: bad frames, not jumps
                report.skip("frames with an outlying time", int(out.sum()))
                frames, t = frames[~out], t[~out]
                if frames.size == 0:
                    continue
                prev = np.concatenate(([t_prev if t_prev is not None else t[0]], t[:-1]))
                jumps = np.flatnonzero(np.abs(t - prev) > max_gap)
        t_prev = float(t[-1])
        bounds = [0, *jumps.tolist(), t.size]
        for n_piece, (lo, hi) in enumerate(zip(bounds[:-1], bounds[1:])):
            if n_piece > 0:  # a jump before this piece: finish the segment, start another
                yield from _fed(seg, order.flush())
                yield from seg.close()
                before = float(t[lo - 1] if lo > 0 else prev[0])
                at = before - (info.t0_log if info.t0_log is not None else before)
                info.time_jumps.append((at, float(t[lo]) - before))
                seg = _Segment(codec, systems, None, info, max_gap)
                order = _Reorder(info)
            if hi > lo:
                yield from _fed(seg, order.push(frames[lo:hi]))
    yield from _fed(seg, order.flush())
    yield from seg.close()
    _check_usable(info, codec, probe)


_KINDS = (("CAN FD", 4), ("remote", 2), ("error", 1))  # FLAG_FD, FLAG_REMOTE, FLAG_ERROR


def _count_kinds(info: ReplayInfo, frames: np.ndarray) -> None:
    f = frames["flags"]
    if not f.any():
        return
    for name, bit in _KINDS:
        n = int(np.count_nonzero(f & bit))
        if n:
            info.frame_kinds[name] = info.frame_kinds.get(name, 0) + n


def _kinds_text(info: ReplayInfo) -> str:
    k = info.frame_kinds
    return ", ".join(f"{k[name]} {name}" for name, _ in _KINDS if k.get(name))


def _mismatch(codec, probe: np.ndarray | None) -> str:
    """Which messages of the DBC the log's frames fail, and how (from the first frames)."""
    from hybridiag.can import codec as cd

    if probe is None or probe.size == 0:
        return ""
    dec = codec.decode(probe)
    parts = []
    for i in np.unique(dec.msg[dec.msg >= 0]):
        m = codec.messages[int(i)]
        pos = dec.msg == i
        n = int(pos.sum())
        bad_dlc = pos & (dec.status == cd.BAD_DLC)
        if bad_dlc.any():
            seen = np.unique(probe["dlc"][bad_dlc])
            parts.append(f"{m.name}: {int(bad_dlc.sum())} of {n} frames "
                         f"{'/'.join(str(int(x)) for x in seen[:3])} bytes long, the DBC says {m.dlc}")
        bad_crc = int((pos & (dec.status == cd.BAD_CRC)).sum())
        if bad_crc:
            parts.append(f"{m.name}: {bad_crc} of {n} frames fail its checksum")
    return "; ".join(parts[:6]) + (f"; ... ({len(parts)} messages)" if len(parts) > 6 else "")


# At most this many consecutive frames stamped away from the timeline, which then goes on
# where it was, are outliers (a logger's glitch), not two jumps of the clock.
OUTLIER_MAX_FRAMES = 16


def _time_outliers(t: np.ndarray, prev: np.ndarray, jumps: np.ndarray, max_gap: float) -> np.ndarray:
    """Mask of the frames between a jump away and a jump back to within ``max_gap`` of
    the time before it, at most OUTLIER_MAX_FRAMES frames later."""
    out = np.zeros(t.size, dtype=bool)
    js = jumps.tolist()
    i = 0
    while i < len(js):
        j = js[i]
        before = prev[j]
        for k in range(i + 1, len(js)):
            j2 = js[k]
            if j2 - j > OUTLIER_MAX_FRAMES:
                break
            if abs(t[j2] - before) <= max_gap:
                out[j:j2] = True
                i = k
                break
        i += 1
    return out


def _fed(seg: _Segment, frames: np.ndarray | list[np.ndarray]):
    """Feed frames (an array, or pieces in order) to the segment."""
    pieces = [frames] if isinstance(frames, np.ndarray) else frames
    pieces = [p for p in pieces if p.size]
    if pieces:
        yield from seg.run(pieces)


class _Reorder:
    """Puts frames back in time order before the sampler, across chunk edges.

    Loggers that merge channels (or buses that deliver late) write frames slightly out
    of time order; the sampler, clocked by timestamps, needs them in order. The newest
    ``HOLD_S`` seconds of frames are held back until the next chunk, so a frame that
    is at most that late is sorted into place whatever the chunking; later ones reach
    the sampler late and are counted there. In-order logs pass untouched.
    """

    HOLD_S = 1.0

    def __init__(self, info: ReplayInfo) -> None:
        self.info = info
        self.pending: np.ndarray | None = None
        self.run_max = -np.inf

    def push(self, frames: np.ndarray, ordered: bool | None = None) -> list[np.ndarray]:
        """The frames now in order, as pieces to feed one after the other (in-order
        frames are not copied: the held-back tail and the new chunk's head are handed on
        as they are, where concatenating them copied every frame once more). ``ordered``:
        whether the frames' times never decrease, when the caller knows."""
        t = frames["t"]
        if ordered is None:
            ordered = bool((t[1:] >= t[:-1]).all())
        if t[0] >= self.run_max and ordered:
            late = 0  # the usual case, checked without a running maximum
            self.run_max = float(t[-1])
        else:
            rm = np.maximum.accumulate(np.concatenate(([self.run_max], t)))
            late = int(np.count_nonzero(t < rm[:-1]))
            self.run_max = float(rm[-1])
        self.info.reordered += late
        pend = self.pending
        if pend is not None and not pend.size:
            pend = None
        hold = float(t[-1]) - self.HOLD_S
        if not late and (pend is None or t[0] >= pend["t"][-1]):
            # in order across the edge too: cut in the new frames if the held tail goes
            # out whole, else in the tail (a chunk shorter than HOLD_S)
            if pend is None or pend["t"][-1] <= hold:
                cut = int(np.searchsorted(t, hold, side="right"))
                self.pending = frames[cut:]
                return [p for p in (pend, frames[:cut]) if p is not None and p.size]
            cut = int(np.searchsorted(pend["t"], hold, side="right"))
            self.pending = join((pend[cut:], frames))
            return [pend[:cut]] if cut else []
        p = frames if pend is None else join((pend, frames))
        p = p[np.argsort(p["t"], kind="stable")]
        cut = int(np.searchsorted(p["t"], p["t"][-1] - self.HOLD_S, side="right"))
        self.pending = p[cut:]
        return [p[:cut]]

    def flush(self) -> np.ndarray:
        p = self.pending
        self.pending = None
        self.run_max = -np.inf
        from hybridiag.can.frames import empty

        return p if p is not None else empty(0)


# Above this share of the frames with known ids failing their checksum or length, the
# DBC does not describe the log (a log's own damage stays far below it), and verdicts
# from the frames that happen to pass would be wrong.
MAX_BAD_FRAME_SHARE = 0.10


def _check_usable(info: ReplayInfo, codec, probe: np.ndarray | None = None) -> None:
    r, s = info.read, info.sampler
    where = f"{r.path}: "
    known = s.get("frames_in", 0) - s.get("unknown_ids", 0) - s.get("error_frames", 0)
    bad = s.get("bad_checksum", 0) + s.get("bad_dlc", 0)
    if info.segments and known > 0 and bad > MAX_BAD_FRAME_SHARE * known:
        raise InputError(
            f"{where}the DBC does not match the log: {bad} of {known} frames with known ids "
            f"({100.0 * bad / known:.0f} %) have a wrong checksum ({s.get('bad_checksum', 0)}) "
            f"or length ({s.get('bad_dlc', 0)})" + _detail(codec, probe)
        )
    if r.frames == 0:
        extra = f" ({r.summary()})" if (r.skipped or r.error) else ""
        raise InputError(f"{where}no CAN frames found{extra}")
    if not info.segments:
        if info.frames_outside and info.frames_outside >= r.frames:
            raise InputError(f"{where}no frames between --start and --end")
        k = info.frame_kinds
        not_data = k.get("remote", 0) + k.get("error", 0)
        if not_data >= r.frames:
            raise InputError(f"{where}no data frames to diagnose: all {r.frames} frames are "
                             f"remote or error frames ({_kinds_text(info)})")
        known = s.get("frames_in", 0) - s.get("unknown_ids", 0) - s.get("error_frames", 0)
        kinds = f", {_kinds_text(info)}" if k else ""
        if s.get("frames_used", 0) == 0 and known <= 0:
            raise InputError(
                f"{where}none of the DBC's input messages in the log "
                f"({r.frames} frames: {s.get('unknown_ids', 0)} with ids the DBC does not "
                f"define{kinds})"
            )
        raise InputError(
            f"{where}the DBC does not match the log: of {known} frames with known ids, "
            f"{s.get('bad_dlc', 0)} have a wrong length and {s.get('bad_checksum', 0)} a "
            f"wrong checksum{kinds}" + _detail(codec, probe)
        )


def _detail(codec, probe: np.ndarray | None) -> str:
    detail = _mismatch(codec, probe)
    return f" ({detail})" if detail else ""


def replay(
    path: str | os.PathLike,
    system: str | Sequence[str] = "ds1",
    start: float | None = None,
    end: float | None = None,
    dbc: str | None = None,
    *,
    chunk: int = DEFAULT_CHUNK,
    max_gap: float = MAX_GAP_S,
    with_inputs: bool = False,
    signal_map: dict[str, str] | None = None,
) -> pd.DataFrame:
    """Replay a CAN log or MCAP through the diagnosis; the per-sample verdict table.

    Columns are those of :meth:`hybridiag.Diagnoser.run` (``t``, ``r_/T_/Tn_/valid_/
    alarm_<sys>_<test>``, ``diag_<sys>``, ``dtc_<sys>``), one set per system for
    ``'all'``, joined on ``t``; ``with_inputs=True`` adds the sampled input signals.
    ``attrs['replay']`` holds the :class:`ReplayInfo` as a dict (frames read, skips,
    sampler statistics with lost frames and invalid spans, segments, time jumps).
    """
    import pandas as pd

    info = ReplayInfo(os.fspath(path), systems_of(system), ReadReport(os.fspath(path)))
    parts = []
    for inputs, verdicts in stream(
        path, system, start=start, end=end, dbc=dbc, chunk=chunk, max_gap=max_gap, info=info,
        signal_map=signal_map,
    ):
        parts.append(
            pd.concat([verdicts, inputs.drop(columns="t")], axis=1) if with_inputs else verdicts
        )
    out = pd.concat(parts, ignore_index=True)
    out.attrs["t0_log"] = info.t0_log
    out.attrs["replay"] = info.as_dict()
    return out
