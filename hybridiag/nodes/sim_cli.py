"""``hybridiag sim``: simulate the truck on a cycle, to a table or a CAN log."""

from __future__ import annotations

from pathlib import Path

from hybridiag.errors import InputError
from hybridiag.formats.registry import FIGURE_SUFFIXES, LOG_OUT_SUFFIXES, TABLE_SUFFIXES, check_output

from .options import add_drive_arguments


def add_arguments(parser) -> None:
    add_drive_arguments(parser, cycle_required=True)
    parser.add_argument("--out", required=True, metavar="FILE",
                        help=f"output: a table ({' '.join(TABLE_SUFFIXES)}) or a CAN log "
                             f"({' '.join(LOG_OUT_SUFFIXES)})")
    parser.add_argument("--plot", default=None, metavar="FIG.png",
                        help="also draw speed, torques and SoC (like Figs 3.5-3.6)")


def run(args) -> int:
    suffix = check_output(args.out, TABLE_SUFFIXES + LOG_OUT_SUFFIXES, "--out")
    if args.plot is not None:
        check_output(args.plot, FIGURE_SUFFIXES, "--plot")
    if args.duration is not None and not args.duration > 0:
        raise InputError(f"--duration must be > 0 s, got {args.duration}")

    from hybridiag.sim import simulate

    df = simulate(args.cycle, faults=args.fault, seed=args.seed, noise=not args.no_noise, machine=args.machine,
                  duration=args.duration)
    out = Path(args.out)
    if suffix == ".parquet":
        df.attrs = {}  # the ledger is a run summary, not table metadata
        df.to_parquet(out, index=False)
    elif suffix == ".csv":
        df.to_csv(out, index=False)
    else:
        from hybridiag.formats.writers import write_log

        write_log(df, out)
    if args.plot is not None:
        from hybridiag.sim.plot import plot_drive

        name = Path(str(args.cycle)).name
        faults = ", ".join(args.fault) if args.fault else "no fault"
        noise = ", no noise" if args.no_noise else ""
        plot_drive(df, args.plot, f"{name}: {faults}, seed {args.seed}{noise}")
    return 0
