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
from typing import TYPE_CHECKING

import numpy as np

from hybridiag.errors import HybridiagError, InputError
from hybridiag.formats.registry import DEFAULT_CHUNK, FIGURE_SUFFIXES, STDIN, check_output
from hybridiag.formats.report import ReadReport
from hybridiag.systems import SYSTEMS
from hybridiag.validate import in_range

from .pipeline import MAX_GAP_RANGE, MAX_GAP_S, ReplayInfo, stream, systems_of
from .sinks import Sink, check_out
from .summary import Summary, row, text
from .timeline import Timeline

if TYPE_CHECKING:  # pandas is imported for figures, results MCAP and the many-log table only
    import pandas as pd

PLOT_BLOCK = 8  # samples per plotted point (max of Tn, min of validity): 10 Hz


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("logs", nargs="+", metavar="LOG",
                   help="CAN logs: .log (candump -L), .asc, .blf, .trc, .csv (python-can), "
                        ".mcap, .mf4; .gz looked through; '-' reads a candump -L stream from "
                        "standard input and prints the verdict timeline as it goes")
    add_system_arguments(p)
    p.add_argument("--dbc", metavar="FILE", help="CAN matrix (default: the packaged hybridiag.dbc)")
    p.add_argument("--signal-map", metavar="FILE.toml",
                   help="the DBC's names for the vocabulary's signals ([signals] U_b_sens_a = \"Name\")")
    p.add_argument("--start", type=float, metavar="S", help="seconds from the log's first frame")
    p.add_argument("--end", type=float, metavar="S", help="seconds from the log's first frame")
    p.add_argument("--out", metavar="FILE", help="per-sample verdicts: .parquet, .csv or .mcap")
    p.add_argument("--plot", metavar="FIG.png", help="thesis-style Tn figure (one per system)")
    p.add_argument("--onset", type=float, metavar="S",
                   help="mark a known fault onset on the figure (s, on the replay's time axis)")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="logs replayed in parallel")
    p.add_argument("--chunk", type=int, default=DEFAULT_CHUNK, metavar="FRAMES",
                   help=f"frames per chunk (memory bound; default {DEFAULT_CHUNK})")
    p.add_argument("--max-gap", type=float, default=MAX_GAP_S, metavar="S",
                   help=f"a time jump longer than this restarts the replay (default {MAX_GAP_S:g} s)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")


def add_system_arguments(p: argparse.ArgumentParser) -> None:
    """--system and --machine (replay and fleet)."""
    p.add_argument("--system", default="all", choices=[*SYSTEMS, "all"],
                   help="diagnosis system(s) to run (default: all, every system of the "
                        "truck's machine)")
    p.add_argument("--machine", choices=("dc", "map"), default=None,
                   help="the truck's electric machine: dc (chapters 4-5: ds1-ds3, ds2i; the "
                        "simulator's default) or map (chapter 6: ds4); default dc, or the "
                        "machine of the system named")


def resolve_systems(args: argparse.Namespace) -> tuple[str, ...]:
    """The systems of --system and --machine, checked (one line if they disagree)."""
    return systems_of(args.system, getattr(args, "machine", None))


@dataclass
class Options:
    system: str | tuple[str, ...]
    dbc: str | None
    start: float | None
    end: float | None
    out: str | None
    plot: str | None
    chunk: int
    max_gap: float
    progress: bool
    tags: dict | None = None
    onset: float | None = None
    signal_map: dict | None = None


def _named(path: str | None, log: str, many: bool, system: str | None = None,
           tag: str | None = None) -> str | None:
    """The output for ``log``: ``path`` itself, or with several logs ``<stem>_<tag>``
    (``tag``: the log's name without its suffixes, made unique by :func:`log_tags`)."""
    if path is None:
        return None
    stem, suffix = os.path.splitext(path)
    if many:
        stem = f"{stem}_{tag or _log_name(log)}"
    if system is not None:
        stem = f"{stem}_{system}"
    return stem + suffix


