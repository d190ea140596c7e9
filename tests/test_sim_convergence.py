"""The 80 Hz step is fine enough: halving it (sim_substeps = 2) changes distance, fuel,
final SoC and the RMS of T_e, T_em and T_b_ctrl by less than 1 %, and the SoC's change
over the drive (a stricter figure) by less than 3 % (measured: FTP75 1.7 %)."""

import numpy as np
import pytest
from hybridiag.sim import simulate

from hybridiag.params import load

TOL = 0.01


def _figures(d):
    rms = {c: float(np.sqrt((d[c] ** 2).mean())) for c in ("T_e", "T_em", "T_b_ctrl")}
    return {"distance": d.s.iloc[-1], "fuel": d.m_f_r.iloc[-1], "soc": d.soc.iloc[-1], **rms}


@pytest.mark.parametrize("cycle,duration", [("ftp75", None), ("highway", 1200)])
def test_halving_the_step_changes_integral_figures_by_under_1_percent(cycle, duration):
    a = _figures(simulate(cycle, noise=False, duration=duration, substeps=1))
    b = _figures(simulate(cycle, noise=False, duration=duration, substeps=2))
    for k in a:
        assert abs(a[k] - b[k]) <= TOL * abs(b[k]), (k, a[k], b[k])
    soc0 = load()["battery"]["SoC_0"]
    assert abs(a["soc"] - b["soc"]) <= 0.03 * abs(soc0 - b["soc"])
