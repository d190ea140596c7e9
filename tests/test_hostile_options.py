"""Hostile options and timing: every numeric option is checked (finite, in range) with a
one-line error; sparse frames cannot blow up memory; one frame stamped far off is one
bad frame, not two jumps of the clock; a fault the plant cannot take is refused."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from hybridiag.can.codec import Codec
from hybridiag.cli import main
from hybridiag.formats.writers import write_frames


def _one_line(capsys, argv, *words):
    rc = main(argv)
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if x.strip()]
    assert rc == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    for w in words:
        assert w in lines[0], lines[0]


@pytest.fixture(scope="module")
def drive():
    from hybridiag.sim import simulate

    return simulate("ftp75", faults=["f_em_R=-0.5@100"], seed=2, duration=300)


@pytest.fixture(scope="module")
def log(drive, tmp_path_factory):
    path = tmp_path_factory.mktemp("hostile") / "d.log"
    write_frames(Codec.default().encode(drive), path)
    return path


@pytest.mark.parametrize("gap", ["1e-9", "nan", "inf", "1e7", "-1", "0"])
def test_replay_max_gap_out_of_range_is_refused(capsys, log, gap):
    _one_line(capsys, ["replay", str(log), "--max-gap", gap], "--max-gap")


def test_replay_max_gap_reaches_the_sampler(tmp_path, drive):
    # a 90 s silence: the default (60 s) restarts there, --max-gap 120 holds the grid over it
    from hybridiag.replay import replay

    f = Codec.default().encode(drive)
    f["t"] = np.where(f["t"] > 150.0, f["t"] + 90.0, f["t"])
    path = tmp_path / "gap.log"
    write_frames(f, path)
    short = replay(path, "ds1").attrs["replay"]
    out = replay(path, "ds1", max_gap=120.0)
    long_ = out.attrs["replay"]
    assert len(short["segments"]) == 2 and len(long_["segments"]) == 1
    assert long_["sampler"]["restarts"] == 0
    assert len(out) == pytest.approx((300.0 + 90.0) * 80, abs=3)


def test_one_frame_stamped_far_off_is_one_bad_frame(tmp_path, drive, log):
    from hybridiag.replay import replay

    f = Codec.default().encode(drive)
    i = int(np.searchsorted(f["t"], 250.0))
    f["t"][i] += 1e6
    path = tmp_path / "outlier.log"
    write_frames(f, path)
    out = replay(path, "ds1")
    info = out.attrs["replay"]
    assert info["time_jumps"] == [] and len(info["segments"]) == 1
    assert info["read"]["skipped"].get("frames with an outlying time") == 1
    t = out["t"].to_numpy()
    assert (np.diff(t) > 0).all() and t[-1] < 301.0
    # the latched DTC stays latched over the bad frame, and the verdicts are the clean log's
    dtc = out["dtc_ds1"].to_numpy()
    confirmed = np.flatnonzero(dtc != "")
    assert confirmed.size and (dtc[confirmed[0]:] != "").all()
    clean = replay(log, "ds1")
    assert len(clean) == len(out)
    assert (clean["dtc_ds1"].to_numpy() == dtc).mean() > 0.999


def test_sparse_bursts_keep_memory_bounded(tmp_path, drive):
    """Bursts 59 s apart open ~4700 empty windows each: the samples go out in batches."""
    f = Codec.default().encode(drive)
    k = np.floor(f["t"] / 0.0125).astype(np.int64)
    bursts = np.unique(k)[:300]
    f = f[np.isin(k, bursts)]
    kb = np.searchsorted(bursts, np.floor(f["t"] / 0.0125).astype(np.int64))
    f["t"] = kb * 59.0 + (f["t"] - np.floor(f["t"] / 0.0125) * 0.0125)
    path = tmp_path / "sparse.log"
    write_frames(f, path)
    argv = ["replay", str(path), "--system", "ds1", "--out", str(tmp_path / "r.parquet"), "-q"]
    # VmHWM is the peak of this process's own memory; ru_maxrss would carry over the
    # forking test worker's peak across exec
    code = ("import sys; from hybridiag.cli import main; "
            f"rc = main({argv!r}); "
            "print([x.split()[1] for x in open('/proc/self/status') if x.startswith('VmHWM')][0]); "
            "sys.exit(rc)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                       env=dict(os.environ, OPENBLAS_NUM_THREADS="1"))
    assert r.returncode == 0, r.stderr
    peak_mib = int(r.stdout.split()[-1]) / 1024
    import pyarrow.parquet as pq

    n = pq.read_metadata(tmp_path / "r.parquet").num_rows
    assert n > 1_000_000               # ~300 x 4720 samples of empty windows
    assert peak_mib < 700, peak_mib     # unbatched, the same run held several GiB


@pytest.mark.parametrize("value", ["-1", "nan", "inf", "0"])
def test_ecu_idle_stop_must_be_positive_and_finite(capsys, value):
    _one_line(capsys, ["ecu", "--system", "ds1", "--idle-stop", value], "--idle-stop")


def test_ecu_idle_stop_stops_when_no_frame_ever_comes(capsys):
    import time

    t0 = time.monotonic()
    rc = main(["ecu", "--system", "ds1", "--interface", "virtual", "--channel", "hostile-idle",
               "--idle-stop", "0.5", "-q"])
    assert rc == 0 and time.monotonic() - t0 < 10


@pytest.mark.parametrize("value", ["1e-300", "nan", "inf", "-1", "1e9"])
def test_plant_realtime_out_of_range(capsys, value):
    _one_line(capsys, ["plant", "--realtime", value, "--interface", "virtual"], "--realtime")


@pytest.mark.parametrize("argv,word", [
    (["--seeds", "100000000"], "--seeds"),
    (["--seeds", "0"], "--seeds"),
    (["--duration", "nan"], "--duration"),
    (["--jobs", "0"], "--jobs"),
])
def test_campaign_options_are_bounded(capsys, tmp_path, argv, word):
    _one_line(capsys, ["campaign", "--out", str(tmp_path / "c.csv"), *argv], word)


def test_sim_duration_longer_than_the_cycle_is_refused(capsys, tmp_path):
    _one_line(capsys, ["sim", "--cycle", "highway", "--duration", "10800", "--out",
                       str(tmp_path / "x.parquet")], "longer than the cycle")


@pytest.mark.parametrize("fault", ["f_pe=10@5", "f_em_ka=1e10@5", "f_pe=1e9@5", "f_pe=-2@5",
                                   "f_b_sc=0.5@5", "f_gb_w_sens=1e6@5"])
def test_sim_faults_the_plant_cannot_take_are_refused(capsys, tmp_path, fault):
    _one_line(capsys, ["sim", "--cycle", "ftp75", "--duration", "20", "--fault", fault, "--out",
                       str(tmp_path / "x.parquet")], fault.split("=")[0], "outside")


def test_a_diverging_simulation_is_an_error_not_nan():
    import importlib

    from hybridiag.sim import simulate

    from hybridiag.errors import InputError

    df = simulate("ftp75", duration=5)
    df.loc[100, "soc"] = np.nan
    with pytest.raises(InputError, match="left its model at t = 1.250 s"):
        importlib.import_module("hybridiag.sim.simulate")._check_finite(df)
