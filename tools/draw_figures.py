"""Redraw the figures of the README (docs/figures/): thesis-style Tn panels of a faulty
FTP75 drive per system, as `hybridiag campaign --plot` and `replay --plot` draw them.

    .venv/bin/python tools/draw_figures.py [OUTDIR]

Evaluation seed 0 (tools/tune_cusum.py tunes on seeds from 100 on), the fault sizes and
onset of params.toml [faults.size].
"""

from __future__ import annotations

import sys
from pathlib import Path

from hybridiag.sim import Fault, simulate

from hybridiag import Diagnoser, params
from hybridiag.plots import plot_test_quantities, title_of

CASES = [("ds1", "f_em_R"), ("ds2", "f_pe"), ("ds3", "f_b_U_sens_a")]


def main(outdir: str = "docs/figures") -> None:
    p = params.load()
    t0 = float(p["faults"]["size"]["t_onset"])
    for system, fault in CASES:
        size = float(p["faults"]["size"][fault])
        df = simulate("ftp75", faults=[Fault(fault, size, t0)], seed=0, noise=True)
        v = Diagnoser(system).run(df)
        if "t" not in v:
            v.insert(0, "t", df["t"].to_numpy())
        out = Path(outdir) / f"tn_{system}_{fault}.png"
        plot_test_quantities(v, system, out, fault=fault, t0=t0,
                             title=title_of(system, fault, size, "FTP75", 0, f"onset {t0:g} s"))
        print(out)


if __name__ == "__main__":
    main(*sys.argv[1:])
