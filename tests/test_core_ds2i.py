"""ds2i, the integral-causality system (ICDS, 5.3-5.4): Tests 3-4 integrate the wheel speed
from (5.10) and compare it with w_gb,sens (5.11). On a noise-free drive the model agrees
with the plant: the residual of a valid stretch never grows beyond its re-initialisation
error (5.14); each fault moves the residual of the test whose MSO holds it."""

from __future__ import annotations

import numpy as np
import pytest
from hybridiag.sim import simulate

from hybridiag.runtime import Diagnoser


def _run(fault=None):
    df = simulate("ftp75", faults=[fault] if fault else [], seed=0, noise=False, duration=700)
    return Diagnoser("ds2i").run(df)


def _stretches(valid: np.ndarray):
    idx = np.flatnonzero(np.diff(np.r_[0, valid.astype(np.int8), 0]))
    return list(zip(idx[::2], idx[1::2]))


def test_no_drift_without_a_fault():
    v = _run()
    for t in ("t3", "t4"):
        r = v[f"r_ds2i_{t}"].to_numpy()
        segs = _stretches(v[f"valid_ds2i_{t}"].to_numpy(bool))
        assert len(segs) > 10
        for a, b in segs:
            # (5.14) starts from the lagged sensor: an error of tau_w times the acceleration,
            # which the integration of (5.10) then carries without adding to it
            assert np.abs(r[a:b]).max() <= abs(r[a]) + 0.02, (t, a)
        assert np.abs(r[np.isfinite(r)]).max() < 1.0  # rad/s


@pytest.mark.parametrize("fault,moved,kept", [("f_em_R=-0.5@300", "t3", "t4"),
                                              ("f_b_sc=-0.5@300", "t4", "t3")])
def test_a_fault_moves_the_test_whose_mso_holds_it(fault, moved, kept):
    free, v = _run(), _run(fault)
    after = v.t.to_numpy() > 300

    def peak(x, t):
        r = x[f"r_ds2i_{t}"].to_numpy()[after]
        return np.nanmax(np.abs(r))

    assert peak(v, moved) > 2.5 * peak(free, moved)
    # the fault must not raise the other test: the drive itself changes a little with the
    # fault (other valid stretches above v_min, other re-initialisation errors (5.14)),
    # so its peak may move down, never up by more than noise-free rounding
    assert peak(v, kept) <= peak(free, kept) + 0.02
