"""A system declared valid on synchronous samples only (ds4: `synchronous = true`) gets
one warning line when it is about to run on frames with real bus timing, and none
otherwise (docs/ch6.md "Through the bus with real timing")."""

import io
import subprocess
import sys

from hybridiag.nodes.options import warn_timing
from hybridiag.systems import spec


def test_only_ds4_is_declared_synchronous():
    assert spec("ds4").synchronous
    assert not any(spec(s).synchronous for s in ("ds1", "ds2", "ds3", "ds2i"))


def test_one_line_for_a_synchronous_system_on_real_timing():
    out = io.StringIO()
    assert warn_timing(["ds1", "ds4"], "real", out)
    lines = out.getvalue().splitlines()
    assert len(lines) == 1 and "ds4" in lines[0] and "--bus-timing real" in lines[0]
    for systems, mode in ((["ds4"], "burst"), (["ds4"], "none"), (["ds4"], None), (["ds1", "ds2i"], "real")):
        out = io.StringIO()
        assert not warn_timing(systems, mode, out) and out.getvalue() == ""


def test_campaign_warns(tmp_path):
    cmd = [sys.executable, "-m", "hybridiag", "campaign", "--systems", "ds4", "--cycle", "ftp75",
           "--faults", "none", "--duration", "2", "--jobs", "1", "--quiet", "--out", str(tmp_path / "c.csv")]
    real = subprocess.run(cmd + ["--bus-timing", "real"], capture_output=True, text=True, timeout=120)
    assert real.returncode == 0, real.stderr
    assert real.stderr.count("warning: ds4") == 1
    burst = subprocess.run(cmd + ["--bus-timing", "burst"], capture_output=True, text=True, timeout=120)
    assert burst.returncode == 0 and "warning" not in burst.stderr
