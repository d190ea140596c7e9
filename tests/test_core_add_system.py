"""The recipe "Adding a diagnosis system" (docs/core.md), carried out on a system that
exists only in the tests: its declaration (tests/fixtures/tiny.toml), its residual
generators (tests/fixtures/hd_tiny.c) and its nu/J in a params file; the C tables, ids
and calibration are generated, the core is compiled in a tmp dir and the system runs
through the Diagnoser, next to the package's systems, and gets its CAN frames."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from tool_modules import load_tool

from hybridiag import Diagnoser, systems
from hybridiag._build_core import build
from hybridiag._core import load_core_file
from hybridiag.can import dbcgen
from hybridiag.params import load as load_params
from hybridiag.runtime import core_systems

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = Path(__file__).resolve().parent / "fixtures"
NU, J = 1.0, 10.0


def _tool(name: str):
    return load_tool(name)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler")
    tmp = tmp_path_factory.mktemp("tiny")
    decl = tmp / "systems"
    shutil.copytree(systems.default_dir(), decl)           # the package's systems ...
    shutil.copy(FIXTURES / "tiny.toml", decl)               # ... and the new declaration
    csrc = tmp / "csrc"
    shutil.copytree(ROOT / "csrc", csrc, ignore=shutil.ignore_patterns("test"))
    shutil.copy(FIXTURES / "hd_tiny.c", csrc)               # its residual generators
    params = tmp / "params.toml"                            # its nu, J
    params.write_text((ROOT / "hybridiag" / "data" / "params.toml").read_text() + "\n[diagnosis.tiny]\n"
                      f't1 = {{ nu = {NU}, J = {J}, unit = "V", origin = "test" }}\n'
                      f't2 = {{ nu = {NU}, J = {J}, unit = "V", origin = "test" }}\n')
    _tool("gen_systems").generate(csrc, decl)
    _tool("gen_calib").generate(csrc, params, decl)
    core = load_core_file(build(csrc, tmp / "build", "_hdcore_tiny"))
    return {"core": core, "specs": systems.load_dir(decl), "csrc": csrc}


def _drive(n: int = 800, fault_on: str | None = None, at: int = 400) -> pd.DataFrame:
    """Battery signals that fit the model (A.3.3) exactly, a 20 V offset on one sensor from `at`."""
    p = load_params()["battery"]
    t = np.arange(n) * 0.0125
    soc = 0.6 - 0.05 * t / t[-1]
    I_b = 40.0 * np.sin(t)
    U_b = p["n_cells"] * np.interp(soc, p["U_oc_soc"], p["U_oc"]) - p["n_cells"] * p["R_b"] * I_b
    df = pd.DataFrame({"t": t, "gear": 0.0, "soc_ctrl": soc, "I_b_sens": I_b,
                       "U_b_sens_a": U_b, "U_b_sens_b": U_b})
    if fault_on:
        df.loc[at:, fault_on] += 20.0
    return df


def test_the_new_system_is_compiled_in(tiny):
    ffi, lib = tiny["core"]
    from hybridiag.systems import all_specs

    assert core_systems(lib) == {**{s.name: s.id for s in all_specs()}, "tiny": 6}
    d = Diagnoser("tiny", core=tiny["core"])
    assert d.tests == ["t1", "t2"]
    assert d.faults == ["f_b_sc", "f_b_U_sens_a", "f_b_U_sens_b"]
    assert d.signature.to_dict("index") == {
        "t1": {"f_b_sc": 0, "f_b_U_sens_a": 1, "f_b_U_sens_b": 1},
        "t2": {"f_b_sc": 1, "f_b_U_sens_a": 1, "f_b_U_sens_b": 0},
    }
    assert set(d.required) == {"gear", "I_b_sens", "U_b_sens_a", "U_b_sens_b"}
    cal = lib.hd_calib_default_ptr()
    assert (cal.cusum[6 - 1][0].nu, cal.cusum[6 - 1][0].J) == (NU, J)  # row id - 1
    with pytest.raises(Exception, match="needs input column"):
        d.run(_drive().drop(columns=["I_b_sens"]))


@pytest.mark.parametrize("fault,diag", [
    (None, ""),
    ("U_b_sens_a", "f_b_U_sens_a"),               # T1 and T2: a alone
    ("U_b_sens_b", "f_b_U_sens_a|f_b_U_sens_b"),  # T1 only: a or b
])
def test_the_new_system_diagnoses(tiny, fault, diag):
    out = Diagnoser("tiny", core=tiny["core"]).run(_drive(fault_on=fault))
    assert out["valid_tiny_t1"].all() and out["valid_tiny_t2"].all()
    before = out.iloc[:400]
    assert before["r_tiny_t1"].abs().max() < 1e-3 and before["r_tiny_t2"].abs().max() < 0.05
    assert not before["alarm_tiny_t1"].any() and not before["alarm_tiny_t2"].any()
    assert out["diag_tiny"].iloc[-1] == diag
    assert out["dtc_tiny"].iloc[-1] == (diag if "|" not in diag else "")
    if fault:
        assert abs(out["r_tiny_t1"].iloc[-1]) == pytest.approx(20.0, abs=0.01)


def test_the_other_systems_are_unchanged_by_it(tiny):
    df = _drive(fault_on="U_b_sens_b").assign(clutch_ped=1.0, gear=3.0, w_gb_sens=30.0, U_em_ctrl=100.0)
    mine, theirs = Diagnoser("ds3", core=tiny["core"]).run(df), Diagnoser("ds3").run(df)
    pd.testing.assert_frame_equal(mine, theirs)


def test_it_gets_its_can_frames(tiny):
    msgs = {m.name: m for m in dbcgen._diag_messages(tiny["specs"])}
    assert msgs["HD_TINY_A"].pgn == 0xFF50
    assert [s.name for s in msgs["HD_TINY_A"].signals][:3] == ["Tn_tiny_t1", "alarm_tiny_t1", "valid_tiny_t1"]
    assert {"HD_DS1_A", "HD_DS3_B"} <= set(msgs)
