#!/usr/bin/env python3
"""MISRA C:2012 check of the C core with cppcheck's misra addon.

Runs ``cppcheck --addon=misra --std=c99 --inline-suppr`` once over csrc/*.c (every
header of csrc/ comes in through them) and sorts what it reports:

- a finding of a disapplied advisory guideline (suppressions.txt, reasons in the
  re-categorisation table of docs/porting.md) is counted per guideline;
- a deviation is a finding suppressed where it occurs by a
  ``/* cppcheck-suppress misra-c2012-X */`` comment under its justification; they are
  listed from the sources (docs/porting.md has the same table);
- anything else is a finding, and the check fails.

csrc/test/ is not checked: it is the host's test harness (stdio, exit codes), never
built for the ECU.

usage: python port/misra/misra.py
"""

from __future__ import annotations

import re
import shutil
import subprocess
from collections import Counter
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
CSRC = ROOT / "csrc"


def disapplied() -> list[str]:
    lines = (HERE / "suppressions.txt").read_text().splitlines()
    return [x.strip() for x in lines if x.strip() and not x.startswith("#")]


def deviations() -> list[tuple[str, int, str]]:
    out = []
    for p in sorted(CSRC.glob("*.[ch]")):
        for i, line in enumerate(p.read_text().splitlines(), 1):
            m = re.search(r"cppcheck-suppress (misra-c2012-[\d.]+)", line)
            if m:
                out.append((p.name, i + 1, m.group(1)))
    return out


def main() -> int:
    if shutil.which("cppcheck") is None:
        print("misra: cppcheck is missing (apt-get install -y --no-install-recommends cppcheck)")
        return 1
    files = sorted(str(p.relative_to(ROOT)) for p in CSRC.glob("*.c"))
    p = subprocess.run(["cppcheck", "--addon=misra", "--std=c99", "--inline-suppr", "-q",
                        "--template={file}:{line}: {id}", *files], cwd=ROOT, capture_output=True, text=True)
    found = sorted(set(re.findall(r"^(\S+:\d+): (misra-c2012-[\d.]+)$", p.stderr, re.M)))
    other = [x for x in p.stderr.splitlines() if x.strip() and not re.search(r": misra-c2012-", x)]
    off = set(disapplied())
    counts = Counter(rule for _, rule in found if rule in off)
    bad = [(loc, rule) for loc, rule in found if rule not in off]
    print(f"MISRA C:2012 (cppcheck {cppcheck_version()} misra addon) over {len(files)} files of csrc/ "
          "and the headers they include:")
    print("  disapplied advisory guidelines (locations): "
          + ", ".join(f"{r.removeprefix('misra-c2012-')} {counts[r]}" for r in sorted(off, key=rule_key)))
    devs = deviations()
    print(f"  deviations, justified where they occur: {len(devs)}: "
          + ", ".join(f"{r.removeprefix('misra-c2012-')} {f}:{line}" for f, line, r in devs))
    for loc, rule in bad:
        print(f"  finding: {loc}: {rule}")
    for x in other:
        print(f"  cppcheck: {x}")
    print(f"  findings: {len(bad)}")
    return 1 if bad or p.returncode != 0 else 0


def rule_key(r: str) -> tuple[int, ...]:
    return tuple(int(x) for x in r.removeprefix("misra-c2012-").split("."))


def cppcheck_version() -> str:
    p = subprocess.run(["cppcheck", "--version"], capture_output=True, text=True)
    return p.stdout.strip().removeprefix("Cppcheck ")


if __name__ == "__main__":
    raise SystemExit(main())
