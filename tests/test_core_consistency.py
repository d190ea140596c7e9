"""The consistency oracle: the model in the ECU is the model in the plant.

1. Noise-free and fault-free, over all of FTP75 and the highway drive, every valid
   residual stays within BOUND = 0.01 nu of its test, nu of Tables 4.3/4.5/4.7. For the
   dynamic tests (4.7) the known re-initialisation transient is removed first: after
   (4.8) the filter carries r0 = alpha a (w_gb - w_gb,lp) at the first valid sample k0,
   which decays exactly as r0 (1 - alpha Ts)^(k - k0), and then passes the output lag
   a_r of hd_gen_dyn (restarted at r0); what is left is the filtered model mismatch,
   which must be ~0.
2. Noise-free with one fault at 400 s, the tests whose residuals move by more than
   MOVED = 0.1 nu (ten times the fault-free bound) are exactly the fault's column of
   Tables 4.4/4.6/4.8.

DS3 Test 4 keeps the smaller-|r| of two separately filtered roots of (4.11) (4.6.3). The
true root changes branch where 2 U~_em = k_i w_em; from then on each filter carries the
other branch's history, the weakness 4.6.3 itself names. The test is held to the bound
only while the true root (known to the plant) has stayed on one branch since (4.8),
and there one-sidedly (|r| <= |decay| + bound, as it keeps the smaller of the two).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hybridiag.sim import simulate as _simulate  # a broken simulator must fail here, not skip

import hybridiag
from hybridiag import params, systems

P = params.load()
SYSTEMS = ("ds1", "ds2", "ds3")
# The oracle judges the model, not the calibration: its bounds scale with the thesis's
# offsets (Tables 4.3/4.5/4.7), which stay put when params.toml's nu are retuned.
# A test beyond the thesis (DS3 Test 7) has no thesis offset: its scale is params.toml's nu.
NU = {s: {t.name: float(t.thesis["nu"]) if "nu" in t.thesis else float(P["diagnosis"][s][t.name]["nu"])
          for t in systems.spec(s).tests} for s in SYSTEMS}
TS = P["timing"]["Ts"]
Q = 1.0 - P["diagnosis"]["alpha_f"] * TS
A_R = float(np.exp(-TS / P["diagnosis"]["tau_r"])) if P["diagnosis"]["tau_r"] > 0 else 0.0
BOUND = 0.01  # x nu, fault-free
# DS3 Test 7 integrates the driveline from a start on T6's speed; what is left of that start
# error after its hold-off (e^-3 of the (4.8) lag's error) decays with the back-EMF only,
# minutes in top gear: up to 0.04 nu on FTP75, 0.07 nu on the highway. Its nu (q0.999 of
# the noisy fault-free |r|) is also far tighter than the thesis's offsets the other bounds scale with.
BOUND_OF = {("ds3", "t7"): 0.1}
MOVED = 0.1  # x nu, a fault moves a residual
ONSET = 400.0
FAULT_DURATION = 700.0  # s of FTP75: 300 s of the fault, the EM is used in both directions
DYNAMIC = {("ds2", "t3"), ("ds2", "t4"), ("ds3", "t3"), ("ds3", "t4"), ("ds3", "t5"), ("ds3", "t6")}


def deviation(df: pd.DataFrame, out: pd.DataFrame, s: str, t: str) -> tuple[np.ndarray, np.ndarray]:
    """(|deviation from the ideal residual|, samples where it is judged)."""
    v = out[f"valid_{s}_{t}"].to_numpy()
    r = out[f"r_{s}_{t}"].to_numpy()
    if (s, t) not in DYNAMIC:
        return np.abs(r), v
    start = v & ~np.r_[False, v[:-1]]
    seg = np.cumsum(start)
    k = np.arange(len(r))
    k0 = np.zeros(seg.max() + 1, dtype=int)
    k0[seg[start]] = k[start]
    n = k - k0[seg]
    # r0 Q^n through the lag rf[n] = A_R rf[n-1] + (1 - A_R) r0 Q^n, rf[0] = r0
    decay = r[k0[seg]] * (A_R**n + (1.0 - A_R) * Q * (Q**n - A_R**n) / (Q - A_R))
    if (s, t) != ("ds3", "t4"):
        return np.abs(r - decay), v
    # DS3 T4: judge only while the true root stayed on its branch since (4.8)
    k_i = P["em"]["k_i"]
    branch = np.sign(2.0 * df["U_em_f"].to_numpy() - k_i * df["w_em"].to_numpy())
    switched = np.r_[0, np.cumsum(branch[1:] != branch[:-1])]
    stable = v & (switched == switched[k0[seg]])
    return np.maximum(np.abs(r) - np.abs(decay), 0.0), stable


@pytest.fixture(scope="module")
def fault_free():
    return {c: _simulate(c, noise=False) for c in ("ftp75", "highway")}


@pytest.mark.parametrize("cycle", ["ftp75", "highway"])
@pytest.mark.parametrize("system", SYSTEMS)
def test_fault_free_residuals_stay_near_zero(fault_free, cycle, system):
    df = fault_free[cycle]
    d = hybridiag.Diagnoser(system)
    out = d.run(df)
    for t in d.tests:
        nu = NU[system][t]
        dev, judged = deviation(df, out, system, t)
        assert judged.mean() > 0.3, (system, t, "the test is hardly ever judged")
        worst = float(dev[judged].max())
        bound = BOUND_OF.get((system, t), BOUND) * nu
        assert worst <= bound, f"{cycle} {system} {t}: |dev| {worst:.4g} > {bound:.4g}"
        assert not out[f"alarm_{system}_{t}"].any(), (cycle, system, t)
    assert (out[f"diag_{system}"] == "").all() and (out[f"dtc_{system}"] == "").all()


FAULT_LIST = sorted({f for s in SYSTEMS for f in hybridiag.Diagnoser(s).faults},
                    key=list(hybridiag.signals.FAULTS).index)


@pytest.fixture(scope="module")
def single_faults():
    return {f: _simulate("ftp75", faults=[f"{f}@{ONSET}"], noise=False, duration=FAULT_DURATION)
            for f in FAULT_LIST}


def empirical_signature(single_faults, system: str) -> pd.DataFrame:
    """Largest deviation after the onset, in units of nu, tests x faults."""
    d = hybridiag.Diagnoser(system)
    m = pd.DataFrame(0.0, index=d.tests, columns=d.faults)
    for f in d.faults:
        df = single_faults[f]
        out = hybridiag.Diagnoser(system).run(df)
        after = df["t"].to_numpy() >= ONSET
        for t in d.tests:
            dev, judged = deviation(df, out, system, t)
            sel = judged & after
            m.loc[t, f] = float(dev[sel].max()) / NU[system][t] if sel.any() else 0.0
    return m


@pytest.mark.parametrize("system", SYSTEMS)
def test_empirical_fault_signature_equals_decision_structure(single_faults, system):
    m = empirical_signature(single_faults, system)
    moved = (m > MOVED).astype(int)
    expected = hybridiag.Diagnoser(system).signature
    bad = [(t, f, round(m.loc[t, f], 4)) for t in m.index for f in m.columns
           if moved.loc[t, f] != expected.loc[t, f]]
    assert not bad, f"{system}: (test, fault, max|dev|/nu) off the decision structure: {bad}"


def test_float_and_double_give_the_same_verdicts_on_a_noisy_faulty_drive():
    df = _simulate("ftp75", faults=[f"f_b_sc@{ONSET}"], seed=1, duration=900.0)
    for s in SYSTEMS:
        f = hybridiag.Diagnoser(s).run(df)
        d = hybridiag.Diagnoser(s, precision="double").run(df)
        for t in hybridiag.Diagnoser(s).tests:
            np.testing.assert_array_equal(f[f"valid_{s}_{t}"], d[f"valid_{s}_{t}"])
            nu = NU[s][t]
            err = np.abs(f[f"r_{s}_{t}"] - d[f"r_{s}_{t}"]) / (nu + np.abs(d[f"r_{s}_{t}"]))
            assert float(err.max()) < 1e-3, (s, t, float(err.max()))
            near = np.abs(d[f"Tn_{s}_{t}"] - 1.0) < 1e-3
            same = f[f"alarm_{s}_{t}"] == d[f"alarm_{s}_{t}"]
            assert (same | near).all(), (s, t)
        assert (f[f"dtc_{s}"] == d[f"dtc_{s}"]).mean() > 0.999, s
        assert f[f"dtc_{s}"].iloc[-1] == d[f"dtc_{s}"].iloc[-1] == "f_b_sc", s
