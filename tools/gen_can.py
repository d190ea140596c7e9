#!/usr/bin/env python3
"""Generate csrc/hd_can_default.c/.h (the CAN matrix as the C core's table) from the
packaged DBC, dbc/hybridiag.dbc, through hybridiag.can.matrix (the same description
the sampler fills at run time). Deterministic; a test regenerates it and fails on any
difference with the checked-in files.

An ECU team regenerates the table for its own DBC with --dbc (the inputs are the
messages sent by node HD_PLANT, their signals named as hybridiag.signals.DIAG_INPUTS;
docs/porting.md).

usage: python tools/gen_can.py [--dbc FILE] [--out DIR]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from hybridiag.can.codec import Codec  # noqa: E402
from hybridiag.can.matrix import c_source  # noqa: E402


def generate(out_dir: Path, dbc: Path | None = None) -> list[Path]:
    if dbc is None:
        head, src = c_source(Codec(ROOT / "dbc" / "hybridiag.dbc"), "dbc/hybridiag.dbc")
    else:
        head, src = c_source(Codec(dbc), dbc.name)
    paths = [out_dir / "hd_can_default.h", out_dir / "hd_can_default.c"]
    for p, text in zip(paths, (head, src)):
        p.write_text(text)
    return paths


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "csrc")
    ap.add_argument("--dbc", type=Path, default=None,
                    help="DBC file (default: the packaged dbc/hybridiag.dbc)")
    args = ap.parse_args(argv)
    for p in generate(args.out, args.dbc):
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
