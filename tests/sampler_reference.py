"""Reference model of the sampler, in numpy: the implementation before the C one.

hybridiag.can.sampler runs csrc/hd_sampler.c; this vectorised numpy version of the same
rules is kept as an independent model that tests compare the C sampler with, sample for
sample and counter for counter. One rule differs on purpose: here a time jump is looked
for between consecutive frames of any id; the C sampler looks between input frames
(a silence of the inputs, whatever else is on the bus). Tests avoid that corner.

The rules are stated in csrc/hd_sampler.h; usage is that of hybridiag.can.sampler.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from hybridiag import signals as S
from hybridiag.can import codec as cd
from hybridiag.can.sampler import SamplerStats

DEFAULT_TIMEOUT_CYCLES = 5
DEFAULT_MAX_GAP = 60.0  # s: a longer silence (or a jump back) anchors the grid anew


# the statistics are the C sampler's own dataclass: the comparison is field for field


class Sampler:
    """Stateful ZOH sampler; see the module docstring."""

    def __init__(self, codec: cd.Codec | None = None, Ts: float = cd.TS,
                 timeout: float | None = None, close_early: bool = True,
                 max_gap: float = DEFAULT_MAX_GAP, align: bool = True,
                 align_tol: float | None = None, align_lag: float = 2 * cd.TS,
                 schedule: bool = True, sched_hold: float = 2 * cd.TS):
        self.codec = codec or cd.Codec.default()
        self.max_gap = float(max_gap)
        self.Ts = float(Ts)
        self.timeout = float(timeout) if timeout is not None else DEFAULT_TIMEOUT_CYCLES * self.Ts
        self.close_early = close_early
        self.inputs = self.codec.plant_messages()
        self._input_pos = {m.index: j for j, m in enumerate(self.inputs)}
        self._lut = np.full(len(self.codec.messages) + 1, -1, dtype=np.int16)
        for m in self.inputs:
            self._lut[m.index] = self._input_pos[m.index]
        signals = [s.name for m in self.inputs for s in m.signals]
        self.columns = [c for c in S.DIAG_INPUTS if c in signals] + \
            [c for c in signals if c not in S.DIAG_INPUTS]
        self._full = (1 << len(self.inputs)) - 1
        self.anchor: float | None = None
        self.k_open = 0
        self.seen = 0                                    # bitmask of inputs seen in the open window
        self.align = align
        self.align_tol = 1.5 * cd.STAGGER if align_tol is None else float(align_tol)
        self.align_lag = min(float(align_lag), self.timeout)
        self.last_v = {c: np.nan for c in signals}
        self.last_t = {c: -np.inf for c in signals}
        self.prev_v = {c: np.nan for c in signals}     # the frame before the last (alignment)
        self.prev_t = {c: -np.inf for c in signals}
        self.last_cnt: dict[int, int] = {}
        self.last_msg_k: dict[int, int] = {}
        # "Schedule" (csrc/hd_sampler.h): per message its cycle, backlog, and the state of
        # its frames off schedule (until when its samples are invalid, since the anchor,
        # the window of the last one)
        self.cycle = {m.index: (float(m.cycle_s or 0.0) if schedule else 0.0) for m in self.inputs}
        self.sched_hold = float(sched_hold)
        self.behind: dict[int, float] = {m.index: 0.0 for m in self.inputs}
        self.off_until: dict[int, float] = {m.index: 0.0 for m in self.inputs}
        self.off_seen: dict[int, bool] = {m.index: False for m in self.inputs}
        self.off_k: dict[int, int | None] = {m.index: None for m in self.inputs}
        self.nonempty: set[int] = set()                  # the last windows that had input frames
        self.last_frame_t = -np.inf
        self.stats = SamplerStats(lost={m.name: 0 for m in self.inputs},
                                  received={m.name: 0 for m in self.inputs})
        self._stale_open: dict[str, bool] = {c: False for c in signals}

    # ---- public -------------------------------------------------------------------------
    def feed(self, frames: np.ndarray) -> pd.DataFrame:
        """Take a frame array; return the samples it completed (maybe none).

        A silence longer than ``max_gap`` (or a jump back in time by as much) closes the
        open sample and anchors the grid anew at the next frame, instead of filling hours
        with stale samples; the labels ``t`` follow the new frames.
        """
        t = frames["t"]
        finite = np.isfinite(t)
        if not finite.all():
            self.stats.bad_time += int(np.count_nonzero(~finite))
            frames, t = frames[finite], t[finite]
        if len(frames) == 0:
            return self._feed(frames, flush=False)
        prev = np.concatenate([[self.last_frame_t if np.isfinite(self.last_frame_t) else t[0]], t[:-1]])
        jumps = np.flatnonzero(np.abs(t - prev) > self.max_gap)
        if len(jumps) == 0:
            return self._feed(frames, flush=False)
        parts, start = [], 0
        for c in jumps:
            parts.append(self._feed(frames[start:c], flush=False))
            parts.append(self._restart())
            start = c
        parts.append(self._feed(frames[start:], flush=False))
        return pd.concat([p for p in parts if len(p)] or [parts[0]], ignore_index=True)

    def _restart(self) -> pd.DataFrame:
        out = self._feed(None, flush=True)
        self.stats.restarts += 1
        self.anchor = None
        self.k_open = 0
        self.seen = 0
        self.last_t = {c: -np.inf for c in self.last_t}
        self.prev_t = {c: -np.inf for c in self.prev_t}
        self.last_cnt.clear()
        self.last_msg_k.clear()
        for i in self.behind:
            self.behind[i], self.off_seen[i], self.off_k[i] = 0.0, False, None
        self.nonempty = set()
        return out

    def flush(self) -> pd.DataFrame:
        """End of stream: close the open window if it holds any frame."""
        return self._feed(None, flush=True)

    def t_of(self, k: np.ndarray) -> np.ndarray:
        assert self.anchor is not None
        return (self.anchor - self.Ts / 2) + np.asarray(k) * self.Ts

    # ---- internals ----------------------------------------------------------------------
    def _feed(self, frames: np.ndarray | None, flush: bool) -> pd.DataFrame:
        st = self.stats
        if frames is None or len(frames) == 0:
            if flush and self.seen and self.anchor is not None:
                ks = np.array([self.k_open])
                self.k_open += 1
                self.seen = 0
                return self._table(ks, {}, np.array([self.last_frame_t]))
            return self._table(np.zeros(0, dtype=np.int64), {}, np.zeros(0))
        dec = self.codec.decode(frames)
        st.frames_in += len(frames)
        st.unknown_ids += dec.count(cd.UNKNOWN_ID)
        st.error_frames += dec.count(cd.ERROR_FRAME)
        st.bad_dlc += dec.count(cd.BAD_DLC)
        st.bad_checksum += dec.count(cd.BAD_CRC)
        for k, v in dec.invalid_values.items():
            st.invalid_values[k] = st.invalid_values.get(k, 0) + v
        # usable input frames, in arrival order
        ok = dec.status == cd.OK
        j_all = np.where(ok, self._lut[dec.msg], -1)
        st.frames_other += int(np.count_nonzero(ok & (j_all < 0)))
        use = np.flatnonzero(j_all >= 0)
        st.frames_used += len(use)
        if len(use) == 0:
            return self._feed(None, flush)
        j = j_all[use].astype(np.int64)
        t = frames["t"][use].astype(np.float64)
        if self.anchor is None:
            self.anchor = float(t[0])
        kn = np.floor((t - self.anchor) / self.Ts + 0.5).astype(np.int64)
        k = k0 = np.maximum.accumulate(np.maximum(kn, self.k_open))
        off = np.zeros(len(k), dtype=bool)
        # the open window carried from the last chunk already holds a frame off schedule
        open_off = bool(self.seen) and any(w == self.k_open for w in self.off_k.values())
        if self.close_early:
            # a window holding frames off schedule does not close early, and which frames
            # are off depends (through the counter's unwrapping) on the windows: iterate
            # to the windows that agree with the frames they make off schedule
            for _ in range(100):
                k = self._close_early(k0, j, off, open_off)
                new = self._off_frames(dec, use, k, t)
                if np.array_equal(new, off):
                    break
                off = new
            else:
                raise RuntimeError("the windows and the frames off schedule do not settle")
        else:
            off = self._off_frames(dec, use, k, t)
        st.late_frames += int(np.count_nonzero(k > kn))
        # which windows closed: all before the last one; the last one if complete
        k_last = int(k[-1])
        in_last = k == k_last
        mask_last = int(np.bitwise_or.reduce(np.left_shift(1, j[in_last])))
        if k_last == self.k_open:
            mask_last |= self.seen
        complete = self.close_early and bool(self._completion(k, j, off, open_off)[1][-1] < len(k))
        k_end = k_last + 1 if (complete or flush) else k_last
        ks = np.arange(self.k_open, k_end, dtype=np.int64)
        # closing time of each sample: the frame that completed it, else the first frame of
        # a later window, else (flush) the last frame
        t_close = np.full(len(ks), t[-1])
        # per sample, the input (-1: none) whose frame off schedule closed it: its message
        # is invalid in it (csrc/hd_sampler.h "Schedule")
        closed_off = np.full(len(ks), -1, dtype=np.int64)
        if len(ks):
            nxt = np.searchsorted(k, ks, side="right")
            has_next = nxt < len(k)
            t_close[has_next] = t[nxt[has_next]]
            by_next = has_next.copy()
            if self.close_early:
                wins, comp = self._completion(k, j, off, open_off)
                w = np.searchsorted(wins, ks)
                w = np.minimum(w, len(wins) - 1)
                hit = (wins[w] == ks) & (comp[w] < len(k))
                t_close[hit] = t[comp[w[hit]]]
                by_next &= ~hit
            at = nxt[by_next]
            closed_off[by_next] = np.where(off[at], j[at], -1)
        wins = set(np.unique(k).tolist()) | self.nonempty
        carried = {i: (self.off_until[i], self.off_seen[i], self.off_k[i]) for i in self.off_until}
        per_msg = self._per_message(dec, use, j, k, t, wins)
        self._carried = carried
        self._count_missing(ks, k, j)
        self.nonempty = set(sorted(wins)[-2:])
        out = self._table(ks, per_msg, t_close, closed_off)
        self.k_open = k_end
        self.seen = 0 if k_end > k_last else mask_last
        self.last_frame_t = float(t[-1])
        return out

    def _count_missing(self, ks: np.ndarray, k: np.ndarray, j: np.ndarray) -> None:
        """Lost frames of the messages without counter (EEC1, ETC2): closed samples whose
        window had input frames but none of that message. A window without any input frame
        is a timing gap (jitter), not a lost frame."""
        plain = [(jj, m) for jj, m in enumerate(self.inputs) if m.counter is None]
        if not len(ks) or not plain:
            return
        masks = np.zeros(len(ks), dtype=np.int64)
        lo = np.searchsorted(k, ks, side="left")
        hi = np.searchsorted(k, ks, side="right")
        bits = np.left_shift(np.int64(1), j.astype(np.int64))
        has = hi > lo
        if has.any():
            # the emitted windows with frames are contiguous in frame order
            masks[has] = np.bitwise_or.reduceat(bits[: hi[has][-1]], lo[has])
        if ks[0] == self.k_open:
            masks[0] |= self.seen
        for jj, m in plain:
            self.stats.lost[m.name] += int(np.count_nonzero((masks != 0) & (((masks >> jj) & 1) == 0)))

    def _completion(self, k: np.ndarray, j: np.ndarray, off: np.ndarray, open_off: bool
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Windows present in ``k`` and, per window, the position of the frame that completed
        its set of inputs and closed it (``len(k)`` if it never did: it never had all of
        them, or a frame off schedule came in it first (``off``; ``open_off``: the open
        window's frames of earlier chunks had one))."""
        M, n = len(self.inputs), len(k)
        k0 = k[0]
        key = (k - k0) * M + j
        uniq, first = np.unique(key, return_index=True)
        win = uniq // M + k0
        wins, start = np.unique(win, return_index=True)
        count = np.diff(np.append(start, len(win)))
        last_first = np.maximum.reduceat(first, start)
        if wins[0] == self.k_open and self.seen:
            # inputs already seen in the open window count as present, and their frames in
            # this chunk complete nothing
            jj = uniq[start[0]:start[0] + count[0]] % M
            fresh = ((self.seen >> jj) & 1) == 0
            count = count.copy()
            count[0] = int(np.count_nonzero(fresh)) + bin(self.seen).count("1")
            last_first = last_first.copy()
            ff = first[start[0]:start[0] + len(jj)]
            last_first[0] = ff[fresh].max() if fresh.any() else -1
        comp = np.full(len(wins), n, dtype=np.int64)
        done = count == M
        comp[done] = last_first[done]
        first_off = np.full(len(wins), n, dtype=np.int64)
        at = np.flatnonzero(off)
        if len(at):
            np.minimum.at(first_off, np.searchsorted(wins, k[at]), at)
        comp[first_off <= comp] = n
        if wins[0] == self.k_open and self.seen and open_off:
            comp[0] = n
        return wins, comp

    def _close_early(self, k: np.ndarray, j: np.ndarray, off: np.ndarray, open_off: bool) -> np.ndarray:
        """Move frames that come after their window closed early into the next window."""
        idx = np.arange(len(k))
        while True:
            wins, comp = self._completion(k, j, off, open_off)
            shift = idx > comp[np.searchsorted(wins, k)]
            if not shift.any():
                return k
            k = np.maximum.accumulate(k + shift)

    def _used_frames(self, dec: cd.Decoded, use: np.ndarray):
        """Per input message with frames: (message, positions of its frames in ``use``)."""
        pos_in_use = np.full(len(dec.status), -1, dtype=np.int64)
        pos_in_use[use] = np.arange(len(use))
        for m in self.inputs:
            p = dec.pos.get(m.index)
            if p is None or len(p) == 0:
                continue
            q = pos_in_use[p]
            yield m, q[q >= 0]

    def _per_message(self, dec: cd.Decoded, use: np.ndarray, j: np.ndarray, k: np.ndarray,
                     t: np.ndarray, nonempty: set[int]
                     ) -> dict[int, tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]]:
        """Per input message: (window, time, values) of its used frames; counts lost frames."""
        out = {}
        for m, q in self._used_frames(dec, use):
            vals = {name: v for name, v in dec.values[m.index].items()}
            out[m.index] = (k[q], t[q], vals)
            self.stats.received[m.name] += len(q)
            # lost frames of counted messages, from the counter, unwrapped by the sampler
            # windows between two frames (windows advance one per sample whether frames
            # come on the grid or faster: SocketCAN stamps wall time, an as-fast-as-possible
            # run compresses it)
            kk = k[q]
            prev_k = self.last_msg_k.get(m.index)
            steps, nstep, nsched = self._steps(m, dec, kk)
            if m.counter is not None:
                self.stats.lost[m.name] += int(np.sum(np.maximum(nstep - 1, 0)))
                self.last_cnt[m.index] = int(dec.counter[m.index][-1])
            elif prev_k is not None or len(kk) > 1:
                # a window skipped, not lost: the next frame two windows on, < 1.5 Ts later
                # (the window between had input frames, so it was counted as missing)
                first = m.signals[0].name
                tt = t[q]
                prev_t = np.concatenate([[self.last_t[first]], tt[:-1]]) if prev_k is not None else tt[:-1]
                cur_k, cur_t = (kk, tt) if prev_k is not None else (kk[1:], tt[1:])
                skip = (steps == 2) & np.isin(cur_k - 1, list(nonempty)) & (cur_t - prev_t < 1.5 * self.Ts)
                self.stats.lost[m.name] -= int(np.count_nonzero(skip))
            out[m.index] += (self._schedule(m, kk, t[q], nsched, prev_k is not None)[:3],)
            self.last_msg_k[m.index] = int(kk[-1])
        return out

    def _steps(self, m, dec: cd.Decoded, kk: np.ndarray):
        """Message m's frames in windows kk: window steps, counter steps (None without a
        counter) and the counter steps the schedule counts (1 without a counter), of every
        frame after the first (the first too when a frame was carried)."""
        prev_k = self.last_msg_k.get(m.index)
        steps = np.diff(kk if prev_k is None else np.concatenate([[prev_k], kk]))
        nsched = np.ones(len(steps), dtype=np.int64)
        nstep = None
        if m.counter is not None:
            # counter step d (mod 16), unwrapped by the window step: a gap of 16 frames
            # or more would otherwise look like no gap at all
            c = dec.counter[m.index].astype(np.int64)
            prev = self.last_cnt.get(m.index)
            d = np.diff(c if prev is None else np.concatenate([[prev], c])) % 16
            nstep = d + 16 * np.round((steps - d) / 16.0).astype(np.int64)
            nsched = np.where(nstep > 1, nstep, 1)
        return steps, nstep, nsched

    def _off_frames(self, dec: cd.Decoded, use: np.ndarray, k: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Per used frame: off its message's schedule, were the frames in windows k (no
        state changes)."""
        off = np.zeros(len(use), dtype=bool)
        for m, q in self._used_frames(dec, use):
            _, _, nsched = self._steps(m, dec, k[q])
            off[q] = self._schedule(m, k[q], t[q], nsched, m.index in self.last_msg_k, commit=False)[3]
        return off

    def _schedule(self, m, kk: np.ndarray, tt: np.ndarray, nsched: np.ndarray, carried: bool,
                  commit: bool = True):
        """Per frame of message m (csrc/hd_sampler.h "Schedule"): off_until and off_seen after
        it; the windows of its frames off schedule; whether it is off schedule. nsched:
        counter steps of the frames after the first one (the first one too when a frame was
        carried). commit: keep the message's new state."""
        i, c = m.index, self.cycle[m.index]
        n = len(tt)
        ou, os_, is_off = np.empty(n), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        off_k = []
        behind, until, seen, last_k = self.behind[i], self.off_until[i], self.off_seen[i], self.off_k[i]
        prev_t = self.last_t[m.signals[0].name] if carried else None
        steps = list(nsched) if carried else [None] + list(nsched)
        for f in range(n):
            if c > 0.0 and prev_t is not None:
                dt = float(tt[f]) - prev_t
                nc = float(steps[f]) * c
                b0 = behind
                b = b0 + dt - nc - c / 8.0
                behind = (b if b < 1e6 else 1e6) if b > 0.0 else 0.0
                if (dt < c / 2.0 and b0 >= c) or (m.counter is not None and dt > nc + c):
                    until, seen, last_k = float(tt[f]) + self.sched_hold, True, int(kk[f])
                    off_k.append(int(kk[f]))
                    is_off[f] = True
            prev_t = float(tt[f])
            ou[f], os_[f] = until, seen
        if commit:
            self.behind[i], self.off_until[i], self.off_seen[i], self.off_k[i] = behind, until, seen, last_k
            self.stats.off_schedule_frames += len(off_k)
        return ou, os_, np.array(off_k, dtype=np.int64), is_off

    def _table(self, ks: np.ndarray, per_msg: dict, t_close: np.ndarray,
               closed_off: np.ndarray | None = None) -> pd.DataFrame:
        n = len(ks)
        data: dict[str, np.ndarray] = {}
        if n:
            data["t"] = self.t_of(ks)
            data["t_close"] = t_close
        else:
            data["t"] = np.zeros(0)
            data["t_close"] = np.zeros(0)
        # the instant a sample is taken: the end of its window, or earlier the frame that
        # closed it (when frames come faster than the grid, e.g. an as-fast-as-possible run
        # on SocketCAN, whose kernel stamps are wall time)
        b = np.minimum(self.anchor + self.Ts / 2 + ks * self.Ts, t_close) if n else np.zeros(0)
        # per message and sample: its last two frames (time, values), the carried ones
        # (from earlier chunks) in front of this chunk's
        msg: list[tuple] = []
        carried = getattr(self, "_carried", None) or {
            i: (self.off_until[i], self.off_seen[i], self.off_k[i]) for i in self.off_until}
        self._carried = None
        off_any = np.zeros(n, dtype=bool)
        for m in self.inputs:
            got = per_msg.get(m.index)
            first = m.signals[0].name  # a message's signals arrive, and go stale, together
            none = (np.zeros(0), np.zeros(0, dtype=bool), np.zeros(0, np.int64))
            kf, tf, vals, sched = got if got is not None else (np.zeros(0, np.int64), np.zeros(0), {}, none)
            cu, cs, ck = carried[m.index]
            OU = np.concatenate([[cu, cu], sched[0]])
            OS = np.concatenate([[cs, cs], sched[1]])
            offk = np.concatenate([[ck] if ck is not None else [], sched[2]]).astype(np.int64)
            T = np.concatenate([[self.prev_t[first], self.last_t[first]], tf])
            V = {s.name: np.concatenate([[self.prev_v[s.name], self.last_v[s.name]],
                                         vals.get(s.name, np.zeros(0))]) for s in m.signals}
            e = (np.searchsorted(kf, ks, side="right") - 1) + 2 if n else np.zeros(0, np.int64)
            tl, tp = T[e], T[e - 1]
            stale = (b - tl) > self.timeout + 1e-9 if n else np.zeros(0, dtype=bool)
            if n:
                off = ~stale & OS[e] & ((b <= OU[e]) | np.isin(ks, offk))
                if closed_off is not None:
                    off |= ~stale & (closed_off == self._input_pos[m.index])
                off_any |= off
            else:
                off = np.zeros(0, dtype=bool)
            msg.append((m, tl, tp, {c: (v[e], v[e - 1]) for c, v in V.items()}, stale, off))
            for c, v in V.items():
                self.last_v[c], self.prev_v[c] = float(v[-1]), float(v[-2])
                self.last_t[c], self.prev_t[c] = float(T[-1]), float(T[-2])
        # the common instant (csrc/hd_sampler.h "Alignment")
        self.stats.off_schedule_samples += int(np.count_nonzero(off_any))
        fresh_t = [np.where(st, np.inf, tl) for _, tl, _, _, st, _ in msg]
        tau = np.min(fresh_t, axis=0) if n else np.zeros(0)
        any_fresh = np.isfinite(tau)
        tau = np.where(tau < b - self.align_lag, b - self.align_lag, tau)
        # the burst at tau: last frames that follow tau one after another <= align_tol apart
        if n:
            cand = np.sort(np.array([np.where(~st & (tl >= tau), tl, np.inf) for _, tl, _, _, st, _ in msg]),
                           axis=0)
            with np.errstate(invalid="ignore"):  # inf - inf: no message there, not in the burst
                gap = cand - np.vstack([tau[None, :], cand[:-1]])
            gaps_ok = np.logical_and.accumulate(gap <= self.align_tol, axis=0)
            edge = np.max(np.where(gaps_ok, cand, -np.inf), axis=0)
        else:
            edge = np.zeros(0)
        cols: dict[str, np.ndarray] = {}
        for m, tl, tp, vals, stale, off in msg:
            burst = (tl >= tau) & (tl <= edge)
            use = (any_fresh & ~stale & np.isfinite(tp) & (tl > tau) & ~burst & (tp < tl)
                   if self.align and n else np.zeros(n, dtype=bool))
            with np.errstate(invalid="ignore", divide="ignore"):
                w = np.where(tau > tp, (tau - tp) / (tl - tp), 0.0)
            use &= (w >= 0.0) & (w <= 1.0)
            for s in m.signals:
                c = s.name
                vl, vp = vals[c]
                v = vl.copy()
                ok = use & ~np.isnan(vl) & ~np.isnan(vp)
                if c in S.STEPPED:
                    v[ok] = vp[ok]
                else:
                    v[ok] = vp[ok] + w[ok] * (vl[ok] - vp[ok])
                if n:
                    v[stale | off] = np.nan
                    self._count_stale(c, stale, data["t"])
                cols[c] = v
        self.stats.samples += n
        for c in self.columns:
            data[c] = cols[c]
        return pd.DataFrame(data)

    def _count_stale(self, c: str, stale: np.ndarray, t: np.ndarray) -> None:
        st = self.stats
        ns = int(np.count_nonzero(stale))
        if ns == 0:
            self._stale_open[c] = False
            return
        st.stale_samples[c] = st.stale_samples.get(c, 0) + ns
        spans = st.stale_spans.setdefault(c, [])
        edges = np.flatnonzero(np.diff(np.concatenate([[0], stale.astype(np.int8), [0]])))
        for a, e in zip(edges[::2], edges[1::2]):
            if a == 0 and self._stale_open[c] and spans:
                spans[-1][1] = float(t[e - 1])
            else:
                spans.append([float(t[a]), float(t[e - 1])])
        self._stale_open[c] = bool(stale[-1])
