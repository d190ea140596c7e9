"""Benchmark of fleet replay on Dask (issue 16) — a benchmark, not a test: it takes minutes.

50 simulated logs (``hybridiag.sim`` + the frame writers): 5 vehicles, 10 logs each,
the two built-in cycles, 2-4 min each, mixed faults (none and six of Table 4.1), in all
six log formats (candump, MCAP, BLF, ASC, TRC, python-can CSV; the ASC logs have
relative times and get their start from the manifest), over several days. Then, each as
a subprocess under ``nice``, all systems:

- ``hybridiag fleet MANIFEST --out DIR --workers 1`` (a LocalCluster on 127.0.0.1);
- the same with ``--workers 2``;
- ``hybridiag replay LOGS... --jobs 2 --out R.parquet`` and ``--jobs 1`` beside it;

wall time (the whole command: cluster start, imports, summary), the time of the fleet
run alone (as the command prints it), CPU seconds of the process tree (os.wait4),
frames/s, and the scaling ratio 2 workers / 1 worker. The dashboard link each fleet run
prints is shown while it runs. Checks: both fleet datasets hold, log for log, as many
rows as ``replay --jobs 2`` wrote, and the same rows.

    .venv/bin/python bench/bench_fleet.py [--work DIR] [--logs 50] [--quick]

``--quick``: 12 logs of 1 min (a smoke run of the script). On the shared 2-core
machine every number moves with the load: the load average is printed beside them.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

PY = sys.executable
FORMATS = ("log", "mcap", "blf", "asc", "trc", "csv")
FAULTS = (None, "f_em_R", "f_b_sc", "f_pe", "f_em_ka", "f_gb_w_sens", "f_b_U_sens_a")
VEHICLES = 5
DAY0 = 1_800_000_000.0 - 1_800_000_000.0 % 86400 + 86400  # a midnight UTC
TIMEOUT_S = 1800  # any one command; a benchmark that hangs stops by itself


def spec(i: int, quick: bool) -> dict:
    vehicle = f"V{i % VEHICLES + 1:02d}"
    n = i // VEHICLES                     # the vehicle's n-th log: two a day
    fault = FAULTS[i % len(FAULTS)]
    duration = 60.0 if quick else 120.0 + 60.0 * (i % 3)
    return {
        "vehicle": vehicle, "fmt": FORMATS[i % len(FORMATS)],
        "cycle": ("ftp75", "highway")[(i // 2) % 2], "seed": 300 + i,
        "faults": [] if fault is None else [f"{fault}@{duration / 3:.0f}"],
        "duration": duration,
        "t0": DAY0 + 86400.0 * (n // 2) + 3600.0 * (7 + 6 * (n % 2)) + 600.0 * (i % VEHICLES),
        "name": f"drive{i:03d}",
    }


def make_log(args: tuple[dict, str]) -> tuple[str, int]:
    s, folder = args
    from hybridiag.sim import simulate

    from hybridiag.can.codec import Codec
    from hybridiag.formats.writers import write_frames

    path = Path(folder) / s["vehicle"] / f"{s['name']}.{s['fmt']}"
    if path.exists():
        return str(path), -1
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = Codec.default().encode(
        simulate(s["cycle"], faults=s["faults"], seed=s["seed"], noise=True, duration=s["duration"]))
    if s["fmt"] != "asc":  # python-can's ASC writer keeps times relative: dated by the manifest
        frames["t"] += s["t0"]
    tmp = path.with_name(".part-" + path.name)
    write_frames(frames, tmp)
    tmp.rename(path)
    return str(path), int(frames.size)


def prepare(work: Path, n: int, quick: bool) -> tuple[Path, list[str]]:
    folder = work / ("logs_quick" if quick else "logs")
    specs = [spec(i, quick) for i in range(n)]
    t = time.time()
    with ProcessPoolExecutor(max_workers=2) as ex:
        made = list(ex.map(make_log, [(s, str(folder)) for s in specs]))
    new = sum(1 for _, k in made if k >= 0)
    if new:
        print(f"simulated and wrote {new} logs in {time.time() - t:.0f} s")
    manifest = folder / f"manifest_{n}.csv"
    rows = ["path,vehicle,start"]
    for s, (p, _) in zip(specs, made):
        start = ""
        if s["fmt"] == "asc":
            start = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(s["t0"]))
        rows.append(f"{os.path.relpath(p, folder)},{s['vehicle']},{start}")
    manifest.write_text("\n".join(rows) + "\n")
    return manifest, [p for p, _ in made]


def run(cmd: list[str], label: str) -> dict:
    """Run under nice; relay the dashboard line as it comes; wall, CPU (process tree), output."""
    full = ["nice", "-n", "10", *cmd]
    t = time.perf_counter()
    with tempfile.TemporaryFile("w+") as out:
        p = subprocess.Popen(full, stdout=out, stderr=subprocess.PIPE, text=True)
        errs: list[str] = []

        def relay():
            for line in p.stderr:
                errs.append(line)
                if "dashboard" in line or line.startswith("fleet:"):
                    print(f"  [{label}] {line.rstrip()}", flush=True)
                m = re.search(r"dashboard (http://127\.0\.0\.1:[0-9]+/\S*)", line)
                if m:
                    print(f"  [{label}] dashboard answers: {probe(m.group(1))}", flush=True)

        th = threading.Thread(target=relay, daemon=True)
        th.start()
        timer = threading.Timer(TIMEOUT_S, p.kill)
        timer.start()
        _, status, ru = os.wait4(p.pid, 0)
        timer.cancel()
        p.returncode = os.waitstatus_to_exitcode(status)
        th.join(5)
        wall = time.perf_counter() - t
        out.seek(0)
        text = out.read()
    if p.returncode != 0:
        raise SystemExit(f"{label} failed ({p.returncode}): {' '.join(cmd)}\n{''.join(errs)[-2000:]}")
    m = re.search(r"replayed in ([0-9.]+) s", text)
    return {"wall": wall, "cpu": ru.ru_utime + ru.ru_stime, "run": float(m.group(1)) if m else None,
            "out": text}


def probe(url: str) -> str:
    """GET the dashboard page once (loopback only, 5 s): its HTTP status."""
    import urllib.request

    try:
        with urllib.request.urlopen(url, timeout=5) as r:
            return f"HTTP {r.status}"
    except OSError as e:
        return f"no ({e})"


def load() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def rows_per_log(root: Path) -> dict[str, int]:
    import pyarrow.dataset as ds

    t = ds.dataset(str(root), format="parquet", partitioning="hive").to_table(columns=["log"])
    return t.to_pandas()["log"].value_counts().to_dict()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    default_work = os.path.join(tempfile.gettempdir(), "hybridiag-bench-fleet")
    ap.add_argument("--work", default=os.environ.get("HYBRIDIAG_BENCH_DIR", default_work))
    ap.add_argument("--logs", type=int, default=None, help="number of logs (default 50; 12 with --quick)")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    n = args.logs or (12 if args.quick else 50)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    manifest, logs = prepare(work, n, args.quick)
    import pandas as pd

    runs = {}
    for workers in (1, 2):
        out = work / f"out_fleet_{n}_w{workers}"
        subprocess.run(["rm", "-rf", str(out)], check=True)
        print(f"fleet, {workers} worker(s), load {load()}:", flush=True)
        runs[f"fleet --workers {workers}"] = r = run(
            [PY, "-m", "hybridiag", "fleet", str(manifest), "--system", "all", "--out", str(out),
             "--workers", str(workers), "-q"], f"fleet w{workers}")
        r["dir"] = out
    frames = int(pd.read_csv(runs["fleet --workers 1"]["dir"] / "_summary" / "logs.csv")["frames"].sum())
    for jobs in (2, 1):
        out = work / f"out_replay_{n}_j{jobs}"
        subprocess.run(["rm", "-rf", str(out)], check=True)
        out.mkdir()
        print(f"replay --jobs {jobs}, load {load()}:", flush=True)
        runs[f"replay --jobs {jobs}"] = r = run(
            [PY, "-m", "hybridiag", "replay", *logs, "--system", "all", "--out", str(out / "R.parquet"),
             "--jobs", str(jobs), "-q"], f"replay j{jobs}")
        r["dir"] = out

    print(f"\n{n} logs, {frames} frames, all systems; load average now {load()} (2 cores, shared)")
    print(f"{'command':<22} {'wall s':>8} {'frames/s':>10} {'run s':>7} {'run frames/s':>13} {'CPU s':>7}")
    for name, r in runs.items():
        run_s = f"{r['run']:.1f}" if r["run"] else "-"
        run_fps = f"{frames / r['run'] / 1e6:.2f} M" if r["run"] else "-"
        print(f"{name:<22} {r['wall']:8.1f} {frames / r['wall'] / 1e6:8.2f} M {run_s:>7} {run_fps:>13} "
              f"{r['cpu']:7.1f}")
    w1, w2 = runs["fleet --workers 1"], runs["fleet --workers 2"]
    j2 = runs["replay --jobs 2"]
    print(f"scaling 2 workers / 1 worker: {w1['wall'] / w2['wall']:.2f}x wall"
          + (f", {w1['run'] / w2['run']:.2f}x run" if w1["run"] and w2["run"] else ""))
    print(f"fleet --workers 2 vs replay --jobs 2: {j2['wall'] / w2['wall']:.2f}x (wall; >1 = fleet faster)")

    # the same rows, log for log: both fleet datasets vs the files replay --jobs 2 wrote
    import pyarrow.parquet as pq

    counts = [rows_per_log(runs[k]["dir"]) for k in ("fleet --workers 1", "fleet --workers 2")]
    ok = counts[0] == counts[1] and len(counts[0]) == n
    for log in logs:
        stem = Path(log).stem
        ref = pq.ParquetFile(j2["dir"] / f"R_{stem}.parquet").metadata.num_rows
        ok &= counts[0].get(log) == ref
    print(f"check: rows per log equal in both fleet datasets and in replay --jobs 2's files: "
          f"{'yes' if ok else 'NO'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
