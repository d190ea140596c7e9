"""Options shared by the bus commands (python-can conventions)."""

from __future__ import annotations

import argparse
import sys


def add_bus_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("bus (python-can: each option not given comes from CAN_INTERFACE, "
                             "CAN_CHANNEL, CAN_BITRATE, CAN_CONFIG, else its config file, key by key; "
                             "with no interface anywhere, the embedded virtual bus)")
    g.add_argument("--interface", "-i", default=None,
                   help="python-can interface: virtual, socketcan, ... (udp_multicast is refused)")
    g.add_argument("--channel", "-c", default=None, help="channel, e.g. vcan0")
    g.add_argument("--bitrate", type=int, default=None, metavar="BIT/S", help="bus bitrate")
    g.add_argument("--fd", action="store_const", const=True, default=None, help="CAN FD bus")
    g.add_argument("--bus-kwarg", action="append", default=[], metavar="KEY=VALUE",
                   help="any other python-can bus argument (repeatable; the value is read as "
                        "python-can reads its config file: numbers, true/false, else text)")


def bus_config(args: argparse.Namespace) -> dict:
    """What the user gave for the bus, as python-can config keys (see add_bus_arguments)."""
    from can.util import cast_from_string

    from ..can.bus import given_config
    from ..errors import InputError

    if args.bitrate is not None and not args.bitrate > 0:
        raise InputError(f"--bitrate must be > 0, got {args.bitrate}")
    extra = {}
    for kv in args.bus_kwarg:
        key, eq, value = kv.partition("=")
        if not eq or not key.strip():
            raise InputError(f"--bus-kwarg {kv!r}: expected KEY=VALUE")
        extra[key.strip()] = cast_from_string(value)
    return given_config(args.interface, args.channel, bitrate=args.bitrate, fd=args.fd, extra=extra)


def add_frames_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--frames", choices=("batch", "ros2"), default="batch",
                   help="CAN frames in an .mcap: the fast batch channel (/can/frames, default) or "
                        "ROS 2 can_msgs/msg/Frame (/from_can_bus), which Foxglove shows as it is")


def add_drive_arguments(p: argparse.ArgumentParser, cycle_required: bool = False) -> None:
    """The simulated drive: cycle, faults, seed, duration, noise (sim, plant, hil)."""
    if cycle_required:
        p.add_argument("--cycle", required=True, metavar="NAME|FILE.csv",
                       help="driving cycle: ftp75, highway, longhaul, wltc or a CSV of "
                            "time_s, speed_mps[, grade]")
    else:
        p.add_argument("--cycle", default="ftp75", metavar="NAME|FILE.csv",
                       help="driving cycle: ftp75, highway, longhaul, wltc or a CSV of "
                            "time_s, speed_mps[, grade] (default ftp75)")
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


def add_timing_arguments(p: argparse.ArgumentParser) -> None:
    """How the plant's ECUs put their frames on the bus (hybridiag.sim.bus_timing)."""
    g = p.add_argument_group("bus timing")
    g.add_argument("--bus-timing", choices=("real", "burst"), default="real",
                   help="real: one sender per ECU of the truck with its own phase, clock drift and "
                        "jitter (default); burst: every sample's frames together, half a period off "
                        "the grid")
    g.add_argument("--bus-jitter", type=float, default=None, metavar="MS",
                   help="release jitter bound per frame, ms (default params.toml bus_timing.jitter)")
    g.add_argument("--bus-loss", type=float, default=None, metavar="P",
                   help="probability that a frame is lost (default 0)")
    g.add_argument("--sender-stop", action="append", default=[], metavar="SENDER@T",
                   help="an ECU that falls silent at T s (engine, tcu, bms, inverter, ems; repeatable)")


def warn_timing(systems, mode: str | None, out=None) -> bool:
    """One line on stderr for each system declared ``synchronous = true`` (validated on
    synchronous samples only, not through a bus with real timing; no shipped system is)
    that is about to run on frames with real bus timing."""
    from ..systems import spec

    if mode != "real":
        return False
    bad = [s for s in systems if spec(s).synchronous]
    for s in bad:
        print(f"hybridiag: warning: {s} is not validated with --bus-timing real (it is declared "
              f"synchronous = true); use --bus-timing burst", file=out or sys.stderr)
    return bool(bad)


def timing_options(args: argparse.Namespace) -> tuple[str, dict]:
    """(bus timing mode, keyword options of hybridiag.sim.bus_timing.schedule) of the CLI."""
    from ..errors import InputError

    kw: dict = {}
    if args.bus_jitter is not None:
        kw["jitter"] = args.bus_jitter * 1e-3
    if args.bus_loss is not None:
        kw["loss"] = args.bus_loss
    stops = {}
    for s in args.sender_stop:
        name, _, t = s.partition("@")
        try:
            stops[name] = float(t)
        except ValueError:
            raise InputError(f"--sender-stop {s!r}: expected SENDER@SECONDS") from None
    if stops:
        kw["stops"] = stops
    if kw and args.bus_timing != "real":
        raise InputError("--bus-jitter, --bus-loss and --sender-stop need --bus-timing real")
    return args.bus_timing, kw


# Pacing faster than this is "as fast as possible" by another name (and 1/x overflows)
REALTIME_MAX = 1000.0


def check_realtime(x: float) -> float:
    from ..validate import in_range

    return in_range(x, "--realtime", 1.0 / REALTIME_MAX, REALTIME_MAX, zero_ok=True)


def check_frames(frames: str, path: str | None, what: str) -> None:
    """``--frames ros2`` says how CAN frames go into an MCAP: any other file is an error."""
    import os

    from ..errors import InputError

    if frames == "ros2" and (path is None or os.path.splitext(str(path))[1].lower() != ".mcap"):
        raise InputError(f"--frames ros2 needs {what} FILE.mcap (ROS 2 frames are an MCAP channel)")


def check_paths(out: str | None, log: str | None, inputs=()) -> None:
    """Fail before the run, not after it, on an output we cannot write, on an output
    that is an input, and on --out and --log naming one file."""
    from ..formats.outfile import check_outputs
    from ..formats.registry import LOG_OUT_SUFFIXES, RESULT_SUFFIXES

    check_outputs({"--out": (out, RESULT_SUFFIXES), "--log": (log, LOG_OUT_SUFFIXES)}, inputs)
