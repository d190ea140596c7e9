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
    ("ds2", {"clutch_direct": True}, (66, 1843, 61, 46)),
    ("ds2", {"fuel_ode": False}, (66, 1833, 61, 46)),
    # the same with the lists' forms (one equation each for the filter, w_e = w_mj and the
    # fuel integral): 5.4.1's 79 / 2162 / 74 exactly; DS1 50, not 65
    ("ds1", model.VARIANTS["thesis-ch5"], (50, 1226, 49, 32)),
    ("ds2", model.VARIANTS["thesis-ch5"], (79, 2162, 74, 40)),
    ("ds3", model.VARIANTS["thesis-ch5"], (14, 394, 12, 6)),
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


def _ch5_tests(m):
    """DS2 Tests 3 and 4 in the thesis-ch5 variant: (4.6) with A.3.4's T_em in Test 3,
    (B.1)'s T_em = I_em k_a and (4.9) in Test 4 (which then needs w_e = w_mj for T_gb,l)."""
    from hybridiag.structure.thesis_tests import _BATTERY, _DRIVELINE

    drv = [e for e in _DRIVELINE if e != "fuel_d"]
    t3 = [*drv, "s_w_e_sens", "em_T", "em_filt", "pe", "mj_wem", "gb_w"]
    t4 = [*drv, "cl_w", "s_w_e_sens", "em_I", "em_P", "em_filt", "s_U_em_sens", *_BATTERY, "s_I_b_sens"]
    return [frozenset(m.index(e) for e in t) for t in (t3, t4)]


def test_thesis_ch5_variant_gives_5_4_1():
    """79 MSOs, 2162 candidate residual generators, 74 with an integral, loop-free residual
    equation and five without; MSOs 15-79 hold (5.10), 14 do not; DS2 T3 and T4 (28 and 33
    equations: 'two of approximately 30') have exactly (5.11) and (5.12) as ICDS residual
    equations, with Table 4.6's faults."""
    m = model.build_system("ds2", **model.VARIANTS["thesis-ch5"])
    ms = analysis.msos(m)
    sweeps = [analysis.sweep(m, s) for s in ms]
    assert (len(ms), sum(map(len, ms))) == (79, 2162)
    assert sum(any(g.integral_no_loop for g in sw) for sw in sweeps) == 74
    # in our order (size, then equation index) as in Fig 5.1: "MSOs 15-79 include (5.10)"
    assert [m.index("ch_dw") in s for s in ms] == [False] * 14 + [True] * 65
    t3, t4 = _ch5_tests(m)
    assert t3 in ms and t4 in ms and (len(t3), len(t4)) == (28, 33)
    assert analysis.faults_of(m, t3) == ("f_em_ka", "f_em_R", "f_pe")
    assert analysis.faults_of(m, t4) == ("f_em_ka", "f_b_sc", "f_em_U_sens")
    for t in (t3, t4):
        ok = sorted(m.equations[g.residual].name for g in analysis.sweep(m, t) if g.integral_no_loop)
        assert ok == ["ch_w", "s_w_gb_sens"]


@pytest.mark.parametrize("system,broken", [("ds1", ["t3"]), ("ds2", ["t2"]), ("ds3", ["t2"])])
def test_thesis_ch5_variant_breaks_the_tables_where_i_em_meets_i_b(system, broken):
    """A.3.4 computes I_em = T_em/k_a: every set that relates the current sensor (or the
    battery) to the EM speed then holds f_em_ka, against Tables 4.4 T3, 4.6 T2, 4.8 T2."""
    import json
    from importlib import resources

    gen = json.loads((resources.files("hybridiag") / "data" / "signatures.json").read_text())
    m = model.build_system(system, **model.VARIANTS["thesis-ch5"])
    sig = {(frozenset(analysis.sensors_of(m, s)), frozenset(analysis.faults_of(m, s)))
           for s in analysis.msos(m)}
    from hybridiag.structure.thesis_tests import THESIS_TESTS

    off = [t for t in THESIS_TESTS[system]
           if (frozenset(gen["systems"][system]["tests"][t]["sensors"]),
               frozenset(gen["systems"][system]["tests"][t]["faults"])) not in sig]
    assert off == broken
    for t in broken:
        sens = frozenset(gen["systems"][system]["tests"][t]["sensors"])
        want = set(gen["systems"][system]["tests"][t]["faults"])
        assert any(se == sens and set(f) == want | {"f_em_ka"} for se, f in sig)


def test_ds1_count_moves_only_with_the_em_form_and_u_gb():
    """The speed the maps read, the filter, the clutch and the fuel integral leave DS1's 60
    (no engine-speed sensor: w_e, w_c and w_mj are one chain)."""
    import itertools

    for tgl, eng, filt, cl, fuel in itertools.product(("w_e", "w_mj"), ("w_e", "w_mj"), (True, False),
                                                      (False, True), (True, False)):
        m = model.build_system("ds1", T_gbl_speed=tgl, engine_speed=eng, filter_ode=filt,
                               clutch_direct=cl, fuel_ode=fuel)
        assert len(analysis.msos(m)) == 60


def test_thesis_ch5_variant_cannot_isolate_f_em_r_from_f_em_ka():
    """With A.3.4's I_em = T_em/k_a every MSO that reacts to f_em_R also reacts to f_em_ka:
    not even all MSOs together isolate them, against 4.5/4.8's 'full fault isolability is
    achieved using the three sensor configurations'. The default isolates every fault."""
    for system in ("ds1", "ds2", "ds3"):
        for variant, want in (("default", True), ("thesis-ch5", False)):
            m = model.build_system(system, **model.VARIANTS[variant])
            im = analysis.isolability(m, analysis.msos(m))
            i, j = m.faults.index("f_em_R"), m.faults.index("f_em_ka")
            assert im[i][j] is not want
            assert all(not im[a][b] for a in range(len(m.faults)) for b in range(len(m.faults))
                       if a != b) is want
