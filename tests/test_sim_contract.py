"""docs/model.md is the contract: the published samples obey its discrete equations.

Noise-free and fault-free, the consistency relation (4.6) with T_g (the residual of
DS2 T3/T4 and DS3 T3-T6 before its filter) is zero up to rounding on the plant's
output, because the plant integrates exactly that equation by forward Euler.
"""

import math

import numpy as np
import pytest
from hybridiag.sim import simulate

from hybridiag.params import load

P = load()
Ts = P["timing"]["Ts"]


@pytest.fixture(scope="module")
def drives():
    return [simulate("ftp75", noise=False), simulate("highway", noise=False, duration=1800)]


def _engine_torque(ice, w_e):
    e = P["engine"]
    S, B, N = e["S"], e["B"], e["N_cyl"]
    pf = e["k1"] * (e["k2"] + e["k3"] * S ** 2 * w_e ** 2) * e["Pi_bl"] * math.sqrt(e["k4"] / B)
    return (ice * 4 * e["eta_ei"] / (N * math.pi * S * B ** 2) - pf - e["p_me0g"]) * N * S * B ** 2 / 16


def test_consistency_relation_4_6_is_zero(drives):
    gb, ch, env, em = P["gearbox"], P["chassis"], P["environment"], P["em"]
    r_w, u_f = ch["r_w"], ch["u_f"]
    J_mj = em["J_em"] * em["u_em"] ** 2 + P["clutch"]["J_c"] + P["engine"]["J_e"]
    for d in drives:
        g = d.gear.to_numpy()
        locked = (d.clutch_ped.to_numpy() >= 0.1) & (d.w_e.to_numpy() == d.w_mj.to_numpy()) & (g > 0)
        ok = locked[:-1] & locked[1:] & (g[:-1] == g[1:]) & (d.v.to_numpy()[1:] > 0.05)
        k = np.flatnonzero(ok)
        assert len(k) > 0.5 * len(d)
        u_gb = np.asarray([0.0] + gb["ratios"])[g[k]]
        w_gb = d.w_gb.to_numpy()
        dw = (w_gb[k + 1] - w_gb[k]) / Ts
        m_v = ch["m_v0"] - d.m_f_r.to_numpy()[k]
        w_w = w_gb[k] / u_f
        T_d = 0.5 * env["rho_air"] * ch["C_d"] * ch["A_f"] * w_w ** 2 * r_w ** 3
        lim = m_v * env["g"] * ch["C_r"] * r_w
        T_r = np.clip(ch["k_roll_low"] * w_w, -lim, lim)
        T_g = m_v * env["g"] * r_w * np.sin(d.alpha.to_numpy()[k])
        T_b = d.T_b_ctrl.to_numpy()[k]
        T_e = _engine_torque(d.ice_ctrl.to_numpy()[k], d.w_e.to_numpy()[k])
        T_em = d.T_em.to_numpy()[k]
        T_gbl = gb["T_gbl0"] + gb["T_gbl1"] * d.w_e.to_numpy()[k]
        eta = np.where(T_e + em["u_em"] * T_em > T_gbl, gb["eta_pos"], gb["eta_neg"])
        J_tot = (gb["J_gb"] + J_mj) * u_gb ** 2
        a = (J_tot + m_v * r_w ** 2 / u_f ** 2) / em["u_em"]
        b = ((T_d + T_r + T_b + T_g) / (em["u_em"] * u_f) + u_gb * eta * (T_gbl - T_e) / em["u_em"]
             - u_gb * eta * T_em)
        r = a * dw + b
        scale = np.abs(b) + np.abs(u_gb * T_e) + 1.0
        assert np.max(np.abs(r) / scale) < 1e-9


def test_published_states_obey_their_difference_equations(drives):
    d = drives[0]
    e, bat, em = P["engine"], P["battery"], P["em"]
    assert np.allclose(d.T_e, _engine_torque(d.ice_ctrl, d.w_e), rtol=1e-12, atol=1e-8)
    soc = d.soc.to_numpy()
    assert np.allclose(soc[1:], soc[:-1] - Ts * d.I_b.to_numpy()[:-1] / bat["Q_b"], rtol=0, atol=1e-14)
    mdot = np.maximum(0, d.ice_ctrl * d.w_e / (4 * math.pi * e["q_LHV"])).to_numpy()
    m = d.m_f_r.to_numpy()
    assert np.allclose(m[1:], m[:-1] + Ts * mdot[:-1], rtol=1e-12, atol=1e-12)
    a_em = math.exp(-Ts / em["tau_em"])
    U = d.U_em_f.to_numpy()
    assert np.allclose(U[1:], a_em * U[:-1] + (1 - a_em) * d.U_em.to_numpy()[:-1], rtol=1e-12, atol=1e-9)
    assert np.allclose(d.w_gb, d.w_w * P["chassis"]["u_f"], rtol=1e-15)
    assert np.allclose(d.v, d.w_w * P["chassis"]["r_w"], rtol=1e-12)
    assert np.allclose(d.w_em, em["u_em"] * d.w_mj, rtol=1e-15)
    assert np.allclose(d.alpha, 0.0) and not np.allclose(drives[1].alpha, 0.0)
