"""cffi build of the C core in csrc/ (API mode, out of line).

setup.py names this file in ``cffi_modules``, so ``pip install .`` compiles the
extension ``hybridiag._hdcore``. The public headers are cffi-friendly (fixed-width
types, plain constants); their declarations are fed to ``cdef`` with the
preprocessor lines stripped.
"""

from __future__ import annotations

import re
from pathlib import Path

from cffi import FFI

ROOT = Path(__file__).resolve().parent.parent
CSRC = ROOT / "csrc"

# Public headers, in dependency order, whose declarations Python sees.
PUBLIC_HEADERS = ["hd_version.h"]

# Deterministic floating point (DESIGN.md): no contraction, no fast-math.
CFLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-fno-math-errno", "-Wall", "-Wextra"]


def _cdef_text(header: Path) -> str:
    out = []
    for line in header.read_text().splitlines():
        if line.lstrip().startswith("#"):
            # keep plain integer constants, which cdef understands
            m = re.match(r"\s*#define\s+(HD_[A-Z0-9_]+)\s+\(?(-?\d+)[uU]?\)?\s*$", line)
            if m:
                out.append(f"#define {m.group(1)} {m.group(2)}")
            continue
        out.append(line)
    return "\n".join(out)


ffibuilder = FFI()
ffibuilder.cdef("\n".join(_cdef_text(CSRC / h) for h in PUBLIC_HEADERS))
ffibuilder.set_source(
    "hybridiag._hdcore",
    "\n".join(f'#include "{h}"' for h in PUBLIC_HEADERS),
    sources=[str(p.relative_to(ROOT)) for p in sorted(CSRC.glob("*.c"))],
    include_dirs=[str(CSRC.relative_to(ROOT))],
    extra_compile_args=CFLAGS,
    libraries=["m"],
)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
