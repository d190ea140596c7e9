#!/usr/bin/env python3
"""Generate hybridiag/data/signatures.json: the decision structures of DS1-DS3 derived
from the structural model (each test an MSO, its faults read off the model) and the
MSO counts of the modelling variants docs/structure.md discusses.

The output is deterministic; tests/test_structure_signatures.py regenerates it and fails
on any difference, and checks it against Tables 4.4/4.6/4.8 and the C core's tables.

usage: python tools/gen_signatures.py [--out FILE] [--check]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from hybridiag.structure.signatures import generate  # noqa: E402

OUT = ROOT / "hybridiag" / "data" / "signatures.json"


def render() -> str:
    return json.dumps(generate(), indent=1) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--check", action="store_true", help="fail if --out differs from what would be written")
    a = ap.parse_args(argv)
    text = render()
    if a.check:
        same = a.out.exists() and a.out.read_text() == text
        print(f"{a.out}: {'up to date' if same else 'DIFFERS (run tools/gen_signatures.py)'}")
        return 0 if same else 1
    a.out.write_text(text)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
