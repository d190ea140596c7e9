"""Every system stepped in one call (hd_run_all, hd_run_all_columns) gives, bit for bit,
the records of each system's own hd_run, in both precisions; a calibration of its own
makes the replay step that system alone."""

import numpy as np
import pytest
from hybridiag.replay.columns import Fields

from hybridiag.runtime import Diagnoser
from hybridiag.signals import DIAG_INPUTS
from hybridiag.systems import SYSTEMS


def _inputs(d: Diagnoser, n: int) -> np.ndarray:
    from hybridiag.sim import simulate

    df = simulate("ftp75", seed=3, duration=n * 0.0125, faults=["f_em_R=-0.5@5"])
    cols = {c: df[c].to_numpy(dtype=np.float64, copy=True) for c in DIAG_INPUTS if c in df.columns}
    cols["U_em_sens"][100:130] = np.nan  # gaps: invalid tests on the way
    return d._pack(cols, len(df))


@pytest.mark.parametrize("precision", ["float", "double"])
def test_all_systems_in_one_call_equal_each_alone(precision):
    one = [Diagnoser(s, precision=precision) for s in SYSTEMS]
    inp = _inputs(one[0], 1500)
    ref = [d._run_packed(inp) for d in one]
    together = Diagnoser._run_all([Diagnoser(s, precision=precision) for s in SYSTEMS], inp)
    assert all(a.tobytes() == b.tobytes() for a, b in zip(ref, together))
    diags = [Diagnoser(s, precision=precision) for s in SYSTEMS]
    got = []
    for part in np.array_split(inp, 3):  # chunks carry the states on
        rows = Diagnoser._run_all_columns(diags, part)
        assert rows is not None
        got.append([Fields(d, columns=c).records() for d, c in zip(diags, rows)])
    for i, r in enumerate(ref):
        for f in r.dtype.names:  # field by field: concatenate drops a record's padding
            assert np.concatenate([g[i][f] for g in got]).tobytes() == r[f].tobytes(), (i, f)
    assert any(r["alarm"].any() for r in ref)  # the drive exercises the tests


def test_a_calibration_of_its_own_steps_alone():
    diags = [Diagnoser("ds1"), Diagnoser("ds2", calib={"cusum": {"t1": {"nu": 1.0, "J": 5.0}}})]
    inp = _inputs(diags[0], 200)
    assert Diagnoser._run_all_columns(diags, inp) is None
    ref = [Diagnoser("ds1")._run_packed(inp),
           Diagnoser("ds2", calib={"cusum": {"t1": {"nu": 1.0, "J": 5.0}}})._run_packed(inp)]
    got = Diagnoser._run_all(diags, inp)
    assert all(a.tobytes() == b.tobytes() for a, b in zip(ref, got))
