"""hybridiag.structure against the Fault Diagnosis Toolbox (an independent implementation of
the same algorithms): the same MSO sets and the same causality sweep on every MSO."""

from __future__ import annotations

import pytest

pytest.importorskip("faultdiagnosistoolbox", reason="pip install 'hybridiag[design]'")

from hybridiag.structure import analysis, model, toolbox  # noqa: E402


@pytest.mark.parametrize("system,options", [("ds1", {}), ("ds2", {}), ("ds3", {}),
                                            ("ds2", {"T_gbl_speed": "w_mj"}),
                                            ("ds1", {"em_form": "literal"}),
                                            ("ds2", model.VARIANTS["thesis-ch5"])])
def test_same_msos_and_sweep_as_the_toolbox(system, options):
    m = model.build_system(system, **options)
    c = toolbox.compare(m, analysis.msos(m))
    assert c["same_msos"] and c["msos_ours"] == c["msos_toolbox"] > 0
    assert c["sweep_differ"] == 0 and c["sweep_cells"] > 0


def test_six_sensors():
    m = model.build(["w_gb_sens", "w_e_sens", "I_b_sens", "I_em_sens", "U_em_sens", "T_em_sens"])
    c = toolbox.compare(m, analysis.msos(m), sweep=False)
    assert c["same_msos"] and c["msos_ours"] == 119
