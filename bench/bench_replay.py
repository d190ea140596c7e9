"""Benchmark of log replay (issue 5) — a benchmark, not a test: it takes minutes.

What it measures, all in this one run, on the 1.5 h highway drive (simulated once,
noise on, seed 0; encoded with the CAN codec; written as candump, MCAP, BLF, ASC, TRC):

- the baseline: python-can's LogReader plus one cantools decode per frame, on every
  format (what a script would do without hybridiag);
- ours: ``hybridiag replay LOG --system S --out results.parquet`` end to end;

each as a subprocess, in CPU seconds of the whole process (user + system, imports
included; from os.wait4 of that child). It prints the table, the ratios and the checks:
MCAP >= 10x and candump >= 3x faster than the baseline on candump, never slower than
the baseline on any format, a 1 h log from MCAP in <= 2 s, and a 10 h log (the drive
repeated with shifted times) streamed with peak RSS under 1 GiB and verdicts identical
to an unchunked in-memory run.

    .venv/bin/python bench/bench_replay.py [--work DIR] [--system all|ds1] [--quick]

``--quick`` uses 10 minutes of the drive instead of 1.5 h (a smoke run of the script).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

PY = sys.executable
GIB = 1 << 30

BASELINE = r"""
import sys
import can, cantools
from hybridiag.can.codec import dbc_path
db = cantools.database.load_file(str(dbc_path()))
by_id = {m.frame_id: m for m in db.messages}
n = decoded = 0
for msg in can.LogReader(sys.argv[1]):
    n += 1
    m = by_id.get(msg.arbitration_id)
    if m is not None and not msg.is_error_frame and not msg.is_remote_frame:
        m.decode(msg.data)
        decoded += 1
