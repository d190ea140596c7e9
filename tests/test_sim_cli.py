"""``hybridiag sim``: outputs by suffix, and one-line errors for every bad input."""

import os
import subprocess
import sys

import pandas as pd
import pytest


def sim(*args):
    return subprocess.run([sys.executable, "-m", "hybridiag", "sim", *args],
                          capture_output=True, text=True, timeout=120)


def _one_line_error(r, *words):
    assert r.returncode != 0
    assert "Traceback" not in r.stderr
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1, r.stderr
    for w in words:
        assert w in lines[0], lines[0]


def test_table_outputs_and_plot(tmp_path):
    out, fig = tmp_path / "d.parquet", tmp_path / "d.png"
    r = sim("--cycle", "ftp75", "--duration", "30", "--fault", "f_pe=-0.2@10", "--seed", "3",
            "--out", str(out), "--plot", str(fig))
    assert r.returncode == 0, r.stderr
    d = pd.read_parquet(out)
    assert len(d) == 30 * 80 + 1 and d.f_pe.iloc[-1] == -0.2 and d.gear.dtype == "int64"
    assert fig.stat().st_size > 10_000
    r = sim("--cycle", "ftp75", "--duration", "5", "--no-noise", "--out", str(tmp_path / "d.csv"))
    assert r.returncode == 0, r.stderr
    c = pd.read_csv(tmp_path / "d.csv")
    assert (c.w_e_sens == c.w_e).all()


def test_can_log_output(tmp_path):
    from hybridiag.formats.registry import read_all

    out = tmp_path / "d.log"
    r = sim("--cycle", "ftp75", "--duration", "2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    frames = read_all(out)
    # real timing (the default): a sender's last cycle may start up to a period after the
    # last sample, and its frames leave up to the jitter and the queue later
    assert frames.size > 2 * 80 * 9 and frames["t"].max() < 2.0 + 0.0125 + 0.003 + 9 * 0.00026 + 1e-9
    burst = tmp_path / "b.log"
    r = sim("--cycle", "ftp75", "--duration", "2", "--bus-timing", "burst", "--out", str(burst))
    assert r.returncode == 0, r.stderr
    assert read_all(burst)["t"].max() < 2.0 + 0.0125


@pytest.mark.parametrize("args,words", [
    (["--fault", "f_bogus=1@2"], ["unknown fault 'f_bogus'", "f_em_ka"]),
    (["--fault", "f_em_R=x"], ["not a number"]),
    (["--duration", "0"], ["duration"]),
    (["--duration", "-5"], ["duration"]),
    (["--seed", "-1"], ["seed"]),
])
def test_bad_options(tmp_path, args, words):
    _one_line_error(sim("--cycle", "ftp75", *args, "--out", str(tmp_path / "x.parquet")), *words)


def test_bad_cycle_files(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,speed_mps\n0,0\n1,-2\n")
    _one_line_error(sim("--cycle", str(bad), "--out", str(tmp_path / "x.csv")), "negative speed")
    bad.write_text("time,grade\n0,0\n1,0\n")
    _one_line_error(sim("--cycle", str(bad), "--out", str(tmp_path / "x.csv")), "missing column speed_mps")
    _one_line_error(sim("--cycle", "nowhere.csv", "--out", str(tmp_path / "x.csv")), "no such file")


def test_bad_output_paths_fail_before_simulating(tmp_path):
    _one_line_error(sim("--cycle", "ftp75", "--out", str(tmp_path / "x.xlsx")), "unknown format")
    _one_line_error(sim("--cycle", "ftp75", "--out", str(tmp_path / "no" / "x.parquet")), "does not exist")
    _one_line_error(sim("--cycle", "ftp75", "--out", str(tmp_path / "x.csv"),
                        "--plot", str(tmp_path / "f.txt")), "--plot")
    (tmp_path / "d.parquet").mkdir()
    _one_line_error(sim("--cycle", "ftp75", "--out", str(tmp_path / "d.parquet")), "directory")
    if os.geteuid() != 0:  # root may write anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        try:
            _one_line_error(sim("--cycle", "ftp75", "--out", str(ro / "x.parquet")), "not writable")
        finally:
            ro.chmod(0o700)


@pytest.mark.parametrize("cycle", ["longhaul", "wltc"])
def test_held_out_cycle_names(tmp_path, cycle):
    out = tmp_path / "d.parquet"
    r = sim("--cycle", cycle, "--duration", "10", "--out", str(out))
    assert r.returncode == 0, r.stderr
    d = pd.read_parquet(out)
    # longhaul starts at motorway speed (capped by the 89 km/h limiter), wltc at rest
    v0 = pytest.approx(89 / 3.6) if cycle == "longhaul" else 0.0
    assert len(d) == 10 * 80 + 1 and d.v_ref.iloc[0] == v0
