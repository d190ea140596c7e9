"""Figures an engineer reads without help: threshold in view, marks labelled, legend,
fault/size/seed in the title, PNG, SVG and PDF."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hybridiag.plots import figure_of, plot_test_quantities, title_of


@pytest.fixture
def verdicts():
    t = np.arange(0, 100, 0.0125)
    n = t.size
    tn = np.where(t > 50, (t - 50) * 80.0, 0.2)  # reaches ~4000, as a faulty Tn does
    alarm = tn > 1
    dtc = np.where(t > 60, "f_em_R", "")
    return pd.DataFrame({"t": t, "Tn_ds1_t1": tn, "valid_ds1_t1": np.ones(n, bool), "alarm_ds1_t1": alarm,
                         "Tn_ds1_t2": np.full(n, 0.1), "valid_ds1_t2": t % 20 > 5,
                         "alarm_ds1_t2": np.zeros(n, bool), "dtc_ds1": dtc})


def test_the_threshold_stays_readable_and_every_mark_is_labelled(verdicts):
    import matplotlib.pyplot as plt

    fig = figure_of(verdicts, "ds1", "f_em_R", t0=50.0,
                    title=title_of("ds1", "f_em_R", -0.5, "ftp75", 0))
    try:
        axes = fig.axes
        assert all(ax.get_ylim() == (0.0, 4.0) for ax in axes)  # not autoscaled to ~4000
        texts = [t.get_text() for ax in axes for t in ax.texts]
        assert "clipped: max 4e+03" in texts
        assert "onset" in texts and any(s.startswith("DTC f_em_R 60.0") for s in texts)
        assert any(s == "50.0 s" for s in texts)  # the first alarm of t1, at its time
        labels = [t.get_text() for t in fig.legends[0].get_texts()]
        assert {"threshold (T = J)", "test invalid", "first alarm", "fault onset",
                "DTC confirmed"} <= set(labels)
        assert axes[0].get_title() == "DS1, fault f_em_R = -0.5, ftp75, seed 0"
    finally:
        plt.close(fig)


@pytest.mark.parametrize("suffix,magic", [(".png", b"\x89PNG"), (".svg", b"<?xml"), (".pdf", b"%PDF")])
def test_formats(verdicts, tmp_path, suffix, magic):
    out = plot_test_quantities(verdicts, "ds1", tmp_path / f"f{suffix}", t0=50.0)
    assert out.read_bytes()[:len(magic)] == magic


def test_replay_onset_is_marked(tmp_path, capsys):
    from hybridiag.sim import simulate

    from hybridiag.can.codec import Codec
    from hybridiag.cli import main
    from hybridiag.formats.writers import write_frames

    df = simulate("ftp75", faults=["f_em_R@20"], seed=2, duration=40)
    log = tmp_path / "d.log"
    write_frames(Codec.default().encode(df), log)
    assert main(["replay", str(log), "--system", "ds1", "--plot", str(tmp_path / "f.svg"),
                 "--onset", "20", "-q"]) == 0
    svg = (tmp_path / "f.svg").read_text()
    assert "onset" in svg and "fault onset" in svg
