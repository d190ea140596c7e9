"""Where a replay's CPU time goes: `hybridiag replay LOG --system S --out x.parquet`, with
the process CPU time (time.process_time) of its stages summed over the run.

Each run is a fresh process that sets what the replay command sets before numpy loads
(hybridiag/cli.py ``_STREAMING``, ``_keep_freed_memory``), wraps the stages below, then runs
the command through ``hybridiag.cli.main``; ``--runs N`` repeats it and prints, per
stage, the smallest and largest of the N sums (the machine's load moves them). Stages
nest (the reader's inflate is inside the reader), so they do not add up to the total.

    .venv/bin/python bench/replay_stages.py LOG [--system ds1] [--runs 3]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

# (module, attribute path, stage name, is a generator)
STAGES = [
    ("hybridiag.replay.pipeline", "read_frames", "reader (all of it)", True),
    ("hybridiag.formats.mf4_blocks", "Mdf4._payload", "mf4: inflate a data block", False),
    ("hybridiag.formats._cparse", "mf4_frames", "mf4: records to frames (C)", False),
    ("hybridiag.formats.mf4", "_frames", "mf4: records to frames (numpy)", False),
    ("hybridiag.can.sampler", "Sampler._feed_parts", "sampler: C feed + output copy", True),
    ("hybridiag.can.sampler", "Sampler._batch", "sampler: output batches", False),
    ("hybridiag.can.sampler", "Batch.columns", "sampler: output tables (NaN where not valid)", False),
    ("hybridiag.replay.pipeline", "pack_inputs", "pack the C inputs", False),
    ("hybridiag.replay.pipeline", "frame_scan", "frame scan (time range, steps, flags)", False),
    ("hybridiag.runtime", "Diagnoser._run_packed", "C step (hd_run)", False),
    ("hybridiag.runtime", "Diagnoser._run_all", "C step (hd_run_all)", False),
    ("hybridiag.runtime", "Diagnoser._run_all_columns", "C step (hd_run_all_columns)", False),
    ("hybridiag.replay.pipeline", "_Reorder.push", "re-ordering", False),
    ("hybridiag.replay.pipeline", "_count_kinds", "frame kinds", False),
    ("hybridiag.replay.summary", "Summary.update", "summary", False),
    ("hybridiag.formats.results", "ResultsWriter._arrow", "verdicts to Arrow", False),
    ("pyarrow.parquet", "ParquetWriter.write_table", "parquet write", False),
    ("hybridiag.formats.results", "ResultsWriter._write_rows", "parquet write", False),
    ("hybridiag.formats.results", "ResultsWriter.close", "parquet: last row group, close", False),
]


def _child(argv: list[str]) -> None:
    import collections
    import importlib
    import inspect

    c0 = time.process_time()
    import hybridiag.cli as cli

    for key, value in cli._STREAMING["replay"].items():
        os.environ.setdefault(key, value)
    cli._keep_freed_memory()
    spent: collections.Counter = collections.Counter()

    def wrap(owner, name, key, gen):
        f = getattr(owner, name)
        if gen:
            def w(*a, **k):
                it = f(*a, **k)
                while True:
                    s = time.process_time()
                    try:
                        x = next(it)
                    except StopIteration:
                        spent[key] += time.process_time() - s
                        return
                    spent[key] += time.process_time() - s
                    yield x
        else:
            def w(*a, **k):
                s = time.process_time()
                try:
                    return f(*a, **k)
                finally:
                    spent[key] += time.process_time() - s
        if isinstance(inspect.getattr_static(owner, name), staticmethod):
            w = staticmethod(w)
        setattr(owner, name, w)

    import hybridiag.replay.cli  # noqa: F401 - what the command imports, before the wrapping

    for mod, attr, key, gen in STAGES:
        try:
            owner = importlib.import_module(mod)
        except ImportError:
            continue
        *path, name = attr.split(".")
        for p in path:
            owner = getattr(owner, p)
        if hasattr(owner, name):
            wrap(owner, name, key, gen)
    spent["imports (after the interpreter's start)"] = time.process_time() - c0
    rc = cli.main(argv)
    spent["total (after the interpreter's start)"] = time.process_time()
    print(json.dumps({"rc": rc, "spent": spent}))


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        _child(sys.argv[2:])
        return 0
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("log")
    ap.add_argument("--system", default="ds1")
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "results.parquet")
        for _ in range(args.runs):
            r = subprocess.run([sys.executable, __file__, "--child", "replay", args.log, "--system",
                                args.system, "-q", "--out", out], capture_output=True, text=True)
            if r.returncode != 0:
                raise SystemExit(r.stderr.strip())
            got = json.loads(r.stdout.strip().splitlines()[-1])
            if got["rc"] != 0:
                raise SystemExit(f"replay failed ({got['rc']}): {r.stderr.strip()}")
            runs.append(got["spent"])
    keys = sorted({k for s in runs for k in s}, key=lambda k: -max(s.get(k, 0.0) for s in runs))
    load = os.getloadavg()
    print(f"{args.log} --system {args.system}: CPU s per stage, smallest-largest of {args.runs} runs, "
          f"load {load[0]:.1f}")
    for k in keys:
        v = [s.get(k, 0.0) for s in runs]
        if max(v) > 0.0005:
            print(f"  {min(v):6.3f} - {max(v):6.3f}  {k}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
