"""The truck follows its cycles, shifts by Table 3.1, and keeps SoC where the EMS wants it."""

import numpy as np
import pytest
from hybridiag.sim import simulate

from hybridiag.params import load

P = load()


@pytest.fixture(scope="module")
def ftp():
    return simulate("ftp75", seed=1)


@pytest.fixture(scope="module")
def highway():
    return simulate("highway", seed=1)


def _rms(d):
    return float(np.sqrt(((d.v - d.v_ref) ** 2).mean()))


def test_ftp75_followed(ftp):
    assert _rms(ftp) <= 0.5
    assert abs(ftp.s.iloc[-1] - 17_560) < 200  # the cycle's 17.77 km, minus the limiter's cut


def test_highway_followed_with_limiter(highway):
    assert _rms(highway) <= 0.3
    assert highway.v_ref.max() <= P["driver"]["v_limit"] + 1e-12
    assert highway.v.max() < P["driver"]["v_limit"] + 1.0


def _check_gears(d):
    up, down = P["driver"]["gear_up_speed"], P["driver"]["gear_down_speed"]
    eps, tol = P["driver"]["eps_takeoff"], 0.05
    g, v, vr = d.gear.to_numpy(), d.v.to_numpy(), d.v_ref.to_numpy()
    assert g.min() >= 0 and g.max() <= 12
    assert np.abs(np.diff(g)).max() <= 1
    for k in range(1, len(g)):
        a, b = g[k - 1], g[k]
        if b == a + 1:
            assert (vr[k] > eps) if a == 0 else (v[k] > up[a] - tol), (k, a, b)
        elif b == a - 1:
            if a == 1:
                assert vr[k] <= eps and v[k] < down[1] + tol, (k, a, b)
            else:
                assert v[k] < down[a - 1] + tol, (k, a, b)
        elif a >= 1:  # no change where the table asks for one
            assert a == 12 or v[k] <= up[a] + tol, (k, a)
            assert v[k] >= (down[a - 1] - tol if a > 1 else -tol), (k, a)


def test_gears_follow_table_3_1(ftp, highway):
    _check_gears(ftp)
    _check_gears(highway)
    assert set(np.unique(ftp.gear)) == set(range(13))


def test_clutch_pressed_for_delta_after_each_shift(ftp):
    nD = round(P["driver"]["clutch_press_time"] / P["timing"]["Ts"])
    g, ped = ftp.gear.to_numpy(), ftp.clutch_ped.to_numpy()
    changes = np.flatnonzero(np.diff(g)) + 1
    want = np.ones(len(g))
    for k in changes:
        want[k:k + nD] = 0.0
    assert np.array_equal(ped, want)


def test_soc_within_ems_limits(ftp, highway):
    e = P["ems"]
    for d in (ftp, highway):
        assert d.soc.max() <= e["SoC_UpperLimit"] + 0.005
        assert d.soc.min() >= e["SoC_ref"] - 0.07
        assert d.soc_ctrl.min() >= e["SoC_ref"] - 0.07


def test_ems_splits_as_the_m_code(ftp):
    d = ftp
    # the machine never asked beyond its limits; the brakes never pull; the engine never
    # asked for torque while braking
    assert d.T_em_req.max() <= P["ems"]["maxEMTorque"] + 1e-9
    assert d.T_em_req.min() >= -P["ems"]["maxEMBrakeTorque"] - 1e-9
    assert d.T_b_ctrl.min() >= 0
    assert (d.T_e_req >= -1e-9).all()
    assert d.T_b_ctrl.max() > 1000 and d.T_em.min() < -100 and d.T_em.max() > 100


def test_stops_and_starts_on_a_grade_without_rolling_back():
    import pandas as pd

    c = pd.DataFrame({"time_s": [0, 5, 60, 120, 180, 230], "speed_mps": [0, 0, 15, 15, 0, 0],
                      "grade": [0.05] * 6})
    d = simulate(c, seed=2)
    assert d.v.min() > -0.05 and d.v.iloc[-800:].abs().max() < 1e-9
    assert _rms(d) < 0.3


# A.2's m-code evaluated by hand for the values of params.toml (maxEMTorque 200 Nm,
# maxEMBrakeTorque 200 Nm, traction factor 0.7, SoC_ref 0.5, SoC_UpperLimit 0.75, u_em 1):
# (T_req, soc, gear, connected, Gr) -> (Tice, Tem, Tbrake)
M_CODE_CASES = [
    ((-100.0, 0.50, 5, True, 3.0), (0.0, -100.0, 0.0)),      # regeneration within the machine's limit
    ((-500.0, 0.50, 5, True, 3.0), (0.0, -200.0, -900.0)),   # the rest, (T_req + 200) Gr, to the brakes
    ((-500.0, 0.80, 5, True, 3.0), (0.0, 0.0, -1500.0)),     # battery full: brakes only, with Gr
    ((-100.0, 0.50, 0, False, 1.0), (0.0, 0.0, -100.0)),     # neutral: brakes only
    ((300.0, 0.50, 5, True, 3.0), (300.0, 0.0, 0.0)),        # SoC at the reference: engine alone
    ((100.0, 0.53, 5, True, 3.0), (0.0, 100.0, 0.0)),        # T_req < 0.7 x 200: machine alone
    ((300.0, 0.53, 5, True, 3.0), (160.0, 140.0, 0.0)),      # machine 0.7 x 200, engine the rest
    ((300.0, 0.51, 5, True, 3.0), (230.0, 70.0, 0.0)),       # ramp: 50 x 0.01 x 200 = 100, x 0.7
    ((300.0, 0.44, 5, True, 3.0), (370.0, -70.0, 0.0)),      # charging ramp: 50 x (-0.01) x 200
    ((300.0, 0.40, 5, True, 3.0), (440.0, -140.0, 0.0)),     # low SoC: charge with 0.7 x 200
    ((100.0, 0.53, 5, False, 3.0), (0.0, 100.0, 0.0)),       # disconnected: machine alone
    ((300.0, 0.53, 5, False, 3.0), (0.0, 200.0, 0.0)),       # disconnected, at the machine's limit
    ((300.0, 0.53, 0, False, 1.0), (0.0, 0.0, 0.0)),         # neutral, traction: nothing
]


@pytest.mark.parametrize("args,want", M_CODE_CASES)
def test_ems_is_the_m_code_case_by_case(args, want):
    from hybridiag.sim.ems import make_ems

    e = P["ems"]
    assert (e["maxEMTorque"], e["maxEMBrakeTorque"], e["traction_factor"], e["SoC_ref"],
            e["SoC_UpperLimit"], P["em"]["u_em"]) == (200, 200, 0.7, 0.5, 0.75, 1)
    got = make_ems(P)(*args)
    assert got == pytest.approx(want, abs=1e-9)
