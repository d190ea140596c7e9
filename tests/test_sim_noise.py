"""Sensors: seeded noise, bit-for-bit reproducible, with variance power / Ts (Table 4.2)."""

import numpy as np
import pytest
from hybridiag.sim import simulate
from hybridiag.sim.sensors import MEASURES

from hybridiag.params import load
from hybridiag.signals import SENSORS

P = load()


@pytest.fixture(scope="module")
def runs():
    return (simulate("ftp75", seed=7, duration=300), simulate("ftp75", seed=7, duration=300),
            simulate("ftp75", seed=8, duration=300))


def test_same_seed_same_run_bit_for_bit(runs):
    a, b, c = runs
    assert a.equals(b)
    assert not np.array_equal(a["I_b_sens"].to_numpy(), c["I_b_sens"].to_numpy())


def test_noise_std_matches_power_over_Ts(runs):
    a = runs[0]
    Ts = P["timing"]["Ts"]
    for s in SENSORS:
        noise = a[s] - a[MEASURES[s]]
        want = np.sqrt(P["sensors"]["noise_power"][s] / Ts)
        assert abs(noise.std() / want - 1) < 0.02, s
        assert abs(noise.mean()) < 4 * want / np.sqrt(len(noise)), s


def test_noise_off_gives_true_values():
    d = simulate("ftp75", noise=False, duration=60)
    for s in SENSORS:
        assert np.array_equal(d[s].to_numpy(), d[MEASURES[s]].to_numpy()), s


def test_output_columns_and_types():
    d = simulate("ftp75", duration=5)
    assert list(d.columns[:5]) == ["t", "v", "v_ref", "gear", "soc"]
    assert d["gear"].dtype == np.int64
    assert np.allclose(np.diff(d.t), P["timing"]["Ts"])
    for c in ("alpha", "soc_ctrl", "m_f_r", "T_req", "s", *SENSORS,
              "gear", "clutch_ped", "U_em_ctrl", "T_em_req", "T_e_req", "ice_ctrl", "T_b_ctrl"):
        assert c in d.columns, c
    assert np.isfinite(d.select_dtypes("number").to_numpy()).all()
