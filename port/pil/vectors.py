"""Golden vectors for the processor-in-the-loop test, written from the simulator.

A vector file is a stream of records (layouts: port/pil/pil_format.md) that
pil_runner.c reads one at a time, on the board and on the host alike:

- ``K`` key on (hd_init of every system), ``R`` restart (hd_reset), ``C`` DM11;
- ``S`` one 80 Hz sample of hd_input (18 float32 values and the valid bits);
- ``M`` sampler configuration, ``F`` one received CAN frame, ``E`` end of the frames.

What the vectors hold, so that every path of the core is driven: noisy simulated drives
with faults (trouble codes get confirmed, cleared by DM11 and confirmed again), invalid
spans (valid bits cleared, some inputs and all of them), NaN and +-Inf bursts and
implausible values behind set valid bits (the core must reject them itself), a
non-integer and an out-of-range gear, a restart and a key-off/on mid-drive; and frame
streams with per-message phase and jitter, lost frames, corrupted payloads (bad
checksum), wrong DLCs, not-available raw values, unknown, 11-bit, error and remote
frames, a NaN timestamp, frames out of order and a silence that anchors the grid anew.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
from hybridiag.sim import simulate

from hybridiag.can import frames as fr
from hybridiag.can.codec import TS, Codec
from hybridiag.can.sampler import DEFAULT_MAX_GAP, DEFAULT_TIMEOUT_CYCLES
from hybridiag.signals import DIAG_INPUTS

MAGIC = 0x56504448  # "HDPV"
VERSION = 1

STEP_DTYPE = np.dtype([("tag", "u1"), ("x", "<f4", (len(DIAG_INPUTS),)), ("valid", "<u4")])  # packed, 77 B
FRAME_DTYPE = np.dtype([("tag", "u1"), ("t", "<f8"), ("id", "<u4"), ("ext", "u1"), ("flags", "u1"),
                        ("dlc", "u1"), ("channel", "u1"), ("data", "u1", (8,))])  # packed, 25 B
IN = {name: i for i, name in enumerate(DIAG_INPUTS)}
ALL_VALID = (1 << len(DIAG_INPUTS)) - 1


class VectorWriter:
    """Writes records to a vector file; also keeps the plan (op list) for the checks."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._f = open(self.path, "wb")
        self._f.write(struct.pack("<II", MAGIC, VERSION))
        self.ops: list[tuple] = []

    def key_on(self) -> None:
        self._f.write(b"K")
        self.ops.append(("K",))

    def restart(self) -> None:
        self._f.write(b"R")
        self.ops.append(("R",))

    def dm11(self) -> None:
        self._f.write(b"C")
        self.ops.append(("C",))

    def steps(self, x: np.ndarray, valid: np.ndarray) -> None:
        rec = np.zeros(len(x), dtype=STEP_DTYPE)
        rec["tag"] = ord("S")
        rec["x"] = x
        rec["valid"] = valid
        self._f.write(rec.tobytes())
        self.ops.append(("S", x.astype(np.float32), valid.astype(np.uint32)))

    def sampler(self, Ts: float = TS, timeout: float | None = None, max_gap: float = DEFAULT_MAX_GAP,
                close_early: bool = True, codec: Codec | None = None) -> dict:
        from hybridiag.can import matrix

        c = codec or Codec.default()
        cfg = {"Ts": Ts, "timeout": DEFAULT_TIMEOUT_CYCLES * Ts if timeout is None else timeout,
               "max_gap": max_gap, "close_early": int(close_early),
               "n_in": len(c.plant_messages()), "n_slot": len(matrix.slot_names(c))}
        self._f.write(b"M" + struct.pack("<dddiii", cfg["Ts"], cfg["timeout"], cfg["max_gap"],
                                         cfg["close_early"], cfg["n_in"], cfg["n_slot"]))
        self.ops.append(("M", cfg))
        return cfg

    def frames(self, f: np.ndarray) -> None:
        rec = np.zeros(len(f), dtype=FRAME_DTYPE)
        rec["tag"] = ord("F")
        for name in fr.FRAME_DTYPE.names:
            rec[name] = f[name]
        self._f.write(rec.tobytes())
        self.ops.append(("F", np.array(f, dtype=fr.FRAME_DTYPE)))

    def end_frames(self) -> None:
        self._f.write(b"E")
        self.ops.append(("E",))

    def close(self) -> None:
        self._f.write(b"Q")
        self._f.close()

    def __enter__(self) -> VectorWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def pack_inputs(df) -> tuple[np.ndarray, np.ndarray]:
    """float32 values and valid bits of every DIAG_INPUTS column (NaN = unavailable)."""
    n = len(df)
    x = np.zeros((n, len(DIAG_INPUTS)), dtype=np.float32)
    valid = np.zeros(n, dtype=np.uint32)
    for i, name in enumerate(DIAG_INPUTS):
        if name not in df.columns:
            continue
        v = df[name].to_numpy(dtype=np.float64)
        ok = np.isfinite(v)
        x[:, i] = np.where(ok, v, 0.0)
        valid |= ok.astype(np.uint32) << np.uint32(i)
    return x, valid


