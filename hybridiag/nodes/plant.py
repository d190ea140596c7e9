"""The truck simulator as a bus node.

The plant does not depend on the ECU, so it simulates up front (``hybridiag.sim``),
encodes every sample (hybridiag.can.codec) and then sends the frames of sample k at
``t_k / realtime`` wall seconds after the start, or, with ``realtime = 0``, as fast as
the bus carries them without loss: a bounded window of samples in flight, the plant
counting the ECU's verdict frames (one ``HD_<SYS>_A`` per sample) and never getting
more than ``window`` samples ahead of them.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import can
import numpy as np
import pandas as pd

from ..can import j1939
from ..can.bus import bus_kind, frames_to_messages, send_all
from ..can.codec import Codec
from ..errors import HybridiagError

DEFAULT_WINDOW = 256         # samples in flight at realtime = 0 (~2300 frames: far below 8 MiB of rcvbuf)
VERDICT_TIMEOUT = 10.0       # s without a verdict frame before the plant gives up


def simulate_frames(cycle: str, faults=(), seed: int = 0, duration: float | None = None,
                    noise: bool = True, codec: Codec | None = None,
                    machine: str | None = None) -> tuple[pd.DataFrame, np.ndarray]:
    """Plant table and its frames, shaped (samples, messages); machine 'dc' | 'map'."""
    from ..sim import simulate

    df = simulate(cycle, faults=faults, seed=seed, noise=noise, duration=duration, machine=machine)
    c = codec or Codec.default()
    f = c.encode(df).reshape(len(df), -1)
    return df, f


@dataclass
class PlantStats:
    samples: int = 0
    frames_sent: int = 0
    sent_per_message: dict[str, int] = field(default_factory=dict)
    verdicts_seen: int = 0
    deadline_misses: int = 0     # realtime > 0: samples sent later than one period after due
    wall_s: float = 0.0


class PlantNode:
    """Sends pre-encoded frames (samples x messages) on a bus."""

    def __init__(self, frames: np.ndarray, bus: can.BusABC, realtime: float = 1.0,
                 window: int | None = None, codec: Codec | None = None,
                 stop: threading.Event | None = None, on_sample=None):
        if frames.ndim != 2:
            raise ValueError("frames must be shaped (samples, messages)")
        self.frames = frames
        self.bus = bus
        self.realtime = float(realtime)
        self.window = (DEFAULT_WINDOW if self.realtime == 0 else 0) if window is None else int(window)
        self.codec = codec or Codec.default()
        self.stop = stop or threading.Event()
        self.on_sample = on_sample
        names = [self.codec.messages[i].name for i in self.codec.lookup(frames[0]["id"])]
        self.stats = PlantStats(sent_per_message={n: 0 for n in names})
        self._names = names
        verdict_pgns = [m.pgn for m in self.codec.messages if m.name.endswith("_A") and m.sender == "HD_ECU"]
        self._verdict_pgns = set(verdict_pgns)
        self._virtual = bus_kind(bus) == "virtual"
        self.send_times: list[float] = []   # wall time each sample went out (monotonic)

    def _count_verdicts(self, timeout: float) -> int:
        n = 0
        m = self.bus.recv(timeout=timeout)
        while m is not None:
            fid = m.arbitration_id
            if j1939.pgn_of(fid) in self._verdict_pgns:
                n += 1
            m = self.bus.recv(timeout=0.0)
        self.stats.verdicts_seen += n
        return n

    def run(self) -> PlantStats:
        n = len(self.frames)
        t = self.frames[:, 0]["t"]
        t0 = float(t[0]) if n else 0.0
        wall0 = time.monotonic()
        Ts = float(t[1] - t[0]) if n > 1 else 0.0125
        for k in range(n):
            if self.stop.is_set():
                break
            if self.realtime > 0:
                due = wall0 + (float(t[k]) - t0) / self.realtime
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                elif -delay > Ts / self.realtime:
                    self.stats.deadline_misses += 1
            if self.window:
                waited = time.monotonic()
                while k - self.stats.verdicts_seen >= self.window:
                    if self.stop.is_set():
                        return self._done(wall0)
                    if self._count_verdicts(0.05) == 0 and time.monotonic() - waited > VERDICT_TIMEOUT:
                        raise HybridiagError(
                            f"no verdict frames from an ECU for {VERDICT_TIMEOUT:.0f} s "
                            "(start 'hybridiag ecu', or pace with --realtime > 0)")
                    if self.stats.verdicts_seen:
                        waited = time.monotonic()
            row = self.frames[k]
            if not self._virtual:
                row = row.copy()
                row["t"] = time.time()
            send_all(self.bus, frames_to_messages(row))
            self.send_times.append(time.monotonic())
            self.stats.samples += 1
            self.stats.frames_sent += len(row)
            for name in self._names:
                self.stats.sent_per_message[name] += 1
            if self.on_sample is not None:
                self.on_sample(k)
        if self.window:  # wait for the ECU to catch up with the last samples
            waited = time.monotonic()
            while self.stats.verdicts_seen < self.stats.samples and not self.stop.is_set():
                if self._count_verdicts(0.05) == 0 and time.monotonic() - waited > VERDICT_TIMEOUT:
                    break
        return self._done(wall0)

    def _done(self, wall0: float) -> PlantStats:
        self.stats.wall_s = time.monotonic() - wall0
        return self.stats
