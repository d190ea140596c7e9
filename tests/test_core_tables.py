"""The decision structures transcribed in csrc/test/test_isolation.c (which the pure-C
isolation test runs against the generated tables) equal the systems' declarations,
hybridiag/data/systems/<name>.toml: two transcriptions of Tables 4.4/4.6/4.8."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from hybridiag import systems
from hybridiag.signals import FAULTS

ROOT = Path(__file__).resolve().parent.parent
C_TEST = (ROOT / "csrc" / "test" / "test_isolation.c").read_text()


def _c_table(name: str) -> list[list[int]]:
    m = re.search(rf"static const int {name}\[\d+\]\[HD_N_FAULTS\] = \{{(.*?)\n\}};", C_TEST, re.S)
    assert m, f"{name} not found in test_isolation.c"
    return [[int(x) for x in row.split(",")] for row in re.findall(r"\{([\d,\s]+)\}", m.group(1))]


@pytest.mark.parametrize("system,table", [("ds1", "TABLE_4_4"), ("ds2", "TABLE_4_6"), ("ds3", "TABLE_4_8")])
def test_c_transcription_equals_json(system, table):
    expected = [[int(f in t.faults) for f in FAULTS] for t in systems.spec(system).tests]
    assert _c_table(table) == expected
