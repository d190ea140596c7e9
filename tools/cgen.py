"""Shared pieces of the C generators (tools/gen_*.py): exact float literals and the
write-out of a set of generated files."""

from __future__ import annotations

from pathlib import Path


def c_real(x: float) -> str:
    """A C literal that reproduces the double exactly, cast to hd_real."""
    r = repr(float(x))
    if "e" not in r and "." not in r and "inf" not in r and "nan" not in r:
        r += ".0"
    return f"(hd_real){r}"


def write_files(files: dict[Path, str]) -> list[Path]:
    """Write each generated file (its folder created) and return the paths in order."""
    for f, text in files.items():
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)
    return list(files)
