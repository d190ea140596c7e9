"""Faults: parsing, and each fault changes exactly what its equation says (4.3)-(4.4)."""

import numpy as np
import pytest
from hybridiag.sim import Fault, parse_fault, simulate

from hybridiag.errors import InputError
from hybridiag.params import load
from hybridiag.signals import FAULTS, SENSORS

P = load()
T0, DUR = 40.0, 80.0  # onset in the first FTP75 hills, short runs
K0 = int(round(T0 / P["timing"]["Ts"]))


def test_parse_forms():
    assert parse_fault("f_em_R=-0.3@120.5") == Fault("f_em_R", -0.3, 120.5)
    assert parse_fault("f_em_R@120") == Fault("f_em_R", P["faults"]["size"]["f_em_R"], 120.0)
    assert parse_fault("f_gb_w_sens") == Fault("f_gb_w_sens", 20.0, P["faults"]["size"]["t_onset"])
    for name in FAULTS:
        assert parse_fault(name).name == name


@pytest.mark.parametrize("text,msg", [
    ("f_nope=1@3", "unknown fault 'f_nope'.*f_em_ka.*f_gb_w_sens"),
    ("f_em_R=big@3", "not a number"),
    ("f_em_R=-0.5@soon", "not a number"),
    ("f_em_R=-0.5@-1", "negative"),
    ("f_em_R=-1", r"outside \[-0.9, 1\]"),
    ("f_em_ka=-2", "outside"),
    ("f_b_sc=-0.99", "outside"),
    ("f_b_sc=0.2", "outside"),
    ("f_pe=inf", "finite"),
])
def test_bad_faults(text, msg):
    with pytest.raises(InputError, match=msg):
        parse_fault(text)


def test_bad_fault_lists():
    with pytest.raises(InputError, match="twice"):
        simulate("ftp75", faults=["f_pe", "f_pe@3"], duration=1)
    with pytest.raises(InputError, match="valid"):
        simulate("ftp75", faults=[Fault("f_x", 1, 0)], duration=1)


@pytest.fixture(scope="module")
def base():
    return simulate("ftp75", noise=False, duration=DUR)


def _run(name, size):
    return simulate("ftp75", faults=[Fault(name, size, T0)], noise=False, duration=DUR)


def _same_before_onset(base, d, name, size):
    cols = [c for c in base.columns]
    assert base[cols].iloc[:K0].equals(d[cols].iloc[:K0])
    assert (d[name].iloc[:K0] == 0).all() and (d[name].iloc[K0:] == size).all()


@pytest.mark.parametrize("name,signal,size", [
    ("f_em_U_sens", "U_em_sens", 20.0), ("f_b_U_sens_a", "U_b_sens_a", -7.5),
    ("f_b_U_sens_b", "U_b_sens_b", 20.0), ("f_gb_w_sens", "w_gb_sens", 20.0),
])
def test_sensor_fault_offsets_only_its_sensor(base, name, signal, size):
    d = _run(name, size)
    _same_before_onset(base, d, name, size)
    diff = d[signal] - base[signal]
    assert np.allclose(diff.iloc[:K0], 0.0, atol=0) and np.allclose(diff.iloc[K0:], size, rtol=0, atol=1e-9)
    for c in base.columns:
        if c != signal:
            assert np.array_equal(d[c].to_numpy(), base[c].to_numpy()), c


def _nominal_U_em_ctrl(d):
    em = P["em"]
    w = d.w_em_sens
    wg = np.maximum(w.abs(), em["w_em_min"])
    up = (em["P_em_max"] + em["k_a"] * em["k_i"] / em["R_em"] * w ** 2) * em["R_em"] / (em["k_i"] * wg)
    fade = (d.T_em_req < 0) & (w < em["w_regen_fade"])
    T = np.where(fade, d.T_em_req * np.clip(w, 0, None) / em["w_regen_fade"], d.T_em_req)
    U = T * em["R_em"] / em["k_a"] + em["k_i"] * w
    return np.clip(U, -up, up)


