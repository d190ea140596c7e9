#!/usr/bin/env python3
"""The figures of chapter 6 (and of the map, 3.5.2) in docs/figures/:

- ch6_map_efficiency.png: efficiency of the PMSM map at 256 V with the torque limits at
  200 and 290 V, and the FTP75 operating points (Fig 3.1);
- ch6_map_eq3.png: the map's losses against (3.17) with k, R_em, c_f of 3.5.4 (Fig 3.3);
- ch6_fig6_3.png: normalised test quantities of DS4, f_em_k = -0.03 at 400 s on FTP75
  (Fig 6.3);
- ch6_fig6_4.png: the estimates of the three observers in the same drive (Fig 6.4).

    python tools/plot_ch6.py [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
OUT = ROOT / "docs" / "figures"


def main(argv=None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from hybridiag.sim import simulate
    from hybridiag.sim.pmsm import load_map

    from hybridiag.observers import diagnose_ds4
    from hybridiag.params import load

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    OUT.mkdir(parents=True, exist_ok=True)
    p, m = load(), load_map()
    em = p["em_map"]
    T = m["T0"] + m["dT"] * np.arange(m["nT"])
    w = m["w0"] + m["dw"] * np.arange(m["nw"])
    U = m["U0"] + m["dU"] * np.arange(m["nU"])
    iu = int(np.argmin(np.abs(U - 260)))
    L = np.array(m["P_loss"][iu])
    TT, WW = np.meshgrid(T, w)
    with np.errstate(divide="ignore", invalid="ignore"):
        eta = np.where((TT > 0) & (WW > 0), TT * WW / (TT * WW + L), np.nan)
    eta[TT > np.array(m["T_max"][iu])[:, None]] = np.nan

    d = simulate("ftp75", faults=["f_em_k=-0.03@400"], machine="map", seed=a.seed)
    fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
    cs = ax.contour(w, T[T > 0], eta[:, T > 0].T, levels=[0.7, 0.75, 0.8, 0.84, 0.86, 0.88, 0.89, 0.9],
                    cmap="viridis")
    ax.clabel(cs, fmt="%.2f", fontsize=7)
    for k, st in ((0, "--"), (m["nU"] - 1, "-")):
        ax.plot(w, m["T_max"][k], "k" + st, lw=1, label=f"T_max at {U[k]:.0f} V")
    mot = d.T_em > 0
    ax.plot(d.w_em[mot][::40], d.T_em[mot][::40], ".", ms=1.5, color="tab:red", alpha=0.4,
            label="FTP75 operating points")
    ax.set(xlabel="w_em [rad/s]", ylabel="T_em [Nm]", ylim=(0, 250),
           title=f"PMSM map efficiency at {U[iu]:.0f} V (motor mode), cf. Fig 3.1")
    ax.legend(fontsize=7, loc="upper right")
    fig.savefig(OUT / "ch6_map_efficiency.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
    for j, col in zip((4, 8, 12, 16), ("tab:blue", "tab:orange", "tab:green", "tab:red")):
        ok = (T <= m["T_max"][iu][j]) & (T >= m["T_min"][iu][j])
        ax.plot(T[ok], L[j][ok], "-", color=col, label=f"map, w = {w[j]:.0f} rad/s")
        eq3 = em["R_em"] * (T + em["c_f"] * w[j]) ** 2 / em["k"] ** 2 + em["c_f"] * w[j] ** 2
        ax.plot(T[ok], eq3[ok], "--", color=col)
    ax.set(xlabel="T_em [Nm]", ylabel="P_em,l [W]",
           title="losses: map (solid) and (3.17) with k, R_em, c_f of 3.5.4 (dashed), cf. Fig 3.3")
    ax.legend(fontsize=7)
    fig.savefig(OUT / "ch6_map_eq3.png", dpi=110)
    plt.close(fig)

    o = diagnose_ds4(d)
    t = o["t"].to_numpy()
    names = {1: "Test 1 (O_em,k)", 2: "Test 2 (O_em,R)", 3: "Test 3 (O_pe)"}
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 5.6), constrained_layout=True)
    for i, ax in zip((1, 2, 3), axes):
        ax.plot(t, o[f"Tn_ds4_t{i}"], lw=0.8)
        ax.axhline(1.0, color="k", ls="--", lw=0.8)
        ax.axvline(400, color="tab:red", lw=0.6)
        ax.set_ylabel(names[i], fontsize=8)
        ax.set_ylim(0, max(2.0, min(10.0, float(o[f"Tn_ds4_t{i}"].max()) * 1.05)))
    axes[0].set_title(f"DS4 normalised test quantities, f_em_k = -0.03 at 400 s, FTP75, seed {a.seed} "
                      "(cf. Fig 6.3)", fontsize=9)
    axes[-1].set_xlabel("t [s]")
    fig.savefig(OUT / "ch6_fig6_3.png", dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 5.6), constrained_layout=True)
    for i, ax in zip((1, 2, 3), axes):
        ax.plot(t, o[f"est_ds4_t{i}"], lw=0.8)
        ax.axvline(400, color="tab:red", lw=0.6)
        ax.set_ylabel(["f^_em,k", "f^_em,R", "f^_pe"][i - 1], fontsize=8)
    axes[0].axhline(-0.03, color="k", ls="--", lw=0.8)
    axes[0].set_title(f"DS4 observer estimates, f_em_k = -0.03 at 400 s, FTP75, seed {a.seed} (cf. Fig 6.4)",
                      fontsize=9)
    axes[-1].set_xlabel("t [s]")
    fig.savefig(OUT / "ch6_fig6_4.png", dpi=110)
    plt.close(fig)
    print(f"wrote {OUT}/ch6_*.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
