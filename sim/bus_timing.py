"""When the truck's ECUs put their frames on the bus: one sender per ECU, each on its own clock.

A real truck's bus is not one synchronous burst (DESIGN.md "Time"). Every ECU of the
powertrain (engine, gearbox, battery management, EM inverter, energy management) sends
its cyclic messages from its own task, so each sender s has

- a phase phi_s, uniform in [0, Ts): when its task runs relative to the plant's sample grid;
- a clock drift d_s, uniform in [-drift_ppm, +drift_ppm]: its period is Ts (1 + d_s), so
  over a long drive a sender slips whole periods against the others;
- a release jitter per frame, uniform in [0, jitter];
- the DBC's cycle time (12.5 ms for every input message today).

Its k-th cycle starts at t = phi_s + k Ts (1 + d_s): it reads its sensors then (the
nodes layer moves each sensor's true value from the 80 Hz plant sample floor(t / Ts) to
t, keeping that sample's noise and fault; commands and slow signals are held) and its
frames leave t + jitter + i * frame_gap later (i: the frame's place among the sender's
messages). A frame may be lost (probability ``loss``), and a sender may stop for good at
a given time. The bus then serialises the frames: none starts before the previous one
has ended (``frame_gap``, one 8-byte 29-bit frame at 500 kbit/s).

This is the plant's vocabulary only (message names from params.toml, never the codec):
:func:`schedule` says, per message, which plant sample each frame carries, its counter
and its time; the nodes layer packs the bytes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hybridiag.errors import InputError

MODES = ("real", "burst")


@dataclass(frozen=True)
class Sender:
    name: str
    messages: tuple[str, ...]
    phase: float      # s, in [0, Ts)
    drift: float      # relative, e.g. 5e-5 = +50 ppm
    jitter: float     # s, release jitter bound


@dataclass(frozen=True)
class MessageSchedule:
    """The frames of one message that reach the bus, in time order."""

    name: str
    sender: str
    sample: np.ndarray    # int64: index of the plant sample each frame carries
    counter: np.ndarray   # int64: the sender's frame number (lost frames leave a gap)
    t: np.ndarray         # float64: s, when the frame is on the bus
    t_meas: np.ndarray    # float64: s, when the sender read its sensors (its cycle start)


def _p(params):
    if params is None:
        from hybridiag.params import load

        params = load()
    return params


def senders(seed: int, params=None, jitter: float | None = None,
            drift_ppm: float | None = None) -> list[Sender]:
    """The senders of params ``bus_timing.senders`` with phase and drift drawn from seed."""
    p = _p(params)
    bt = p["bus_timing"]
    Ts = float(p["timing"]["Ts"])
    j = float(bt["jitter"] if jitter is None else jitter)
    d = float(bt["drift_ppm"] if drift_ppm is None else drift_ppm)
    if not (math.isfinite(j) and 0.0 <= j < Ts):
        raise InputError(f"bus jitter must be in [0, {Ts * 1e3:g}) ms, got {j * 1e3:g} ms")
    if not (math.isfinite(d) and 0.0 <= d <= 1e4):
        raise InputError(f"clock drift must be in [0, 10000] ppm, got {d:g}")
    rng = np.random.default_rng([int(seed), 0xB75])
    out = []
    for name, msgs in bt["senders"].items():
        out.append(Sender(name, tuple(msgs), float(rng.uniform(0.0, Ts)),
                          float(rng.uniform(-d, d)) * 1e-6, j))
    return out


def schedule(n_samples: int, seed: int, params=None, *, jitter: float | None = None,
             drift_ppm: float | None = None, loss: float | None = None,
             stops: dict[str, float] | None = None,
             messages: list[str] | None = None) -> list[MessageSchedule]:
    """Frames of every message of ``messages`` (default: all the senders' messages) for a
    drive of ``n_samples`` plant samples (t_k = k Ts); stops: sender -> time it falls
    silent (s)."""
    p = _p(params)
    bt = p["bus_timing"]
    Ts = float(p["timing"]["Ts"])
    gap = float(bt["frame_gap"])
    q = float(bt["loss"] if loss is None else loss)
    if not (math.isfinite(q) and 0.0 <= q < 1.0):
        raise InputError(f"frame loss must be in [0, 1), got {q:g}")
    snd = senders(seed, p, jitter, drift_ppm)
    known = {s.name for s in snd}
    for s in stops or {}:
        if s not in known:
            raise InputError(f"unknown sender {s!r} (senders: {', '.join(sorted(known))})")
    rng = np.random.default_rng([int(seed), 0xB76])
    t_end = (n_samples - 1) * Ts
    out: list[MessageSchedule] = []
    for s in snd:
        period = Ts * (1.0 + s.drift)
        k = np.arange(int(math.floor((t_end + Ts - s.phase) / period)) + 1, dtype=np.int64)
        start = s.phase + k * period
        sample = np.minimum(np.floor(start / Ts + 1e-9).astype(np.int64), n_samples - 1)
        release = start + rng.uniform(0.0, s.jitter, len(k)) if s.jitter > 0 else start
        for i, m in enumerate(s.messages):
            if messages is not None and m not in messages:
                continue
            t = release + i * gap
            keep = rng.random(len(k)) >= q if q > 0 else np.ones(len(k), dtype=bool)
            if stops and s.name in stops:
                keep &= start < float(stops[s.name])
            out.append(MessageSchedule(m, s.name, sample[keep], k[keep], t[keep], start[keep]))
    if messages is not None:
        missing = set(messages) - {m.name for m in out}
        if missing:
            raise InputError(f"no sender in params bus_timing.senders sends {', '.join(sorted(missing))}")
    return out


def serialise(t: np.ndarray, frame_time: float) -> np.ndarray:
    """Bus times of frames wanting to go at ``t`` (sorted): none starts before the one
    ahead of it has ended, t'_i = max(t_i, t'_{i-1} + frame_time)."""
    if len(t) == 0:
        return t.copy()
    i = np.arange(len(t)) * frame_time
    return np.maximum.accumulate(t - i) + i
