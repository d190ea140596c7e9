#!/usr/bin/env python3
"""A long highway drive through the emulated Cortex-M4F (qemu mps2-an386), as frames.

Builds the PIL runner for the board and the host (port/Makefile), writes the drive as a
frame stream (port/pil/vectors.py: drive_vectors), runs it through sampler and every
diagnosis system on both, streaming through semihosting file I/O, and compares the two
outputs byte for byte; prints the wall time of each run and the instruction counts.

usage: python bench/bench_port.py [--hours H] (default 1)
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main(argv: list[str]) -> int:
    if shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None:
        print("bench_port: needs the ARM toolchain and qemu (make port-check names the packages)")
        return 1
    subprocess.run(["make", "-s", "-C", str(ROOT / "port"), "tools", "elf", "host"], check=True,
                   stdout=subprocess.DEVNULL)
    return subprocess.call([sys.executable, str(ROOT / "port" / "pil" / "pil.py"), "drive", *argv])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
