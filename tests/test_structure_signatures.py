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
    return decl["sensors"], {t: (v["faults"], v["thesis"]["sensors"]) for t, v in decl["tests"].items()
                             if "thesis" in v}


@pytest.mark.parametrize("system", ["ds1", "ds2", "ds3", "ds2i"])
def test_generated_signatures_are_the_thesis_tables(system):
    from hybridiag.structure.thesis_tests import THESIS_TESTS

    gen = GEN["systems"][system]
    sensors, tab = _thesis_table(system)
    assert gen["sensors"] and set(gen["sensors"]) == set(sensors)
    assert [t for t in gen["tests"] if t in THESIS_TESTS[system]] == list(tab)
    for t, (faults, t_sensors) in tab.items():
        assert set(gen["tests"][t]["faults"]) == set(faults), (system, t)
        assert set(gen["tests"][t]["sensors"]) == set(t_sensors), (system, t)


@pytest.mark.parametrize("system", ["ds1", "ds2", "ds3", "ds2i"])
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


@pytest.mark.parametrize("system", ["ds1", "ds2", "ds3", "ds2i"])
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


def test_ds2i_is_ds2_with_every_generator_in_integral_causality():
    """The ICDS (5.4.1): DS2's MSOs and signatures; Tests 1-2 unchanged, Tests 3-4 on (5.11);
    all four generators integral (or algebraic), loop-free, uniquely solvable. DS2's own
    Tests 3-4 on (5.10) are mixed."""
    ds2, ds2i = GEN["systems"]["ds2"]["tests"], GEN["systems"]["ds2i"]["tests"]
    assert list(ds2i) == list(ds2)
    for t in ds2:
        assert ds2i[t]["equations"] == ds2[t]["equations"] and ds2i[t]["faults"] == ds2[t]["faults"]
        assert ds2i[t]["generator"]["icds"], t
    assert [ds2[t]["generator"]["causality"] for t in ("t3", "t4")] == ["mixed", "mixed"]
    assert [ds2i[t]["generator"]["residual"] for t in ("t3", "t4")] == ["s_w_gb_sens"] * 2


def test_ds3_t7_separates_f_em_ka_from_f_gb_w_sens():
    """DS3 Test 7 (beyond the thesis) is Test 6's MSO with (2.8) as residual equation: the
    model gives it f_em_ka and not f_gb_w_sens (no speed sensor), in integral causality
    without a loop; with it every fault of DS3 has its own signature."""
    t6, t7 = (GEN["systems"]["ds3"]["tests"][t] for t in ("t6", "t7"))
    assert t7["equations"] == t6["equations"] and t7["faults"] == t6["faults"]
    assert "f_em_ka" in t7["faults"] and "f_gb_w_sens" not in t7["faults"]
    assert t7["sensors"] == ["U_b_sens_b"]
    g = t7["generator"]
    assert (g["residual"], g["causality"], g["icds"], g["loops"]) == ("bat_U", "int", True, [])
    tests = GEN["systems"]["ds3"]["tests"]
    cols = {f: frozenset(t for t in tests if f in tests[t]["faults"])
            for f in GEN["systems"]["ds3"]["faults"]}
    assert len(set(cols.values())) == len(cols)
    without = {f: c - {"t7"} for f, c in cols.items()}
    assert without["f_em_ka"] - without["f_gb_w_sens"] == {"t6"}  # only T6 told them apart
