"""A system declared valid on synchronous samples only (`synchronous = true`) gets one
warning line when it is about to run on frames with real bus timing, and none otherwise.
No packaged system is declared so: DS1-DS3, ds2i and DS4 are tuned and judged through the
bus with real timing (docs/tuning.md, docs/ch6.md "Through the bus with real timing")."""

import dataclasses
import io
import subprocess
import sys

import hybridiag.systems as systems_mod
from hybridiag.nodes.options import warn_timing
from hybridiag.systems import SYSTEMS, load_file, spec


def test_no_packaged_system_is_declared_synchronous():
    assert not any(spec(s).synchronous for s in SYSTEMS)


def test_the_declaration_is_read(tmp_path):
    text = (systems_mod.default_dir() / "ds4.toml").read_text()
    p = tmp_path / "ds4.toml"
    p.write_text(text.replace('estimates = true\n', 'estimates = true\nsynchronous = true\n', 1))
    assert load_file(p).synchronous and not load_file(systems_mod.default_dir() / "ds4.toml").synchronous


def test_one_line_for_a_synchronous_system_on_real_timing(monkeypatch):
    real_spec = systems_mod.spec

    def spec_with_ds4_synchronous(name):
        s = real_spec(name)
        return dataclasses.replace(s, synchronous=True) if name == "ds4" else s

    monkeypatch.setattr(systems_mod, "spec", spec_with_ds4_synchronous)
    out = io.StringIO()
    assert warn_timing(["ds1", "ds4"], "real", out)
    lines = out.getvalue().splitlines()
    assert len(lines) == 1 and "ds4" in lines[0] and "--bus-timing real" in lines[0]
    for systems, mode in ((["ds4"], "burst"), (["ds4"], "none"), (["ds4"], None), (["ds1", "ds2i"], "real")):
        out = io.StringIO()
        assert not warn_timing(systems, mode, out) and out.getvalue() == ""


def test_campaign_of_ds4_on_real_timing_does_not_warn(tmp_path):
    cmd = [sys.executable, "-m", "hybridiag", "campaign", "--systems", "ds4", "--cycle", "ftp75",
           "--faults", "none", "--duration", "2", "--jobs", "1", "--quiet", "--out", str(tmp_path / "c.csv"),
           "--bus-timing", "real"]
    real = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert real.returncode == 0, real.stderr
    assert "warning" not in real.stderr
