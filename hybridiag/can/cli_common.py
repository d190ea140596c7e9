"""Options shared by the bus commands (python-can conventions)."""

from __future__ import annotations

import argparse


def add_bus_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("bus (python-can; unset = its config file / CAN_INTERFACE, CAN_CHANNEL, "
                             "else the embedded virtual bus)")
    g.add_argument("--interface", "-i", default=None,
                   help="python-can interface: virtual, socketcan, ... (udp_multicast is refused)")
    g.add_argument("--channel", "-c", default=None, help="channel, e.g. vcan0")


def add_plant_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cycle", default="ftp75", help="driving cycle: ftp75, highway or a CSV (default ftp75)")
    p.add_argument("--fault", action="append", default=[], metavar="F[=SIZE][@T]",
                   help="inject a fault, e.g. f_em_R=-0.5@400 (repeatable)")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="simulate only the first S s")
    p.add_argument("--no-noise", action="store_true", help="noise-free sensors")
    p.add_argument("--realtime", type=float, default=1.0, metavar="X",
                   help="real-time factor (1 = real time, 0 = as fast as the bus carries without loss)")


def check_realtime(x: float) -> float:
    from ..errors import InputError

    if not x >= 0 or x != x or x == float("inf"):
        raise InputError(f"--realtime must be >= 0 and finite, not {x}")
    return x


TABLE_SUFFIXES = (".parquet", ".csv", ".mcap")
LOG_SUFFIXES = (".log", ".asc", ".blf", ".trc", ".mcap")


def check_paths(out: str | None, log: str | None) -> None:
    """Fail before the run, not after it, on an output format we cannot write."""
    import os

    from ..errors import InputError

    for path, allowed, what in ((out, TABLE_SUFFIXES, "table"), (log, LOG_SUFFIXES, "log")):
        if path is None:
            continue
        suffix = os.path.splitext(str(path))[1].lower()
        if suffix not in allowed:
            raise InputError(f"{path}: unknown {what} format '{suffix}' (choose from {', '.join(allowed)})")
        d = os.path.dirname(os.path.abspath(str(path)))
        if not os.path.isdir(d):
            raise InputError(f"{path}: directory {d} does not exist")
