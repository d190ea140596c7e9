"""Thesis-style figures of a verdict table (the columns of ``Diagnoser.run``).

Figs 4.6-4.11 of the thesis: one panel per test with the normalised test quantity
T/J (4.12) over time, the threshold 1, and the spans where the test is invalid shaded.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd


def _spans(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index pairs of the True runs of a boolean array."""
    m = np.concatenate(([False], mask.astype(bool), [False]))
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def tests_of(verdicts: pd.DataFrame, system: str) -> list[str]:
    pre = f"Tn_{system}_"
    return [c[len(pre):] for c in verdicts.columns if c.startswith(pre)]


def plot_test_quantities(verdicts: pd.DataFrame, system: str, out: str | Path,
                         fault: str | None = None, t0: float | None = None,
                         title: str | None = None) -> Path:
    """Draw Tn per test of ``system`` to ``out`` (PNG); returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tests = tests_of(verdicts, system)
    t = verdicts["t"].to_numpy()
    fig, axes = plt.subplots(len(tests), 1, sharex=True, figsize=(8, 1.6 * len(tests) + 0.8),
                             squeeze=False)
    for ax, test in zip(axes[:, 0], tests):
        tn = verdicts[f"Tn_{system}_{test}"].to_numpy(dtype=float)
        valid = verdicts[f"valid_{system}_{test}"].to_numpy(dtype=bool)
        for a, b in _spans(~valid):
            ax.axvspan(t[a], t[min(b, len(t) - 1)], color="0.88", lw=0)
        ax.plot(t, tn, lw=0.8, color="C0")
        ax.axhline(1.0, color="C3", lw=0.8, ls="--")
        if t0 is not None:
            ax.axvline(t0, color="k", lw=0.6, ls=":")
        top = np.nanmax(tn) if np.isfinite(tn).any() else 1.0
        ax.set_ylim(0, max(1.5, 1.1 * top))
        ax.set_ylabel(f"T{test[1:]}/J")
    axes[-1, 0].set_xlabel("t [s]")
    head = title or f"{system.upper()}" + (f", fault {fault}" if fault else "")
    axes[0, 0].set_title(head + "  (shaded: test invalid; dashed: threshold)", fontsize=9)
    fig.tight_layout()
    out = Path(out)  # its folder exists: the command checked it (no folders made here)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
