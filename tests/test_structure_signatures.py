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
TABLES = json.loads((DATA / "thesis_tables.json").read_text()).get("systems", {})
GEN = json.loads((DATA / "signatures.json").read_text())


def test_signatures_json_is_what_the_generator_writes(tmp_path):
    out = tmp_path / "signatures.json"
    subprocess.run([sys.executable, str(ROOT / "tools" / "gen_signatures.py"), "--out", str(out)],
                   check=True, capture_output=True)
    assert out.read_text() == (DATA / "signatures.json").read_text(), \
        "hybridiag/data/signatures.json is stale: run tools/gen_signatures.py"


def _thesis_table(system: str) -> tuple[list[str], dict[str, tuple[list[str], list[str]]]]:
    """Table 4.4/4.6/4.8 as transcribed: (sensors, test -> (faults, sensors)), from
    thesis_tables.json or, where the transcription lives in the system declarations,
    from there."""
    if "tests" in TABLES.get(system, {}):
        tab = TABLES[system]
        return tab["sensors"], {t: (v["faults"], v["sensors"]) for t, v in tab["tests"].items()}
    decl = _declarations()[system]
    return decl["sensors"], {t: (v["faults"], v["thesis"]["sensors"]) for t, v in decl["tests"].items()}


@pytest.mark.parametrize("system", ["ds1", "ds2", "ds3"])
def test_generated_signatures_are_the_thesis_tables(system):
    gen = GEN["systems"][system]
    sensors, tab = _thesis_table(system)
    assert gen["sensors"] and set(gen["sensors"]) == set(sensors)
    assert list(gen["tests"]) == list(tab)
    for t, (faults, t_sensors) in tab.items():
        assert set(gen["tests"][t]["faults"]) == set(faults), (system, t)
        assert set(gen["tests"][t]["sensors"]) == set(t_sensors), (system, t)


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


SYSTEMS_DIR = Path(str(DATA)) / "systems"


def _declarations() -> dict[str, dict]:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    return {p.stem: tomllib.loads(p.read_text()) for p in sorted(SYSTEMS_DIR.glob("*.toml"))}


@pytest.mark.parametrize("system", ["ds1", "ds2", "ds3"])
def test_system_declarations_have_the_derived_signatures(system):
    """The registry's declaration of each thesis system: its tests' faults are the derived
    ones; what a test needs is what its MSO reads, plus only the signals that start its
    integrators (soc_ctrl for SoC (2.9), m_f_r for the fuel (2.30)) and clutch_ped for
    the validity of a model that holds with the clutch engaged."""
    from hybridiag.structure import model
    from hybridiag.structure.thesis_tests import TESTS

    decl = _declarations()[system]
    m = model.build_system(system)
    gen = GEN["systems"][system]["tests"]
    assert list(decl["tests"]) == list(gen)
    for t, spec in decl["tests"].items():
        assert set(spec["faults"]) == set(gen[t]["faults"]), (system, t)
        eqs = TESTS[system][t][0]
        reads = {k for e in eqs for k in m.equations[m.index(e)].known}
        extra = {sig for sig, eq in (("soc_ctrl", "bat_soc_d"), ("m_f_r", "fuel_d")) if eq in eqs}
        if "clutch" in spec.get("flags", ()):
            extra.add("clutch_ped")
        assert set(spec["needs"]) == reads | extra, (system, t)
