"""The plant's bounded states: SoC in [0, 1] (2.8), and the controller's estimate with it.

f_pe = -0.5 (Table 4.1) halves the voltage the machine gets, so it brakes whatever the
EMS asks and charges the battery full; f_pe = +0.5 drives it, and empties a battery that
starts low. Both bounds are reached and held; before a bound is reached the charge
bookkeeping closes as on every other drive.
"""

import copy

import numpy as np
import pytest
from hybridiag.sim import simulate

from hybridiag.params import load

P = load()


@pytest.mark.parametrize("cycle,duration", [("ftp75", None), ("highway", 1600)])
def test_f_pe_charges_the_battery_full_and_no_further(cycle, duration):
    d = simulate(cycle, faults=["f_pe@400"], seed=3, duration=duration)
    soc, est = d.soc.to_numpy(), d.soc_ctrl.to_numpy()
    assert soc.max() == 1.0 and est.max() == 1.0  # the bound is reached ...
    assert soc.min() >= 0.0 and est.min() >= 0.0
    full = np.flatnonzero(soc == 1.0)
    assert (soc[full[0]:] > 0.9).all()  # ... and held, not a spike
    # the battery keeps taking the machine's current at the bound: that charge is not stored
    assert d.I_b.to_numpy()[full[0]:].mean() < -1.0
    # until then (2.8) integrates the current exactly
    k = full[0] - 1
    Ts, Q = P["timing"]["Ts"], P["battery"]["Q_b"]
    charge = float(np.sum(d.I_b.to_numpy()[:k]) * Ts)
    assert charge == pytest.approx(Q * float(soc[0] - soc[k]), rel=1e-9)


def test_an_empty_battery_stays_at_zero():
    p = copy.deepcopy(P)
    p["battery"]["SoC_0"] = 0.02
    d = simulate("ftp75", faults=["f_pe=0.5@10"], seed=3, duration=600, params=p)
    assert d.soc.min() == 0.0 and d.soc_ctrl.min() == 0.0
    assert d.soc.max() <= 0.0201 and np.isfinite(d.U_b).all()
