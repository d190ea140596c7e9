"""The decision structures of DS1-DS3 come out of the structural model (tools/gen_signatures.py):
the checked-in hybridiag/data/signatures.json is what the generator writes, its signatures
are Tables 4.4/4.6/4.8 cell for cell, and they are the C core's tables."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DATA = resources.files("hybridiag") / "data"
TABLES = json.loads((DATA / "thesis_tables.json").read_text())["systems"]
GEN = json.loads((DATA / "signatures.json").read_text())


def test_signatures_json_is_what_the_generator_writes(tmp_path):
    out = tmp_path / "signatures.json"
    subprocess.run([sys.executable, str(ROOT / "tools" / "gen_signatures.py"), "--out", str(out)],
                   check=True, capture_output=True)
    assert out.read_text() == (DATA / "signatures.json").read_text(), \
        "hybridiag/data/signatures.json is stale: run tools/gen_signatures.py"


@pytest.mark.parametrize("system", ["ds1", "ds2", "ds3"])
def test_generated_signatures_are_the_thesis_tables(system):
    gen, tab = GEN["systems"][system], TABLES[system]
    assert gen["sensors"] and set(gen["sensors"]) == set(tab["sensors"])
    assert list(gen["tests"]) == list(tab["tests"])
    for t, spec in tab["tests"].items():
        assert set(gen["tests"][t]["faults"]) == set(spec["faults"]), (system, t)
        assert set(gen["tests"][t]["sensors"]) == set(spec["sensors"]), (system, t)


@pytest.mark.parametrize("system", ["ds1", "ds2", "ds3"])
def test_generated_signatures_are_the_c_core_tables(system):
    from hybridiag.runtime import Diagnoser

    sig = Diagnoser(system).signature
    gen = GEN["systems"][system]["tests"]
    assert list(sig.index) == list(gen)
    for t in gen:
        assert {f for f in sig.columns if sig.loc[t, f]} == set(gen[t]["faults"]), (system, t)


def test_a_set_that_is_no_mso_is_refused(monkeypatch):
    from hybridiag.errors import HybridiagError
    from hybridiag.structure import signatures, thesis_tests

    broken = {**thesis_tests.TESTS, "ds1": {**thesis_tests.TESTS["ds1"]}}
    eqs, res = broken["ds1"]["t2"]
    broken["ds1"]["t2"] = (tuple(e for e in eqs if e != "gb_u"), res)
    monkeypatch.setattr(signatures, "TESTS", broken)
    with pytest.raises(HybridiagError, match="no MSO"):
        signatures.system_signatures("ds1")