def spoil_inputs(x: np.ndarray, valid: np.ndarray, rng: np.random.Generator) -> None:
    """Invalid spans, NaN/Inf bursts and implausible values, in place, spread over the drive."""
    n = len(x)

    def at(frac: float) -> int:
        return int(frac * n)

    def span(frac: float, length: int) -> slice:
        return slice(at(frac), min(n, at(frac) + length))

    valid[span(0.10, 160)] &= ~np.uint32(1 << IN["w_gb_sens"])       # a sensor silent for 2 s
    valid[span(0.17, 40)] = 0                                          # every input unavailable
    valid[span(0.22, 80)] &= ~np.uint32(1 << IN["U_b_sens_a"])
    valid[span(0.26, 24)] &= ~np.uint32((1 << IN["gear"]) | (1 << IN["clutch_ped"]))
    x[span(0.30, 20), IN["I_b_sens"]] = np.nan                         # behind set valid bits
    x[span(0.33, 6), IN["U_em_sens"]] = np.inf
    x[span(0.35, 1), IN["w_e_sens"]] = -np.inf
    x[span(0.37, 11), IN["T_em_sens"]] = 1e8                           # beyond |x| < 1e7
    x[span(0.39, 11), IN["soc_ctrl"]] = 1.5                            # SoC outside 0 .. 1
    x[span(0.41, 5), IN["gear"]] = 2.5                                 # not an integer
    x[span(0.42, 5), IN["gear"]] = 13.0                                # no such gear
    x[span(0.43, 4), IN["m_f_r"]] = -1.0                               # negative fuel used
    burst = rng.choice(n, size=max(1, n // 2000), replace=False)       # scattered single NaNs
    x[burst, rng.integers(0, len(DIAG_INPUTS), size=len(burst))] = np.nan


def real_bus(frames: np.ndarray, rng: np.random.Generator, n_msg: int) -> np.ndarray:
    """Per-message phase and jitter (each sender on its own clock), then in time order."""
    f = frames.copy()
    phase = rng.uniform(0.0, 2e-3, size=n_msg)
    f["t"] += np.tile(phase, len(f) // n_msg + 1)[: len(f)] + rng.normal(0.0, 2e-4, size=len(f))
    return f[np.argsort(f["t"], kind="stable")]


def spoil_frames(f: np.ndarray, rng: np.random.Generator, gap: float) -> np.ndarray:
    """Bus faults and log defects, spread over the stream; a silence of `gap` s in the middle."""
    f = f.copy()
    n = len(f)
    keep = rng.random(n) > 0.005                                       # lost frames
    keep[n // 2 - 50 : n // 2] = False                                 # and a burst lost
    idx = rng.choice(n, size=n // 300, replace=False)
    f["data"][idx, 3] ^= 0x5A                                          # corrupted payload
    idx = rng.choice(n, size=n // 1000 + 1, replace=False)
    f["dlc"][idx] = 4                                                  # wrong DLC
    idx = rng.choice(n, size=n // 500 + 1, replace=False)
    f["data"][idx, 0:2] = 0xFF                                         # not available (or bad CRC)
    f["t"][int(0.6 * n):] += gap                                       # silence > max_gap: new anchor
    f = f[keep[: len(f)]]
    n = len(f)
    swap = rng.choice(np.arange(1, n - 1), size=n // 2000 + 1, replace=False)
    f[swap], f[swap - 1] = f[swap - 1].copy(), f[swap].copy()          # out of order: late frames
    extra = fr.empty(6)
    tt = f["t"][rng.choice(n, size=6, replace=False)]
    extra["t"] = tt
    extra["id"] = [0x18FEEE00 | 0x42, 0x123, 0x18FF0000, 0x0CF00400, 0x18FF9900, 0x18FEF100]
    extra["ext"] = [1, 0, 1, 1, 1, 1]
    extra["flags"] = [0, 0, fr.FLAG_ERROR, fr.FLAG_REMOTE, 0, 0]
    extra["dlc"] = 8
    extra["t"][5] = np.nan                                             # a frame without a time
    out = np.concatenate([f, extra])
    order = np.argsort(np.where(np.isnan(out["t"]), tt[0], out["t"]), kind="stable")
    return out[order]


def ci_vectors(path: Path, seconds: float = 75.0, frames: bool = True) -> VectorWriter:
    """The short vector of `make port-check`: two drives step by step, one frame stream
    (frames=False: the steps only)."""
    rng = np.random.default_rng(1300)
    codec = Codec.default()
    w = VectorWriter(path)
    # drive 1: FTP75, a machine resistance fault; restart, DM11 and key-off/on inside
    df = simulate("ftp75", faults=["f_em_R@8"], seed=1301, noise=True, duration=seconds)
    x, v = pack_inputs(df)
    spoil_inputs(x, v, rng)
    n = len(x)
    cuts = [0, int(0.45 * n), int(0.70 * n), int(0.85 * n), n]
    w.key_on()
    w.steps(x[cuts[0]:cuts[1]], v[cuts[0]:cuts[1]])
    w.restart()
    w.steps(x[cuts[1]:cuts[2]], v[cuts[1]:cuts[2]])
    w.dm11()
    w.steps(x[cuts[2]:cuts[3]], v[cuts[2]:cuts[3]])
    w.key_on()
    w.steps(x[cuts[3]:], v[cuts[3]:])
    # drive 2: highway, battery voltage sensor a, then the gearbox speed sensor
    df = simulate("highway", faults=["f_b_U_sens_a@10", "f_gb_w_sens@40"], seed=1302, noise=True,
                  duration=seconds)
    x, v = pack_inputs(df)
    spoil_inputs(x, v, rng)
    w.key_on()
    w.steps(x, v)
    if not frames:
        w.close()
        return w
    # frames: FTP75 with a short circuit in the battery, through the sampler, both closing rules
    df = simulate("ftp75", faults=["f_b_sc@20"], seed=1303, noise=True, duration=seconds)
    n_msg = len(codec.plant_messages())
    f = spoil_frames(real_bus(codec.encode(df), rng, n_msg), rng, gap=DEFAULT_MAX_GAP + 5.0)
    w.key_on()
    w.sampler(close_early=True)
    w.frames(f)
    w.end_frames()
    w.key_on()
    w.sampler(close_early=False, max_gap=1.0)
    w.frames(f[: len(f) // 3])
    w.dm11()
    w.frames(f[len(f) // 3 :])
    w.end_frames()
    w.close()
    return w


def drive_vectors(path: Path, seconds: float = 3600.0) -> VectorWriter:
    """A long highway drive as the ECU receives it: frames only, through sampler and systems."""
    rng = np.random.default_rng(1400)
    codec = Codec.default()
    w = VectorWriter(path)
    df = simulate("highway", faults=[f"f_em_ka@{seconds / 2:.0f}"], seed=1401, noise=True, duration=seconds)
    f = real_bus(codec.encode(df), rng, len(codec.plant_messages()))
    w.key_on()
    w.sampler()
    for i in range(0, len(f), 200_000):
        w.frames(f[i : i + 200_000])
    w.end_frames()
    w.close()
    w.ops = []  # not kept: an hour of frames
    return w
