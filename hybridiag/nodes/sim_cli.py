"""``hybridiag sim``: simulate the truck on a cycle, to a table or a CAN log."""

from __future__ import annotations

from pathlib import Path

from hybridiag.errors import InputError
from hybridiag.formats.registry import FIGURE_SUFFIXES, LOG_OUT_SUFFIXES, TABLE_SUFFIXES

from .options import (
    add_drive_arguments,
    add_frames_argument,
    add_timing_arguments,
    check_frames,
    timing_options,
)


def add_arguments(parser) -> None:
    add_drive_arguments(parser, cycle_required=True)
    parser.add_argument("--out", required=True, metavar="FILE",
                        help=f"output: a table ({' '.join(TABLE_SUFFIXES)}) or a CAN log "
                             f"({' '.join(LOG_OUT_SUFFIXES)})")
    parser.add_argument("--plot", default=None, metavar="FIG.png",
                        help="also draw speed, torques and SoC (like Figs 3.5-3.6)")
    add_frames_argument(parser)
    add_timing_arguments(parser)


def run(args) -> int:
    from hybridiag.formats.outfile import check_outputs, replacing

    check_frames(args.frames, args.out, "--out")
    cycle_file = [args.cycle] if str(args.cycle).lower().endswith(".csv") else []
    suffix = check_outputs({"--out": (args.out, TABLE_SUFFIXES + LOG_OUT_SUFFIXES),
                            "--plot": (args.plot, FIGURE_SUFFIXES)}, cycle_file)["--out"]
    if args.duration is not None and not args.duration > 0:
        raise InputError(f"--duration must be > 0 s, got {args.duration}")

    from hybridiag.sim import simulate

    df = simulate(args.cycle, faults=args.fault, seed=args.seed, noise=not args.no_noise,
                  machine=args.machine, duration=args.duration)
    with replacing(args.out, "--out") as out:
        if suffix == ".parquet":
            df.attrs = {}  # the ledger is a run summary, not table metadata
            df.to_parquet(out, index=False)
        elif suffix == ".csv":
            df.to_csv(out, index=False)
        else:
            mode, kw = timing_options(args)
            if mode == "burst":
                from hybridiag.formats.writers import write_log

                write_log(df, out, ros2=args.frames == "ros2")
            else:
                from hybridiag.formats.writers import write_frames

                from .plant import encode_drive

                write_frames(encode_drive(df, args.seed, bus_timing=mode, **kw), str(out),
                             ros2=args.frames == "ros2")
    if args.plot is not None:
        from hybridiag.sim.plot import plot_drive

        name = Path(str(args.cycle)).name
        faults = ", ".join(args.fault) if args.fault else "no fault"
        noise = ", no noise" if args.no_noise else ""
        with replacing(args.plot, "--plot") as fig:
            plot_drive(df, fig, f"{name}: {faults}, seed {args.seed}{noise}")
    return 0
