"""4.1.2's rule on the shipped offsets: E{s} = E{|r|} - nu < 0 on fault-free tuning drives.

A quantile of |r| above 0.5 can still lie below its mean; such a nu lets T climb on every
long fault-free drive (DS3 T4 at nu = 6.738 alarmed 5 675 s into 4 x FTP75). Every test
whose nu params.toml says came from tools/tune_cusum.py must exceed the mean |r| (over
the samples where its CUSUM updates, as the tuner counts them) of the fault-free tuning
drives of the first tuning seed its origin names, on both tuning cycles, which the tuner
saw: through the bus with the timing its origin names (tune_cusum --bus-timing), else
the plant's own samples.
"""

import re

import numpy as np
import pytest
from hybridiag.sim import simulate
from tool_modules import load_tool

from hybridiag import params
from hybridiag.runtime import Diagnoser
from hybridiag.systems import SYSTEMS

P = params.load()


TUNER = load_tool("tune_cusum")
RAW = params.load_raw()  # with origins
TUNED = [(s, t) for s in SYSTEMS for t, v in RAW["diagnosis"].get(s, {}).items()
         if isinstance(v, dict) and "tune_cusum" in str(v.get("origin", ""))]


def _bus(system: str, test: str) -> str | None:
    m = re.search(r"through the bus with (\w+) timing", RAW["diagnosis"][system][test]["origin"])
    return m.group(1) if m else None


def _seed(system: str, test: str) -> int:
    """The first fault-free tuning seed of the test's origin ("seeds 1000-1009")."""
    return int(re.search(r"seeds (\d+)", RAW["diagnosis"][system][test]["origin"]).group(1))


@pytest.fixture(scope="module", params=TUNER.CYCLES)
def means(request):
    """(cycle, {(system, test): mean |r|}) of one fault-free tuning drive."""
    holdoff_n = int(round(float(P["diagnosis"]["cusum_holdoff"]) / float(P["timing"]["Ts"])))
    out = {}
    for seed in sorted({_seed(s, t) for s, t in TUNED}):
        df = simulate(request.param, seed=seed, noise=True)
        for bus in sorted({_bus(s, t) for s, t in TUNED if _seed(s, t) == seed}, key=str):
            drive = TUNER.through_bus(df, seed, bus)  # as tune_cusum's _simulate: bus seed = seed
            mine = [(s, t) for s, t in TUNED if _seed(s, t) == seed and _bus(s, t) == bus]
            for s in sorted({s for s, _ in mine}):
                v = Diagnoser(s).run(drive)
                for t in [t for sy, t in mine if sy == s]:
                    r = np.abs(v[f"r_{s}_{t}"].to_numpy())[TUNER.cusum_active(v, s, t, holdoff_n)]
                    out[(s, t)] = float(np.mean(r[np.isfinite(r)])) if np.isfinite(r).any() else 0.0
    return request.param, out


def test_the_tuned_tests_are_found():
    assert {("ds1", "t1"), ("ds3", "t4"), ("ds3", "t6")} <= set(TUNED)


def test_every_tuned_nu_exceeds_the_mean_abs_residual(means):
    cycle, m_abs = means
    low = {f"{s} {t}": (P["diagnosis"][s][t]["nu"], round(m, 4)) for (s, t), m in m_abs.items()
           if not P["diagnosis"][s][t]["nu"] > m}
    assert not low, f"nu <= fault-free mean |r| (4.1.2) on {cycle}: {low}"


def test_the_rule_has_teeth(means):
    """The DS3 T4 offset shipped before the rule (6.738, a 0.6 quantile) is below the mean
    |r| of the fault-free FTP75 tuning drive: the test above would have caught it."""
    cycle, m_abs = means
    if cycle != "ftp75":
        pytest.skip("the old DS3 T4 offset was above the mean on the highway (E{|r|}/nu = 0.94)")
    assert m_abs[("ds3", "t4")] > 6.738
