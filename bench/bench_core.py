#!/usr/bin/env python3
"""Cost of the C core: instructions per hd_step and state size, per diagnosis system.

Builds csrc/test/bench_step.c with the core (-O2, the lint flags, float and double),
runs it under ``valgrind --tool=callgrind --toggle-collect=hd_step`` so that only the
instructions executed inside hd_step (and what it calls) are counted, and divides by
the number of steps. The drive is the synthetic one of csrc/test/scenario.h (every
test valid for long stretches, re-initialisations at each gear change); "invalid" runs
the same with every input unavailable (the cheapest path).

With --signatures it also prints the empirical fault-signature matrices of the
consistency oracle (tests/test_core_consistency.py: noise-free FTP75, one fault at
400 s, the largest deviation of each residual after the onset in units of its nu).

usage: python bench/bench_core.py [--steps N] [--signatures]
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CSRC = ROOT / "csrc"
CFLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Wconversion", "-Werror", "-pedantic"]
sys.path.insert(0, str(ROOT))
from hybridiag.systems import all_specs  # noqa: E402

SYSTEMS = {s.name: s.id for s in all_specs()}


def build(tmp: Path, double: bool) -> Path:
    exe = tmp / ("bench_step_d" if double else "bench_step_f")
    cmd = ["cc", *CFLAGS, *(["-DHD_REAL_DOUBLE"] if double else []), f"-I{CSRC}", "-o", str(exe),
           str(CSRC / "test" / "bench_step.c"), *map(str, sorted(CSRC.glob("*.c"))), "-lm"]
    subprocess.run(cmd, check=True)
    return exe


def instructions(exe: Path, system: int, steps: int, invalid: bool, tmp: Path) -> tuple[float, int]:
    out = tmp / f"cg.{system}.{int(invalid)}.{exe.name}"
    args = [str(exe), str(system), str(steps)] + (["invalid"] if invalid else [])
    p = subprocess.run(["valgrind", "--tool=callgrind", "--toggle-collect=hd_step",
                        f"--callgrind-out-file={out}", *args], capture_output=True, text=True, check=True)
    m = re.search(r"state_size (\d+)", p.stdout)
    text = out.read_text()
    tot = re.search(r"^(?:summary|totals):\s+(\d+)", text, re.M)
    if not (m and tot):
        raise SystemExit(f"bench_core: cannot read callgrind output of {exe.name}")
    return int(tot.group(1)) / steps, int(m.group(1))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=80 * 120, help="steps per run (default 2 min of drive)")
    ap.add_argument("--signatures", action="store_true", help="also print the empirical fault signatures")
    a = ap.parse_args(argv)
    if shutil.which("valgrind") is None or shutil.which("cc") is None:
        print("bench_core: needs cc and valgrind", file=sys.stderr)
        return 1
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        print(f"instructions per hd_step (callgrind Ir, mean over {a.steps} steps) and state size")
        print(f"{'system':8}{'build':8}{'drive':>10}{'invalid':>10}{'state B':>10}")
        for double in (False, True):
            exe = build(tmp, double)
            for name, sid in SYSTEMS.items():
                ir, size = instructions(exe, sid, a.steps, False, tmp)
                ir0, _ = instructions(exe, sid, a.steps, True, tmp)
                print(f"{name:8}{'double' if double else 'float':8}{ir:10.0f}{ir0:10.0f}{size:10d}")
    if a.signatures:
        signatures()
    return 0


def signatures() -> None:
    import importlib.util

    spec = importlib.util.spec_from_file_location("consistency", ROOT / "tests" / "test_core_consistency.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    faults = {f: mod.sim.simulate("ftp75", faults=[f"{f}@{mod.ONSET}"], noise=False,
                                  duration=mod.FAULT_DURATION) for f in mod.FAULT_LIST}
    for system in mod.SYSTEMS:
        m = mod.empirical_signature(faults, system)
        print(f"\n{system}: max |deviation| / nu after the onset (moved if > {mod.MOVED})")
        print(m.map(lambda x: f"{x:.3g}").to_string())


if __name__ == "__main__":
    raise SystemExit(main())
