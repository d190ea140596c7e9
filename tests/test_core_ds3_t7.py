"""DS3 Test 7 (beyond the thesis; docs/structure.md "DS3 Test 7"): Test 6's MSO with (2.8)
as residual equation, the driveline integrated from (5.10). The C residual in float equals
the double build of the same generator; on a noise-free drive it is ~0 without a fault,
moves under f_em_ka and is bit-for-bit the fault-free one under f_gb_w_sens (no speed
sensor in its MSO); with it DS3 isolates f_em_ka and f_gb_w_sens on short noisy drives."""

from __future__ import annotations

import numpy as np
import pytest
from hybridiag.sim import simulate

from hybridiag import params
from hybridiag.runtime import Diagnoser

P = params.load()
NU = float(P["diagnosis"]["ds3"]["t7"]["nu"])
ONSET = 300.0


@pytest.fixture(scope="module")
def clean():
    return {f: Diagnoser("ds3").run(simulate("ftp75", faults=[f"{f}@{ONSET}"] if f else [], seed=0,
                                             noise=False, duration=900.0))
            for f in (None, "f_em_ka", "f_gb_w_sens")}


def test_float_residual_equals_the_double_reference():
    df = simulate("ftp75", faults=[f"f_em_ka@{ONSET}"], seed=3, duration=900.0)
    f, d = Diagnoser("ds3").run(df), Diagnoser("ds3", precision="double").run(df)
    np.testing.assert_array_equal(f["valid_ds3_t7"], d["valid_ds3_t7"])
    v = d["valid_ds3_t7"].to_numpy(bool)
    assert v.mean() > 0.2
    err = np.abs(f["r_ds3_t7"] - d["r_ds3_t7"]).to_numpy()[v]
    assert float(err.max()) < 0.01 * NU + 1e-3 * float(np.abs(d["r_ds3_t7"]).max())


def test_noise_free_residual_is_the_model_error_only(clean):
    v = clean[None]
    r = v["r_ds3_t7"].to_numpy()[v["valid_ds3_t7"].to_numpy(bool)]
    assert r.size and float(np.abs(r).max()) < 0.1 * NU


def test_f_em_ka_moves_it_and_f_gb_w_sens_does_not(clean):
    after = clean[None]["t"].to_numpy() >= ONSET
    free = clean[None]["r_ds3_t7"].to_numpy()
    ka = clean["f_em_ka"]["r_ds3_t7"].to_numpy()
    assert float(np.abs(ka[after]).max()) > max(0.5 * NU, 10.0 * float(np.abs(free).max()))
    np.testing.assert_array_equal(clean["f_gb_w_sens"]["r_ds3_t7"].to_numpy(), free)


@pytest.mark.parametrize("fault", ["f_em_ka", "f_gb_w_sens"])
def test_ds3_isolates_the_pair_it_used_to_confuse(fault):
    df = simulate("ftp75", faults=[f"{fault}@{ONSET}"], seed=5, duration=1100.0)
    v = Diagnoser("ds3").run(df)
    assert v["dtc_ds3"].iloc[-1] == fault
    assert set(v["dtc_ds3"].iloc[: int(ONSET / P["timing"]["Ts"])]) == {""}
