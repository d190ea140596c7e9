"""Bookkeeping closes: charge, and a whole-vehicle energy balance over every loss.

The plant records each loss power it has (sim/plant.py LEDGER); fuel and battery
energy in must equal the losses, the road work and the change of kinetic energy
(vehicle and every rotating inertia) within 1 % of the energy throughput.
"""

import numpy as np
import pytest
from hybridiag.sim import simulate

from hybridiag.params import load

P = load()
IN = ("fuel", "battery_chem")
NOT_OUT = IN + ("battery_chem_abs",)


@pytest.fixture(scope="module", params=["ftp75", "highway", "ftp75+f_em_R", "highway+f_b_sc"])
def run(request):
    cyc, _, fault = request.param.partition("+")
    faults = [f"{fault}@300"] if fault else []
    return simulate(cyc, faults=faults, seed=3, duration=None if not fault else 1500)


def test_charge_bookkeeping(run):
    d = run
    Ts, Q = P["timing"]["Ts"], P["battery"]["Q_b"]
    charge = float(np.sum(d.I_b.to_numpy()[:-1]) * Ts)  # integral of I_b dt (C)
    dsoc = float(d.soc.iloc[0] - d.soc.iloc[-1])
    assert charge == pytest.approx(Q * dsoc, rel=1e-9, abs=1e-6)
    assert np.sum(np.abs(d.I_b)) * Ts > 1e4  # the battery did work
    # the controller's estimate integrates the measured current the same way (A.3.3)
    est = float(np.sum(d.I_b_sens.to_numpy()[:-1]) * Ts)
    assert est == pytest.approx(Q * float(d.soc_ctrl.iloc[0] - d.soc_ctrl.iloc[-1]), rel=1e-9, abs=1e-6)


def test_energy_balance_closes_within_1_percent(run):
    L = run.attrs["energy"]
    e_in = sum(L[k] for k in IN)
    e_out = sum(v for k, v in L.items() if k not in NOT_OUT)
    throughput = L["fuel"] + L["battery_chem_abs"]
    assert abs(e_in - e_out) < 0.01 * throughput, (e_in, e_out)
    # every dissipation is a loss; only grade, kinetic change and the k_a != k_i term
    # of (3.8) (negative when generating) may be negative
    for k, v in L.items():
        if k not in ("battery_chem", "grade", "kinetic_change", "em_k"):
            assert v >= -1e-6, k
    assert L["fuel"] > 1e8 and L["engine_friction"] > 0 and L["rolling"] > 0 and L["drag"] > 0


def test_ledger_terms_match_the_published_signals(run):
    """The ledger is not a second model: recomputed from the table, its terms agree."""
    d, L = run, run.attrs["energy"]
    Ts, ch, env = P["timing"]["Ts"], P["chassis"], P["environment"]
    r_w = ch["r_w"]
    c_drag = 0.5 * env["rho_air"] * ch["C_d"] * ch["A_f"] * r_w ** 3
    w = d.w_w.to_numpy()
    assert np.sum(c_drag * w ** 3) * Ts == pytest.approx(L["drag"], rel=1e-9)
    m_v = ch["m_v0"] - d.m_f_r.to_numpy()
    grade = np.sum(m_v * env["g"] * r_w * np.sin(d.alpha.to_numpy()) * w) * Ts
    assert grade == pytest.approx(L["grade"], rel=1e-9, abs=1.0)
    q = P["engine"]["q_LHV"]
    assert L["fuel"] == pytest.approx(d.m_f_r.iloc[-1] * q, rel=1e-3)
    n = 32 if "f_b_sc" not in d.columns else np.where(d.f_b_sc < 0, 16, 32)
    U_oc = np.interp(d.soc, P["battery"]["U_oc_soc"], P["battery"]["U_oc"])
    assert np.sum(n * U_oc * d.I_b) * Ts == pytest.approx(L["battery_chem"], rel=1e-9, abs=1.0)
    assert np.sum(n * P["battery"]["R_b"] * d.I_b ** 2) * Ts == pytest.approx(L["battery_R"], rel=1e-9)
    em = P["em"]
    R = em["R_em"] * (np.where(d.f_em_R != 0, 1 + d.f_em_R, 1.0) if "f_em_R" in d.columns else 1.0)
    assert np.sum(R * d.I_em ** 2) * Ts == pytest.approx(L["em_copper"], rel=1e-9)


def test_a_broken_ledger_would_be_seen(run):
    """The 1 % test has teeth: dropping the smallest listed mechanical loss, or the
    engine friction, moves the balance by more than the error it leaves now."""
    L = dict(run.attrs["energy"])
    e_in = sum(L[k] for k in IN)
    err = abs(e_in - sum(v for k, v in L.items() if k not in NOT_OUT))
    assert err < 0.1 * L["engine_friction"]
    assert err < 0.5 * (L["gearbox_idle"] + L["gearbox_eta"])