def _log_name(log: str) -> str:
    name = os.path.basename(log)
    for s in (".gz", os.path.splitext(name[:-3] if name.endswith(".gz") else name)[1]):
        if s and name.endswith(s):
            name = name[: -len(s)]
    return name


def log_tags(logs: list[str]) -> dict[str, str]:
    """A distinct output tag per log: its name, or for logs of one name in several
    folders the folder too (``a/run.log``, ``b/run.log`` -> ``a_run``, ``b_run``), or a
    running number as the last resort."""
    tags = {log: _log_name(log) for log in logs}
    counts: dict[str, int] = {}
    for t in tags.values():
        counts[t] = counts.get(t, 0) + 1
    for log in logs:
        if counts[tags[log]] > 1:
            folder = os.path.basename(os.path.dirname(os.path.abspath(log))) or "root"
            tags[log] = f"{folder}_{tags[log]}"
    seen: dict[str, int] = {}
    for i, log in enumerate(logs):
        t = tags[log]
        if t in seen:
            tags[log] = f"{t}_{i + 1}"
        seen[tags[log]] = i
    return tags


class _PlotKeeper:
    """A 10 Hz copy of t, Tn and validity for the figure (block max / block min)."""

    def __init__(self) -> None:
        self.parts: list[pd.DataFrame] = []

    def add(self, v: pd.DataFrame) -> None:
        import pandas as pd

        cols = [c for c in v.columns if c.startswith(("Tn_", "valid_", "alarm_", "dtc_"))]
        n = len(v) // PLOT_BLOCK * PLOT_BLOCK
        if n == 0:
            self.parts.append(v[["t"] + cols].iloc[:1])
            return
        d = {"t": v["t"].to_numpy()[:n:PLOT_BLOCK]}
        for c in cols:
            if c.startswith("dtc_"):  # the block's last word: when a DTC was confirmed
                d[c] = v[c].to_numpy()[PLOT_BLOCK - 1:n:PLOT_BLOCK]
                continue
            x = v[c].to_numpy()[:n].reshape(-1, PLOT_BLOCK)
            if c.startswith("valid_"):
                d[c] = x.min(axis=1)
            elif c.startswith("alarm_"):
                d[c] = x.max(axis=1)
            else:
                d[c] = np.nanmax(np.where(np.isfinite(x), x, -np.inf), axis=1)
        self.parts.append(pd.DataFrame(d))

    def draw(self, path: str, systems, log: str, many: bool, tag: str | None = None,
             onset: float | None = None) -> list[str]:
        import pandas as pd

        from hybridiag.formats.outfile import replacing
        from hybridiag.plots import plot_test_quantities

        df = pd.concat(self.parts, ignore_index=True)
        out = []
        for s in systems:
            target = _named(path, log, many, s if len(systems) > 1 else None, tag)
            with replacing(target, "--plot") as tmp:
                plot_test_quantities(df, s, tmp, t0=onset,
                                     title=f"{s.upper()}, replay of {os.path.basename(log)}")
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
    from contextlib import ExitStack

    from hybridiag.formats.outfile import replacing

    systems = systems_of(opt.system)
    info = ReplayInfo(log, systems, ReadReport(log))
    summary = Summary(systems)
    tag = (opt.tags or {}).get(log)
    target = _named(opt.out, log, many, tag=tag) if opt.out is not None else None
    keeper = _PlotKeeper() if opt.plot else None
    mcap_out = target is not None and str(target).lower().endswith(".mcap")
    live = log == STDIN
    timelines = [Timeline(s, label=f"{s}: " if len(systems) > 1 else "") for s in systems] \
        if live else []
    if live:
        print(f"replaying standard input (candump -L), {', '.join(systems)}: the verdict "
              "timeline as it happens", flush=True)
    bar = None
    if opt.progress and not live and sys.stderr.isatty():  # tqdm(disable=None) shows
        from tqdm import tqdm  # nothing elsewhere: no import

        bar = tqdm(unit=" frames", unit_scale=True, desc=os.path.basename(log), leave=False,
                   disable=None, file=sys.stderr)
    with ExitStack() as stack:
        # the results go to a temporary name, renamed to the target when complete: a
        # failure leaves whatever the target was (never a half file, never a deletion)
        sink = None
        if target is not None:
            from hybridiag.formats.results import provenance

            meta = provenance(systems, source=os.path.abspath(log), dbc=opt.dbc, command="replay")
            sink = Sink(stack.enter_context(replacing(target, "--out")), systems, meta=meta,
                        dbc=opt.dbc)
            stack.callback(sink.close)
        try:
            for inputs, verdicts in stream(
                log, systems, start=opt.start, end=opt.end, dbc=opt.dbc, chunk=opt.chunk,
                max_gap=opt.max_gap, info=info, progress=bar.update if bar is not None else None,
                signal_map=opt.signal_map, columnar=True,
            ):
                summary.update(verdicts)  # reads the columns: no DataFrame
                table = verdicts.to_pandas() if (timelines or keeper is not None or mcap_out) \
                    else None
                for tl in timelines:
                    tl(table)
                if sink is not None:  # parquet and CSV are written from the columns
                    if mcap_out:
                        sink.write(inputs.to_pandas(), table, info.t0_log or 0.0)
                    else:
                        sink.write(inputs, verdicts, info.t0_log or 0.0)
                if keeper is not None:
                    keeper.add(table)
        finally:
            if bar is not None:
                bar.close()
    out = text(info, summary)
    if target is not None:
        out += f"\n  verdicts -> {target}"
    if keeper is not None:
        out += "\n  figure -> " + ", ".join(keeper.draw(opt.plot, systems, log, many, tag, opt.onset))
    return out, row(info, summary)


