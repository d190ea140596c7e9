"""Noise-free, fault-free: what the CAN quantisation does to every residual.

The controls carry no noise, so the diagnosis must stay consistent on the quantised
values (DESIGN.md, verification step 1, over the bus): 99.9 % of the samples of every
residual move by less than 5 % of its CUSUM offset nu and none by nu or more (a single
sample can sit on a branch of the model, e.g. the gearbox efficiency switching with the
sign of the torque, that any perturbation flips), validity is unchanged and nothing
alarms.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hybridiag.can.codec import Codec
from hybridiag.can.sampler import Sampler
from hybridiag.params import load


@pytest.fixture(scope="module")
def pair():
    from hybridiag.sim import simulate

    df = simulate("ftp75", noise=False, duration=600)
    s = Sampler()
    f = Codec.default().encode(df)
    smp = pd.concat([s.feed(f), s.flush()], ignore_index=True)
    return df, smp


@pytest.mark.parametrize("system", ["ds1", "ds2", "ds3"])
def test_quantisation_keeps_the_noise_free_consistency(pair, system):
    from hybridiag import Diagnoser

    df, smp = pair
    assert (smp["t"].to_numpy() == df["t"].to_numpy()).all()
    a = Diagnoser(system).run(df)
    b = Diagnoser(system).run(smp)
    nu = load()["diagnosis"][system]
    for t in Diagnoser(system).tests:
        va, vb = a[f"valid_{system}_{t}"], b[f"valid_{system}_{t}"]
        assert (va == vb).all(), t
        assert va.any(), f"{t} never valid: the check would prove nothing"
        dr = np.abs(a[f"r_{system}_{t}"] - b[f"r_{system}_{t}"])[va]
        assert np.percentile(dr, 99.9) < 0.05 * nu[t]["nu"], (t, np.percentile(dr, 99.9))
        assert dr.max() < nu[t]["nu"], (t, dr.max())
        assert not b[f"alarm_{system}_{t}"].any()
