"""``hybridiag design``: the structural analysis of a sensor set from the command line."""

from __future__ import annotations

import json
import time

from hybridiag.cli import main


def test_ds3_lists_its_msos_isolability_and_the_quadratic_loop(capsys):
    assert main(["design", "--system", "ds3"]) == 0
    out = capsys.readouterr().out
    assert "MSOs: 14 (sizes 2..37), 426 candidate residual generators" in out
    assert "f_gb_w_sens" in out and "every fault is detectable" in out
    # (4.10a)-(4.10b): the loop of (4.11) is reported, not solved
    assert "{I_em, Uf_em} from em_I, em_P" in out


def test_six_sensors_in_seconds_with_its_figure(tmp_path, capsys):
    png, js = tmp_path / "six.png", tmp_path / "six.json"
    t0 = time.perf_counter()
    rc = main(["design", "--sensors", "w_gb_sens,w_e_sens,I_b_sens,I_em_sens,U_em_sens,T_em_sens",
               "--plot", str(png), "--json", str(js)])
    took = time.perf_counter() - t0
    assert rc == 0 and took < 30  # about 1 s of CPU; the bound leaves room for a busy machine
    out = capsys.readouterr().out
    assert "MSOs: 119 (sizes 2..37), 3426 candidate residual generators" in out
    assert png.stat().st_size > 10_000
    d = json.loads(js.read_text())
    assert len(d["msos"]) == 119 and sum(m["size"] for m in d["msos"]) == 3426
    assert all(len(m["sweep"]) == m["size"] for m in d["msos"])


def test_mso_detail_prints_the_computation(capsys):
    assert main(["design", "--system", "ds2", "--mso", "1", "--residual", "s_U_em_sens"]) == 0
    out = capsys.readouterr().out
    assert "U_em := pe: U_em = U_em_ctrl" in out and "residual: U_em_sens = U_em + f_em_U_sens" in out


def test_bad_input_is_one_line(tmp_path, capsys):
    cases = [
        (["--sensors", "w_gb_sens,w_gb"], "unknown sensor 'w_gb'"),
        (["--sensors", "w_gb_sens", "--faults", "f_x"], "unknown fault 'f_x'"),
        (["--system", "ds1", "--mso", "99"], "--mso 99: there are 60 MSOs"),
        (["--system", "ds1", "--plot", str(tmp_path / "a.txt")], "unknown format '.txt'"),
        (["--system", "ds1", "--residual", "pe"], "--residual needs --mso N"),
    ]
    for args, msg in cases:
        assert main(["design", *args]) == 2
        err = capsys.readouterr().err
        assert msg in err and len(err.strip().splitlines()) == 1, err


def test_variant_thesis_ch5_gives_the_counts_of_5_4_1(capsys):
    """`--variant thesis-ch5` (docs/structure.md): 79 MSOs, 2162 candidate residual
    generators, 74 with an integral, loop-free residual equation for DS2's sensors."""
    assert main(["design", "--system", "ds2", "--variant", "thesis-ch5"]) == 0
    out = capsys.readouterr().out
    assert ("MSOs: 79 (sizes 2..34), 2162 candidate residual generators, 74 MSOs with an "
            "integral, loop-free residual equation") in out
    assert "EM literal" in out and "clutch w_e = w_mj" in out
    # a switch changes the variant further: the split EM form leaves 74 MSOs
    assert main(["design", "--system", "ds2", "--variant", "thesis-ch5", "--em-form", "split"]) == 0
    assert "MSOs: 74 (" in capsys.readouterr().out
