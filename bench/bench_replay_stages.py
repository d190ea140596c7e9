"""Where a replay's CPU goes, stage by stage — a benchmark, not a test.

Runs ``hybridiag replay LOG --system S -q --out results.parquet`` in fresh processes
(imports included, as bench_replay.py does) with the pipeline's stages wrapped in
``time.process_time`` counters, exclusive of the stages nested in them, and prints the
smallest of ``--runs`` processes per stage (and of the whole process):

    .venv/bin/python bench/bench_replay_stages.py LOG [--system all] [--runs 3]

Stages: the reader (``read_frames``), the sampler with its decode (``feed_arrays``),
packing the C inputs, the C diagnosis step of every system, the summary, verdicts to
Arrow, parquet writing, the pipeline's own checks and re-ordering ("stream rest") and
the command around them ("cli rest"); "imports" is numpy and the command's modules.
Run it under ``nice`` and compare code A/B alternately: CPU time grows with the load.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

STAGES = (  # (module, attribute, label, is a generator)
    ("hybridiag.replay.pipeline", "read_frames", "reader", True),
    ("hybridiag.can.sampler:Sampler", "feed_arrays", "sampler", True),
    ("hybridiag.can.sampler:Sampler", "flush_arrays", "sampler", False),
    ("hybridiag.runtime:Diagnoser", "_pack_block", "pack C inputs", False),
    ("hybridiag.runtime:Diagnoser", "_run_packed", "C step", False),
    ("hybridiag.runtime:Diagnoser", "_run_all", "C step", False),
    ("hybridiag.runtime:Diagnoser", "_run_all_columns", "C step", False),
    ("hybridiag.replay.summary:Summary", "update", "summary", False),
    ("hybridiag.formats.results:ResultsWriter", "_arrow", "verdicts to Arrow", False),
    ("hybridiag.formats.results:ResultsWriter", "_write_rows", "parquet", False),
    ("hybridiag.formats.results:ResultsWriter", "close", "parquet", False),
    ("hybridiag.replay.pipeline", "_stream", "stream rest", True),
    ("hybridiag.replay.cli", "_run_one", "cli rest", False),
)


def _child(argv: list[str]) -> None:
    import functools
    import importlib
    import time

    t0 = time.process_time()
    os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")  # what hybridiag/cli.py sets for replay
    import numpy  # noqa: F401

    t1 = time.process_time()
    from hybridiag.cli import main

    acc: dict[str, float] = {}
    nested: list[float] = []

    def account(label: str, dt: float) -> None:
        inner = nested.pop()
        acc[label] = acc.get(label, 0.0) + dt - inner
        if nested:
            nested[-1] += dt

    def wrap(f, label: str, gen: bool):
        if gen:
            @functools.wraps(f)
            def g(*a, **k):
                it = f(*a, **k)
                while True:
                    s = time.process_time()
                    nested.append(0.0)
                    try:
                        x = next(it)
                    except StopIteration:
                        account(label, time.process_time() - s)
                        return
                    account(label, time.process_time() - s)
                    yield x
        else:
            @functools.wraps(f)
            def g(*a, **k):
                s = time.process_time()
                nested.append(0.0)
                try:
                    return f(*a, **k)
                finally:
                    account(label, time.process_time() - s)
        return g

    for where, name, label, gen in STAGES:
        mod, _, cls = where.partition(":")
        owner = importlib.import_module(mod)
        owner = getattr(owner, cls) if cls else owner
        raw = owner.__dict__.get(name)
        if raw is None:
            continue
        if isinstance(raw, staticmethod):
            setattr(owner, name, staticmethod(wrap(raw.__func__, label, gen)))
        else:
            setattr(owner, name, wrap(raw, label, gen))
    t2 = time.process_time()
    rc = main(argv)
    t3 = time.process_time()
    acc["imports"] = (t1 - t0) + (t2 - t1)
    acc["whole process"] = t3
    print("STAGES " + json.dumps(acc), file=sys.stderr)
    sys.exit(rc)


def main() -> int:
    if sys.argv[1:2] == ["--child"]:
        _child(sys.argv[2:])
        return 0
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("log")
    ap.add_argument("--system", default="all")
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    best: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "results.parquet")
        for _ in range(args.runs):
            p = subprocess.run([sys.executable, __file__, "--child", "replay", args.log, "--system",
                                args.system, "-q", "--out", out], capture_output=True, text=True)
            line = [x for x in p.stderr.splitlines() if x.startswith("STAGES ")]
            if p.returncode != 0 or not line:
                raise SystemExit(f"replay failed ({p.returncode}): {p.stderr.strip()[-500:]}")
            for k, v in json.loads(line[-1][len("STAGES "):]).items():
                best[k] = min(best.get(k, float("inf")), v)
    load = os.getloadavg()
    print(f"{args.log}, --system {args.system}: CPU s per stage, smallest of {args.runs} processes "
          f"(load {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} on {os.cpu_count()} CPUs)")
    total = best.pop("whole process")
    for k, v in sorted(best.items(), key=lambda kv: -kv[1]):
        print(f"  {k:18} {v:6.3f}")
    print(f"  {'whole process':18} {total:6.3f} (process_time at the end: start-up included, exit not)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
