"""Figures like the thesis's Figs 3.5-3.6: speed and v_ref (and grade), torques, SoC."""

from __future__ import annotations


def plot_drive(df, path, title: str = "") -> None:
    """Write a 3- or 4-panel figure of a simulated drive to ``path`` (suffix = format)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    has_grade = bool(np.any(df["alpha"].to_numpy() != 0.0))
    n = 4 if has_grade else 3
    fig, ax = plt.subplots(n, 1, sharex=True, figsize=(9, 2.2 * n + 0.6))
    t = df["t"].to_numpy()
    ax[0].plot(t, df["v_ref"] * 3.6, lw=0.8, label="v_ref (after limiter)")
    ax[0].plot(t, df["v"] * 3.6, lw=0.8, label="v")
    ax[0].set_ylabel("speed [km/h]")
    ax[0].legend(loc="upper right", fontsize=8)
    i = 1
    if has_grade:
        ax[1].plot(t, np.tan(df["alpha"]) * 100, lw=0.8, color="tab:brown")
        ax[1].set_ylabel("grade [%]")
        i = 2
    ax[i].plot(t, df["T_e"], lw=0.6, label="T_e (engine)")
    ax[i].plot(t, df["T_em"], lw=0.6, label="T_em (machine)")
    ax[i].plot(t, df["T_b_ctrl"] / 1000, lw=0.6, label="T_b_ctrl / 1000 (brakes, wheels)")
    ax[i].set_ylabel("torque [Nm]")
    ax[i].legend(loc="upper right", fontsize=8)
    ax[i + 1].plot(t, df["soc"], lw=0.8, label="SoC")
    ax[i + 1].plot(t, df["soc_ctrl"], lw=0.6, ls="--", label="soc_ctrl")
    ax[i + 1].set_ylabel("SoC [-]")
    ax[i + 1].set_xlabel("time [s]")
    ax[i + 1].legend(loc="upper right", fontsize=8)
    if title:
        ax[0].set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
