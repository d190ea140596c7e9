"""Run every benchmark in bench/ (``make bench``); each prints its own report.

Benchmarks measure; they are not tests and have no pass/fail beyond a crash. Their
numbers go into the README and the issue notes.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv: list[str]) -> int:
    names = argv or sorted(p.stem for p in HERE.glob("bench_*.py"))
    failed = []
    for name in names:
        path = HERE / f"{name.removesuffix('.py')}.py"
        print(f"\n=== {path.name} ===", flush=True)
        t = time.perf_counter()
        r = subprocess.run([sys.executable, str(path)], cwd=HERE.parent)
        print(f"--- {path.name}: exit {r.returncode}, {time.perf_counter() - t:.1f} s wall", flush=True)
        if r.returncode:
            failed.append(path.name)
    if failed:
        print(f"\nfailed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