print(n, decoded)
"""


def timed(cmd: list[str]) -> tuple[float, float, str]:
    """Run ``cmd``: (CPU s, peak RSS bytes, stdout) of that one child (os.wait4)."""
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        p = subprocess.Popen(cmd, stdout=out, stderr=err, text=True)
        _, status, ru = os.wait4(p.pid, 0)
        p.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        if p.returncode != 0:
            raise SystemExit(f"failed ({p.returncode}): {' '.join(cmd)}\n{err.read().strip()}")
        return ru.ru_utime + ru.ru_stime, ru.ru_maxrss * 1024.0, out.read()


def ours(log: Path, system: str, out: Path, extra: tuple[str, ...] = ()) -> list[str]:
    return [PY, "-m", "hybridiag", "replay", str(log), "--system", system, "-q",
            "--out", str(out), *extra]


def prepare(work: Path, quick: bool) -> tuple[np.ndarray, dict[str, Path]]:
    from hybridiag.replay.writers import write_frames

    from hybridiag.can.codec import Codec

    tag = "quick" if quick else "full"
    paths = {fmt: work / f"highway_{tag}.{fmt}" for fmt in ("log", "mcap", "blf", "asc", "trc")}
    frames_file = work / f"highway_{tag}.frames.npy"
    if frames_file.exists():
        frames = np.load(frames_file)
    else:
        from hybridiag.sim import simulate

        t = time.time()
        df = simulate("highway", seed=0, noise=True, duration=600 if quick else None)
        frames = Codec.default().encode(df)
        np.save(frames_file, frames)
        print(f"simulated {df['t'].iloc[-1]:.0f} s in {time.time() - t:.1f} s: {frames.size} frames")
    for p in paths.values():
        if not p.exists():
            t = time.time()
            tmp = p.with_suffix(".part" + p.suffix)
            write_frames(frames, tmp)
            tmp.rename(p)
            print(f"wrote {p.name} ({p.stat().st_size / 1e6:.0f} MB) in {time.time() - t:.1f} s")
    return frames, paths


def repeated(frames: np.ndarray, hours: float):
    """The drive again and again, each copy shifted to follow the last: ``hours`` long."""
    period = float(frames["t"][-1] - frames["t"][0]) + 0.0125
    total = hours * 3600.0
    k = 0
    while True:
        part = frames.copy()
        part["t"] += k * period
        part = part[part["t"] - frames["t"][0] < total]
        if part.size == 0:
            return
        for i in range(0, part.size, 500_000):
            yield part[i : i + 500_000]
        k += 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    default_work = os.path.join(tempfile.gettempdir(), "hybridiag-bench-replay")
    ap.add_argument("--work", default=os.environ.get("HYBRIDIAG_BENCH_DIR", default_work))
    ap.add_argument("--system", default="all", choices=["all", "ds1", "ds2", "ds3"])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    frames, paths = prepare(work, args.quick)
    n = frames.size
    hours = float(frames["t"][-1] - frames["t"][0]) / 3600.0
    base_py = work / "baseline.py"
    base_py.write_text(BASELINE)
    out = work / "results.parquet"

    rows = []
    for fmt in ("log", "mcap", "blf", "asc", "trc"):
        if fmt == "mcap":
            base = None  # python-can's LogReader does not read MCAP
        else:
            base, _, txt = timed([PY, str(base_py), str(paths[fmt])])
            assert int(txt.split()[0]) == n, f"baseline read {txt} of {n} frames"
        cpu, rss, _ = timed(ours(paths[fmt], args.system, out))
        rows.append((fmt, base, cpu, rss))
        b = "-" if base is None else f"{base:.2f}"
        print(f"  {fmt}: baseline {b} s, ours {cpu:.2f} s", flush=True)

    base_log = rows[0][1]
    print()
    print(f"{hours:.2f} h highway, {n} frames, --system {args.system}, CPU s per process "
          f"(imports included)")
    print(f"{'format':8} {'baseline s':>11} {'ours s':>8} {'ours frames/s':>14} "
          f"{'vs baseline same fmt':>21} {'vs baseline candump':>20}")
    for fmt, base, cpu, _ in rows:
        same = f"{base / cpu:.1f}x" if base else "-"
        b = "-" if base is None else f"{base:.2f}"
        print(f"{fmt:8} {b:>11} {cpu:8.2f} "
              f"{n / cpu:14.3g} {same:>21} {base_log / cpu:19.1f}x")

    # 1 h from MCAP
    one_h = work / "highway_1h.mcap"
    if not one_h.exists():
        from hybridiag.replay.writers import write_frames

        t0 = frames["t"][0]
        write_frames(frames[frames["t"] - t0 < min(3600.0, hours * 3600.0)], one_h)
    cpu_1h, _, _ = timed(ours(one_h, args.system, out))

    # 10 h, streamed, against an unchunked in-memory run
    ten_h = work / "highway_10h.mcap"
    if not ten_h.exists():
        from hybridiag.replay.results_mcap import McapOut

        with McapOut(ten_h) as m:
            m.frames(repeated(frames, 10.0 if not args.quick else 1.0))
    big_out = work / "results_10h.parquet"
    cpu_10h, rss_10h, _ = timed(ours(ten_h, args.system, big_out))
    import pandas as pd
    from hybridiag.replay import replay

    streamed = pd.read_parquet(big_out)
    whole = replay(ten_h, args.system, chunk=1 << 40)
    same_10h = streamed.equals(whole.reset_index(drop=True)) or _frames_equal(streamed, whole)
    n_10h = whole.attrs["replay"]["read"]["frames"]

    mcap_cpu = rows[1][2]
    checks = [
        (f"MCAP >= 10x faster than the baseline on candump: {base_log / mcap_cpu:.1f}x",
         base_log / mcap_cpu >= 10),
        (f"candump >= 3x faster than the baseline on candump: {base_log / rows[0][2]:.1f}x",
         base_log / rows[0][2] >= 3),
        ("never slower than the baseline on the same format: " + ", ".join(
            f"{f} {b / c:.1f}x" for f, b, c, _ in rows if b), all(c < b for _, b, c, _ in rows if b)),
        (f"1 h from MCAP in <= 2 s: {cpu_1h:.2f} s", cpu_1h <= 2.0),
        (f"10 h ({n_10h} frames) streamed: peak RSS {rss_10h / GIB:.2f} GiB < 1 GiB, "
         f"{cpu_10h:.1f} s CPU", rss_10h < GIB),
        ("10 h verdicts identical to the unchunked in-memory run", same_10h),
    ]
    print()
    for text, ok in checks:
        print(f"[{'PASS' if ok else 'FAIL'}] {text}")
    return 0 if all(ok for _, ok in checks) else 1


def _frames_equal(a, b) -> bool:
    import pandas as pd

    try:
        pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True),
                                      check_exact=True, check_dtype=False)
        return True
    except AssertionError as e:
        print(f"10 h verdicts differ: {str(e)[:300]}")
        return False


if __name__ == "__main__":
    sys.exit(main())
