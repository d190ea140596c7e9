"""cffi build of the host-side bulk parsers (hybridiag/_ext/), module ``hybridiag.formats._hdtext``.

Apart from the ECU core (hybridiag/_build_core.py, csrc/): this code reads log files
for replay and never runs on an ECU. setup.py names ``ffibuilder`` in ``cffi_modules``.
"""

from __future__ import annotations

import re
from pathlib import Path

from cffi import FFI

ROOT = Path(__file__).resolve().parents[2]
EXT = ROOT / "hybridiag" / "_ext"
HEADERS = ["hd_textlog.h", "hd_mf4.h", "hd_replay.h"]

# -O3: these loops over blocks of records and lines are what the compiler vectorises
# there (MF4 records to frames ~35 % faster than at -O2); no fast-math, so every
# double is the one -O2 computes
CFLAGS = ["-std=c99", "-O3", "-ffp-contract=off", "-fno-math-errno", "-Wall", "-Wextra"]


def _cdef(header: Path) -> str:
    """The declarations of a header, without its preprocessor lines."""
    return "\n".join(ln for ln in header.read_text().splitlines()
                     if not re.match(r"\s*#", ln))


ffibuilder = FFI()
ffibuilder.cdef("\n".join(_cdef(EXT / h) for h in HEADERS))
ffibuilder.set_source(
    "hybridiag.formats._hdtext",
    "\n".join(f'#include "{h}"' for h in HEADERS),
    sources=[str(p.relative_to(ROOT)) for p in sorted(EXT.glob("*.c"))],
    include_dirs=[str(EXT.relative_to(ROOT))],
    extra_compile_args=CFLAGS,
)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
