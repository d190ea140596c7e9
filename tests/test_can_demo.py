"""`hybridiag demo` (shortened): timeline, isolated fault with its DTC, figure and log."""

from __future__ import annotations

import can

from hybridiag.can import dm1


def test_demo_isolates_the_fault_and_writes_figure_and_log(tmp_path, capsys):
    from hybridiag.cli import main

    rc = main(["demo", "--duration", "440", "--outdir", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0
    spn, fmi = dm1.FAULT_DTC["f_em_R"]
    assert f"isolated fault: f_em_R -> DTC SPN {spn} FMI {fmi}" in out
    assert "ALARM" in out and "nothing lost" in out
    lines = [ln for ln in out.splitlines() if ln.startswith("  t = ")]
    times = [float(ln.split()[2]) for ln in lines]
    assert times == sorted(times) and min(times) > 400.0
    assert (tmp_path / "tn_ds1.png").stat().st_size > 10_000
    with can.LogReader(str(tmp_path / "bus.log")) as r:
        assert sum(1 for _ in r) > 440 * 80 * 9
