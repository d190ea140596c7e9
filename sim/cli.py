"""``hybridiag sim``: simulate the truck on a cycle, to a table or a CAN log."""

from __future__ import annotations

import os
from pathlib import Path

from hybridiag.errors import InputError

TABLE_SUFFIXES = (".parquet", ".csv")
LOG_SUFFIXES = (".mcap", ".blf", ".log", ".asc", ".trc")
PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def add_arguments(parser) -> None:
    parser.add_argument("--cycle", required=True, metavar="ftp75|highway|FILE.csv",
                        help="driving cycle: a built-in name or a CSV of time_s, speed_mps[, grade]")
    parser.add_argument("--fault", action="append", default=[], metavar="NAME[=SIZE][@T0]",
                        help="inject a fault, e.g. f_em_R=-0.5@400 (repeatable; size and onset "
                             "default to Table 4.1 and 400 s)")
    parser.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    parser.add_argument("--no-noise", action="store_true", help="noise-free sensors")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="simulate only the first S seconds")
    parser.add_argument("--out", required=True, metavar="FILE",
                        help="output: .parquet/.csv table, or a CAN log (.mcap .blf .log .asc .trc)")
    parser.add_argument("--plot", default=None, metavar="FIG.png",
                        help="also draw speed, torques and SoC (like Figs 3.5-3.6)")


def _check_writable(path: Path, what: str) -> None:
    if path.is_dir():
        raise InputError(f"{what} {path} is a directory")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"{what} {path}: directory {parent} does not exist")
    if path.exists():
        if not os.access(path, os.W_OK):
            raise InputError(f"{what} {path} is not writable")
    elif not os.access(parent, os.W_OK):
        raise InputError(f"{what} {path}: directory {parent} is not writable")


def run(args) -> int:
    out = Path(args.out)
    suffix = out.suffix.lower()
    if suffix not in TABLE_SUFFIXES + LOG_SUFFIXES:
        known = ", ".join(TABLE_SUFFIXES + LOG_SUFFIXES)
        raise InputError(f"--out {out}: unknown suffix '{suffix}' (use {known})")
    _check_writable(out, "--out")
    write_log = None
    if suffix in LOG_SUFFIXES:
        try:
            from hybridiag.replay.writers import write_log
        except ImportError:
            raise InputError("CAN log output needs hybridiag.replay.writers") from None
    if args.plot is not None:
        plot = Path(args.plot)
        if plot.suffix.lower() not in PLOT_SUFFIXES:
            known = ", ".join(PLOT_SUFFIXES)
            raise InputError(f"--plot {plot}: unknown suffix '{plot.suffix}' (use {known})")
        _check_writable(plot, "--plot")
    if args.duration is not None and not args.duration > 0:
        raise InputError(f"--duration must be > 0 s, got {args.duration}")

    from .simulate import simulate

    df = simulate(args.cycle, faults=args.fault, seed=args.seed, noise=not args.no_noise,
                  duration=args.duration)
    if suffix == ".parquet":
        df.attrs = {}  # the ledger is a run summary, not table metadata
        df.to_parquet(out, index=False)
    elif suffix == ".csv":
        df.to_csv(out, index=False)
    else:
        write_log(df, out)
    if args.plot is not None:
        from .plot import plot_drive

        name = Path(str(args.cycle)).name
        faults = ", ".join(args.fault) if args.fault else "no fault"
        noise = ", no noise" if args.no_noise else ""
        plot_drive(df, args.plot, f"{name}: {faults}, seed {args.seed}{noise}")
    return 0
