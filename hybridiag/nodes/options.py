"""Options shared by the bus commands (python-can conventions)."""

from __future__ import annotations

import argparse


def add_bus_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("bus (python-can; unset = its config file / CAN_INTERFACE, CAN_CHANNEL, "
                             "else the embedded virtual bus)")
    g.add_argument("--interface", "-i", default=None,
                   help="python-can interface: virtual, socketcan, ... (udp_multicast is refused)")
    g.add_argument("--channel", "-c", default=None, help="channel, e.g. vcan0")


def add_drive_arguments(p: argparse.ArgumentParser, cycle_required: bool = False) -> None:
    """The simulated drive: cycle, faults, seed, duration, noise (sim, plant, hil)."""
    if cycle_required:
        p.add_argument("--cycle", required=True, metavar="ftp75|highway|FILE.csv",
                       help="driving cycle: a built-in name or a CSV of time_s, speed_mps[, grade]")
    else:
        p.add_argument("--cycle", default="ftp75", metavar="ftp75|highway|FILE.csv",
                       help="driving cycle: a built-in name or a CSV of time_s, speed_mps[, grade] "
                            "(default ftp75)")
    p.add_argument("--fault", action="append", default=[], metavar="NAME[=SIZE][@T0]",
                   help="inject a fault, e.g. f_em_R=-0.5@400 (repeatable; size and onset "
                        "default to Table 4.1 and 400 s)")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="simulate only the first S s")
    p.add_argument("--no-noise", action="store_true", help="noise-free sensors")
    p.add_argument("--machine", choices=("dc", "map"), default=None,
                   help="electric machine: dc (electricmotor_quasistatic2, chapters 4-5) or map "
                        "(the map-based PMSM of chapter 6); default dc, for hil the system's own")


def add_plant_arguments(p: argparse.ArgumentParser) -> None:
    """The drive, and how fast the plant puts it on the bus (plant, hil)."""
    add_drive_arguments(p)
    p.add_argument("--realtime", type=float, default=1.0, metavar="X",
                   help="real-time factor (1 = real time, 0 = as fast as the bus carries without loss)")


# Pacing faster than this is "as fast as possible" by another name (and 1/x overflows)
REALTIME_MAX = 1000.0


def check_realtime(x: float) -> float:
    from ..validate import in_range

    return in_range(x, "--realtime", 1.0 / REALTIME_MAX, REALTIME_MAX, zero_ok=True)


def check_paths(out: str | None, log: str | None) -> None:
    """Fail before the run, not after it, on an output we cannot write."""
    from ..formats.registry import LOG_OUT_SUFFIXES, RESULT_SUFFIXES, check_output

    if out is not None:
        check_output(out, RESULT_SUFFIXES, "--out")
    if log is not None:
        check_output(log, LOG_OUT_SUFFIXES, "--log")
