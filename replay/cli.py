"""``hybridiag replay LOG... --system ds1|ds2|ds3|all --out results.parquet|.csv|.mcap``.

Each log streams through the pipeline (bounded memory) into its results file and a
summary; several logs run in parallel processes (``--jobs``) and end with one table.
With several logs, ``--out R.parquet`` names one file per log: ``R_<log name>.parquet``.
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass

import numpy as np
import pandas as pd

from hybridiag.errors import HybridiagError, InputError
from hybridiag.formats.registry import DEFAULT_CHUNK, FIGURE_SUFFIXES, check_output
from hybridiag.formats.report import ReadReport
from hybridiag.systems import SYSTEMS
from hybridiag.validate import in_range

from .pipeline import MAX_GAP_RANGE, MAX_GAP_S, ReplayInfo, stream, systems_of
from .sinks import Sink, check_out
from .summary import Summary, row, text

PLOT_BLOCK = 8  # samples per plotted point (max of Tn, min of validity): 10 Hz


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("logs", nargs="+", metavar="LOG",
                   help="CAN logs: .log (candump -L), .asc, .blf, .trc, .csv (python-can), "
                        ".mcap; .gz looked through")
    p.add_argument("--system", default="all", choices=[*SYSTEMS, "all"],
                   help="diagnosis system(s) to run (default: all)")
    p.add_argument("--dbc", metavar="FILE", help="CAN matrix (default: the packaged hybridiag.dbc)")
    p.add_argument("--start", type=float, metavar="S", help="seconds from the log's first frame")
    p.add_argument("--end", type=float, metavar="S", help="seconds from the log's first frame")
    p.add_argument("--out", metavar="FILE", help="per-sample verdicts: .parquet, .csv or .mcap")
    p.add_argument("--plot", metavar="FIG.png", help="thesis-style Tn figure (one per system)")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="logs replayed in parallel")
    p.add_argument("--chunk", type=int, default=DEFAULT_CHUNK, metavar="FRAMES",
                   help=f"frames per chunk (memory bound; default {DEFAULT_CHUNK})")
    p.add_argument("--max-gap", type=float, default=MAX_GAP_S, metavar="S",
                   help=f"a time jump longer than this restarts the replay (default {MAX_GAP_S:g} s)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")


@dataclass
class Options:
    system: str
    dbc: str | None
    start: float | None
    end: float | None
    out: str | None
    plot: str | None
    chunk: int
    max_gap: float
    progress: bool


def _named(path: str | None, log: str, many: bool, system: str | None = None) -> str | None:
    if path is None:
        return None
    stem, suffix = os.path.splitext(path)
    if many:
        name = os.path.basename(log)
        for s in (".gz", os.path.splitext(name[:-3] if name.endswith(".gz") else name)[1]):
            if s and name.endswith(s):
                name = name[: -len(s)]
        stem = f"{stem}_{name}"
    if system is not None:
        stem = f"{stem}_{system}"
    return stem + suffix


class _PlotKeeper:
    """A 10 Hz copy of t, Tn and validity for the figure (block max / block min)."""

    def __init__(self) -> None:
        self.parts: list[pd.DataFrame] = []

    def add(self, v: pd.DataFrame) -> None:
        cols = [c for c in v.columns if c.startswith(("Tn_", "valid_"))]
        n = len(v) // PLOT_BLOCK * PLOT_BLOCK
        if n == 0:
            self.parts.append(v[["t"] + cols].iloc[:1])
            return
        d = {"t": v["t"].to_numpy()[:n:PLOT_BLOCK]}
        for c in cols:
            x = v[c].to_numpy()[:n].reshape(-1, PLOT_BLOCK)
            d[c] = x.min(axis=1) if c.startswith("valid_") else np.nanmax(
                np.where(np.isfinite(x), x, -np.inf), axis=1)
        self.parts.append(pd.DataFrame(d))

    def draw(self, path: str, systems, log: str, many: bool) -> list[str]:
        from hybridiag.plots import plot_test_quantities

        df = pd.concat(self.parts, ignore_index=True)
        out = []
        for s in systems:
            target = _named(path, log, many, s if len(systems) > 1 else None)
            plot_test_quantities(df, s, target, title=f"{s.upper()} - {os.path.basename(log)}")
            out.append(target)
        return out


def run_one(log: str, opt: Options, many: bool) -> tuple[str | None, dict | None, str | None]:
    """Replay one log; returns (summary text, table row, error). Never raises."""
    try:
        return _run_one(log, opt, many) + (None,)
    except HybridiagError as e:
        return None, None, str(e)
    except OSError as e:
        return None, None, f"{log}: {e.strerror or e}"
    except Exception as e:  # noqa: BLE001 - one line per log, never a traceback
        if os.environ.get("HYBRIDIAG_DEBUG"):
            raise
        return None, None, f"{log}: internal error: {type(e).__name__}: {e}"


def _run_one(log: str, opt: Options, many: bool) -> tuple[str, dict]:
    systems = systems_of(opt.system)
    info = ReplayInfo(log, systems, ReadReport(log))
    summary = Summary(systems)
    sink = Sink(_named(opt.out, log, many), systems) if opt.out else None
    keeper = _PlotKeeper() if opt.plot else None
    bar = None
    if opt.progress:
        from tqdm import tqdm

        bar = tqdm(unit=" frames", unit_scale=True, desc=os.path.basename(log), leave=False,
                   disable=None, file=sys.stderr)
    try:
        for inputs, verdicts in stream(
            log, systems, start=opt.start, end=opt.end, dbc=opt.dbc, chunk=opt.chunk,
            max_gap=opt.max_gap, info=info, progress=bar.update if bar is not None else None,
        ):
            summary.update(verdicts)
            if sink is not None:
                sink.write(inputs, verdicts, info.t0_log or 0.0)
            if keeper is not None:
                keeper.add(verdicts)
    except BaseException:
        if sink is not None:
            sink.close()
            if os.path.exists(sink.path):
                os.remove(sink.path)  # no half-written results file named like a good one
        raise
    finally:
        if bar is not None:
            bar.close()
    if sink is not None:
        sink.close()
    out = text(info, summary)
    if sink is not None:
        out += f"\n  verdicts -> {sink.path}"
    if keeper is not None:
        out += "\n  figure -> " + ", ".join(keeper.draw(opt.plot, systems, log, many))
    return out, row(info, summary)


def run(args: argparse.Namespace) -> int:
    if args.jobs < 1:
        raise InputError(f"--jobs must be >= 1, got {args.jobs}")
    if args.chunk < 1000:
        raise InputError(f"--chunk must be >= 1000 frames, got {args.chunk}")
    in_range(args.max_gap, "--max-gap", MAX_GAP_RANGE[0], MAX_GAP_RANGE[1], unit="s")
    if args.start is not None and args.start < 0:
        raise InputError(f"--start must be >= 0 s, got {args.start}")
    if args.end is not None and args.start is not None and args.end <= args.start:
        raise InputError(f"--end ({args.end}) must be after --start ({args.start})")
    if args.out:
        check_out(args.out)
    if args.plot:
        check_output(args.plot, FIGURE_SUFFIXES, "--plot")
    for log in args.logs:
        if not os.path.isfile(log):
            raise InputError(f"{log}: no such file")
    many = len(args.logs) > 1
    opt = Options(args.system, args.dbc, args.start, args.end, args.out, args.plot,
                  args.chunk, args.max_gap, progress=not args.quiet and not many)
    if args.dbc:
        from hybridiag.can.codec import Codec

        Codec(args.dbc)  # a DBC that does not load fails once, here, in one line
    results = _run_all(args.logs, opt, args.jobs, many, quiet=args.quiet)
    failed = [(log, err) for log, (_, _, err) in zip(args.logs, results) if err]
    if not many:
        txt, _, err = results[0]
        if err:
            raise InputError(err)
        print(txt)
        return 0
    for (txt, _, _err) in results:
        if txt:
            print(txt)
    rows = [r for (_, r, _) in results if r]
    if rows:
        print()
        print(pd.DataFrame(rows).to_string(index=False))
    for _log, err in failed:
        print(f"hybridiag: error: {err}", file=sys.stderr)
    return 0 if not failed else (2 if len(failed) == len(args.logs) else 1)


def _run_all(logs, opt: Options, jobs: int, many: bool, quiet: bool):
    if jobs == 1 or len(logs) == 1:
        if quiet or not many:
            return [run_one(log, opt, many) for log in logs]
        from tqdm import tqdm

        return [run_one(log, opt, many) for log in tqdm(logs, unit=" log", file=sys.stderr)]
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    results: list = [None] * len(logs)
    with ProcessPoolExecutor(max_workers=min(jobs, len(logs))) as ex:
        futures = {ex.submit(run_one, log, opt, many): i for i, log in enumerate(logs)}
        from concurrent.futures import as_completed

        for f in tqdm(as_completed(futures), total=len(logs), unit=" log",
                      disable=True if quiet else None, file=sys.stderr):
            results[futures[f]] = f.result()
    return results