def test_f_pe_on_the_delivered_voltage(base):
    d = _run("f_pe", -0.5)
    _same_before_onset(base, d, "f_pe", -0.5)
    after = slice(K0, None)
    assert np.allclose(d.U_em.iloc[after], 0.5 * d.U_em_ctrl.iloc[after], rtol=1e-12, atol=1e-12)
    assert np.allclose(d.U_em.iloc[:K0], d.U_em_ctrl.iloc[:K0], rtol=0, atol=0)
    # U_em_ctrl still obeys the nominal law (A.2)-(A.3), only its inputs react
    assert np.allclose(d.U_em_ctrl, _nominal_U_em_ctrl(d), rtol=1e-12, atol=1e-9)
    assert not np.allclose(d.T_em.iloc[after], base.T_em.iloc[after], atol=1.0)


def test_f_em_R_and_f_em_ka_change_the_machine_equations(base):
    em = P["em"]
    for name, size in (("f_em_R", -0.5), ("f_em_ka", 0.3)):
        d = _run(name, size)
        _same_before_onset(base, d, name, size)
        R = em["R_em"] * np.where(d.t >= T0, 1 + size, 1.0) if name == "f_em_R" else em["R_em"]
        ka = em["k_a"] * np.where(d.t >= T0, 1 + size, 1.0) if name == "f_em_ka" else em["k_a"]
        I = (d.U_em_f - em["k_i"] * d.w_em) / R  # (2.25)
        assert np.allclose(d.I_em, I, rtol=1e-12, atol=1e-9), name
        assert np.allclose(d.T_em, ka * d.I_em, rtol=1e-12, atol=1e-9), name
        assert np.allclose(d.U_em_ctrl, _nominal_U_em_ctrl(d), rtol=1e-12, atol=1e-9), name
        assert not np.allclose(d.T_em.iloc[K0:], base.T_em.iloc[K0:], atol=1.0), name


def _U_oc(soc):
    return np.interp(soc, P["battery"]["U_oc_soc"], P["battery"]["U_oc"])


def test_f_b_sc_halves_the_cells(base):
    d = _run("f_b_sc", -0.5)
    _same_before_onset(base, d, "f_b_sc", -0.5)
    n = np.where(d.t >= T0, 16, 32)
    assert np.allclose(d.U_b, n * _U_oc(d.soc) - n * P["battery"]["R_b"] * d.I_b, rtol=1e-12, atol=1e-9)
    # the power electronics balance, I_b U_b = I_em U_em_f (A.3.4), wherever the 16 cells
    # can give that power (a shift transient of the machine can ask for more)
    nU, nR, P_el = n * _U_oc(d.soc), n * P["battery"]["R_b"], d.I_em * d.U_em_f
    ok = nU ** 2 - 4 * nR * P_el >= 0
    assert ok.mean() > 0.99
    assert np.allclose((d.I_b * d.U_b)[ok], P_el[ok], rtol=1e-9, atol=1e-6)
    assert (d.I_b[~ok] * d.U_b[~ok] < P_el[~ok]).all()
    assert d.U_b.iloc[K0:].max() < 140 < d.U_b.iloc[:K0].min()


def test_several_faults_at_once_and_late_onset():
    d = simulate("ftp75", faults=["f_em_U_sens=5@10", "f_b_sc=-0.25@20", "f_gb_w_sens=-3@1e6"],
                 noise=False, duration=30)
    assert (d.f_em_U_sens.iloc[-1], d.f_b_sc.iloc[-1], d.f_gb_w_sens.iloc[-1]) == (5, -0.25, 0)
    assert np.allclose(d.U_em_sens - d.U_em, np.where(d.t >= 10, 5.0, 0.0), atol=1e-9)
    assert np.allclose(d.U_b.iloc[-1], 24 * _U_oc(d.soc.iloc[-1]) - 24 * 0.003 * d.I_b.iloc[-1])
    assert np.array_equal(d.w_gb_sens.to_numpy(), d.w_gb.to_numpy())
    assert set(SENSORS) <= set(d.columns)