def check_run_outputs(args: argparse.Namespace, tags: dict[str, str]) -> None:
    """Every output this run will write, checked before any log is read: known suffix,
    a folder that exists, a file can be made there, none is an input, no two alike."""
    from hybridiag.formats.outfile import check_outputs
    from hybridiag.formats.registry import RESULT_SUFFIXES

    many = len(args.logs) > 1
    systems = systems_of(args.system)
    outputs: dict = {}
    for log in args.logs:
        where = f" (for {log})" if many else ""
        if args.out is not None:
            outputs[f"--out{where}"] = (_named(args.out, log, many, tag=tags[log]), RESULT_SUFFIXES)
        if args.plot is not None:
            for s in systems:
                outputs[f"--plot {s}{where}"] = (
                    _named(args.plot, log, many, s if len(systems) > 1 else None, tags[log]),
                    FIGURE_SUFFIXES)
    if args.out is not None:
        check_out(args.out)  # the option as given names the error first
    if args.plot is not None:
        check_output(args.plot, FIGURE_SUFFIXES, "--plot")
    check_outputs(outputs, inputs=list(args.logs) + ([args.dbc] if args.dbc else []))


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
    args.system = resolve_systems(args)
    if STDIN in args.logs and len(args.logs) > 1:
        raise InputError("'-' (standard input) must be the only LOG")
    for log in args.logs:
        if log != STDIN and not os.path.isfile(log):
            raise InputError(f"{log}: no such file")
    many = len(args.logs) > 1
    tags = log_tags(list(args.logs))
    check_run_outputs(args, tags)
    opt = Options(args.system, args.dbc, args.start, args.end, args.out, args.plot,
                  args.chunk, args.max_gap, progress=not args.quiet and not many, tags=tags,
                  onset=getattr(args, "onset", None))
    if args.signal_map:
        from hybridiag.can.dbccheck import load_signal_map

        opt.signal_map = load_signal_map(args.signal_map)
    if args.dbc or opt.signal_map:
        from hybridiag.can.codec import Codec
        from hybridiag.can.dbccheck import check_systems

        # a DBC that does not load, or lacks a signal a system needs, fails once, here,
        # in one line, before any log is read
        check_systems(Codec(args.dbc, opt.signal_map), systems_of(args.system))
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
        import pandas as pd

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
