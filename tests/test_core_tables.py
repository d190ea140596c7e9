"""The decision structures transcribed in csrc/test/test_isolation.c (which the pure-C
isolation test runs against) equal hybridiag/data/thesis_tables.json."""

from __future__ import annotations

import json
import re
from importlib import resources
from pathlib import Path

import pytest

from hybridiag.signals import FAULTS

ROOT = Path(__file__).resolve().parent.parent
TABLES = json.loads((resources.files("hybridiag") / "data" / "thesis_tables.json").read_text())
C_TEST = (ROOT / "csrc" / "test" / "test_isolation.c").read_text()


def _c_table(name: str) -> list[list[int]]:
    m = re.search(rf"static const int {name}\[\d+\]\[HD_N_FAULTS\] = \{{(.*?)\n\}};", C_TEST, re.S)
    assert m, f"{name} not found in test_isolation.c"
    return [[int(x) for x in row.split(",")] for row in re.findall(r"\{([\d,\s]+)\}", m.group(1))]


@pytest.mark.parametrize("system,table", [("ds1", "TABLE_4_4"), ("ds2", "TABLE_4_6"), ("ds3", "TABLE_4_8")])
def test_c_transcription_equals_json(system, table):
    tests = TABLES["systems"][system]["tests"]
    expected = [[int(f in tests[t]["faults"]) for f in FAULTS] for t in tests]
    assert _c_table(table) == expected
