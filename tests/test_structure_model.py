"""The structural model and its analysis (hybridiag.structure; thesis 4.1.1, 4.5, 5.1-5.4)."""

from __future__ import annotations

import pytest

from hybridiag.errors import InputError
from hybridiag.signals import FAULTS, SENSORS
from hybridiag.structure import analysis, model


def test_model_names_are_the_vocabulary():
    assert set(model.SENSOR_OF) == set(SENSORS)
    m = model.build(SENSORS)
    assert set(m.faults) <= set(FAULTS)
    for e in m.equations:
        assert e.ref, e.name  # every equation names its thesis source
        assert set(e.faults) <= set(m.faults)
        if e.diff:
            assert set(e.diff) == set(e.unknowns)
    names = [e.name for e in m.equations]
    assert len(names) == len(set(names))


def test_unknown_sensor_is_a_one_line_error():
    with pytest.raises(InputError, match="unknown sensor 'w_gb'"):
        model.build(["w_gb"])
    with pytest.raises(InputError, match="given twice"):
        model.build(["w_gb_sens", "w_gb_sens"])


# (system, variant options) -> (MSOs, size sum, MSOs with a residual equation of integral
# causality and no loop, MSOs with one that is ICDS-feasible: unique steps besides).
# The thesis: 65 (DS1 sensors), 79 / 2162 / 74 (DS2's five sensors); docs/structure.md
# says which modelling choices give ours and why they differ.
COUNTS = [
    ("ds1", {}, (60, 1699, 59, 46)),
    ("ds2", {}, (66, 1885, 61, 46)),
    ("ds3", {}, (14, 426, 12, 10)),
    ("ds2", {"T_gbl_speed": "w_mj"}, (74, 2156, 69, 54)),
    ("ds1", {"u_gb_unknown": False}, (47, 1213, 46, 46)),
    ("ds2", {"u_gb_unknown": False}, (50, 1303, 46, 46)),
    ("ds1", {"em_form": "literal"}, (50, 1328, 49, 32)),
    ("ds2", {"em_form": "literal"}, (71, 2059, 66, 37)),
    ("ds2", {"engine_speed": "w_mj"}, (74, 2156, 69, 54)),
    ("ds2", {"engine_speed": "w_mj", "T_gbl_speed": "w_mj"}, (53, 1417, 49, 39)),
    # the thesis's 79 MSOs and 74 with an integral, loop-free residual equation, but
    # not its 2162 nor DS1's 65 (50), and against Table 4.4 (DS1 T3 gets f_em,ka)
    ("ds2", {"em_form": "literal", "T_gbl_speed": "w_mj"}, (79, 2330, 74, 40)),
]


@pytest.mark.parametrize("system,options,expected", COUNTS)
def test_counts(system, options, expected):
    m = model.build_system(system, **options)
    ms = analysis.msos(m)
    sweeps = [analysis.sweep(m, s) for s in ms]
    no_loop = sum(any(g.integral_no_loop for g in sw) for sw in sweeps)
    feasible = sum(any(g.icds for g in sw) for sw in sweeps)
    assert (len(ms), sum(len(s) for s in ms), no_loop, feasible) == expected


@pytest.mark.parametrize("system", ["ds1", "ds2", "ds3"])
def test_every_mso_is_minimal_and_overdetermined_by_one(system):
    m = model.build_system(system)
    ms = analysis.msos(m)
    assert len(set(ms)) == len(ms)
    for s in ms:
        assert analysis.redundancy(m, s) == 1
        assert analysis.overdetermined(m, s) == s  # proper: all of it is overdetermined
        for e in s:  # minimal: nothing overdetermined is left without any one equation
            assert not analysis.overdetermined(m, s - {e})


def test_the_literal_em_form_puts_f_em_ka_into_ds1_test3():
    """A.3.4 as printed (I_em = T_em/k_a) makes DS1 T3's MSO depend on k_a, against Table 4.4."""
    lit = model.build_system("ds1", em_form="literal")
    sensors = {"I_b_sens", "I_em_sens", "w_gb_sens"}
    t3 = [s for s in analysis.msos(lit) if set(analysis.sensors_of(lit, s)) == sensors
          and "f_em_R" in analysis.faults_of(lit, s)]
    assert t3 and all("f_em_ka" in analysis.faults_of(lit, s) for s in t3)


def test_algebraic_loops_are_flagged_not_solved():
    """DS3 T4 with (5.10) as residual: I_em and U~_em from (4.10a)-(4.10b), a quadratic
    (4.11) with two roots, is reported as a loop; with (4.10b) as residual it is gone (5.2)."""
    m = model.build_system("ds3")
    from hybridiag.structure.thesis_tests import TESTS

    eqs = frozenset(m.index(e) for e in TESTS["ds3"]["t4"][0])
    g = analysis.generator(m, eqs, m.index("ch_dw"))
    assert [sorted(m.equations[i].name for i in b) for _, b in g.loops] == [["em_I", "em_P"]]
    assert not g.icds
    # (4.10b) as residual: no loop for I_em, U~_em; but T_em now comes from the torque
    # balance, T_mj from (2.44) needs eta_gb, which switches on T_mj: a loop the
    # simplified (5.3) has no eta_gb to show.
    g = analysis.generator(m, eqs, m.index("em_P"))
    assert [sorted(m.equations[i].name for i in b) for _, b in g.loops] == [["gb_T", "gb_eta"]]


def test_icds_residual_of_5_4_1():
    """DS2 T3/T4: (5.10) as residual equation differentiates w_w (mixed causality); (5.11)
    w_gb = w_gb,sens integrates w_w from (5.10) and is ICDS-feasible (5.4.1)."""
    from hybridiag.structure.thesis_tests import TESTS

    m = model.build_system("ds2")
    for t in ("t3", "t4"):
        eqs = frozenset(m.index(e) for e in TESTS["ds2"][t][0])
        assert analysis.generator(m, eqs, m.index("ch_dw")).causality == "mixed"
        g = analysis.generator(m, eqs, m.index("s_w_gb_sens"))
        assert g.causality == "int" and g.icds
        ok = [m.equations[x.residual].name for x in analysis.sweep(m, eqs) if x.icds]
        assert "s_w_gb_sens" in ok and "ch_w" in ok  # (5.11) and (5.12)


def test_isolability_of_all_msos():
    """Every fault of DS3's model is isolable from every other with all its MSOs (4.5.3)."""
    m = model.build_system("ds3")
    im = analysis.isolability(m, analysis.msos(m))
    n = len(m.faults)
    assert [[im[i][j] for j in range(n)] for i in range(n)] == [[i == j for j in range(n)] for i in range(n)]


def test_one_current_sensor_already_has_redundancy():
    """I_em,sens with U_em,ctrl gives the EM speed by (4.10a): the wheel dynamics (5.10)
    check it. The only MSO holds the whole driveline."""
    m = model.build(["I_em_sens"])
    ms = analysis.msos(m)
    assert len(ms) == 1 and {"em_I", "ch_dw", "ch_dw_d"} <= {m.equations[i].name for i in ms[0]}
