#!/usr/bin/env python3
"""Generate csrc/hd_can_default.c/.h (the CAN matrix as the C core's table) from the
packaged DBC, dbc/hybridiag.dbc, through hybridiag.can.matrix (the same description
the sampler fills at run time). Deterministic; a test regenerates it and fails on any
difference with the checked-in files.

usage: python tools/gen_can.py [--out DIR]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from hybridiag.can.codec import Codec  # noqa: E402
from hybridiag.can.matrix import c_source  # noqa: E402


def generate(out_dir: Path) -> list[Path]:
    head, src = c_source(Codec(ROOT / "dbc" / "hybridiag.dbc"), "dbc/hybridiag.dbc")
    paths = [out_dir / "hd_can_default.h", out_dir / "hd_can_default.c"]
    for p, text in zip(paths, (head, src)):
        p.write_text(text)
    return paths


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "csrc")
    args = ap.parse_args(argv)
    for p in generate(args.out):
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
