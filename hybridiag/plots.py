"""Thesis-style figures of a verdict table (the columns of ``Diagnoser.run``).

Figs 4.6-4.11 of the thesis: one panel per test with the normalised test quantity
T/J (4.12) over time, the threshold 1, and the spans where the test is invalid shaded.
Made to be read without help: the y axis is clipped a little above the threshold (a
faulty Tn reaches thousands and would flatten the line at 1; the clipped peak is
written in the panel), the fault onset, each test's first alarm and the DTC
confirmation are drawn and labelled, a legend says what each mark is, and the title
carries the system, the fault with its size, the cycle and the seed when known. The
format follows the suffix: .png, .svg or .pdf.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

Y_TOP = 4.0  # Tn axis limit: the threshold 1 stays a quarter of the height


def _spans(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index pairs of the True runs of a boolean array."""
    m = np.concatenate(([False], mask.astype(bool), [False]))
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def tests_of(verdicts: pd.DataFrame, system: str) -> list[str]:
    pre = f"Tn_{system}_"
    return [c[len(pre):] for c in verdicts.columns if c.startswith(pre)]


def first_alarm(verdicts: pd.DataFrame, system: str, test: str) -> float | None:
    col = f"alarm_{system}_{test}"
    if col not in verdicts:
        return None
    a = verdicts[col].to_numpy(dtype=bool)
    return float(verdicts["t"].to_numpy()[np.argmax(a)]) if a.any() else None


def dtc_confirmed(verdicts: pd.DataFrame, system: str) -> tuple[float, str] | None:
    col = f"dtc_{system}"
    if col not in verdicts:
        return None
    d = verdicts[col].astype(str).replace({"nan": "", "None": ""}).to_numpy()
    hit = np.flatnonzero(d != "")
    return (float(verdicts["t"].to_numpy()[hit[0]]), str(d[hit[0]])) if hit.size else None


def title_of(system: str, fault: str | None = None, size: float | None = None,
             cycle: str | None = None, seed: int | None = None, extra: str | None = None) -> str:
    parts = [system.upper()]
    if fault:
        parts.append(f"fault {fault}" + (f" = {size:g}" if size is not None else ""))
    elif fault is not None:
        parts.append("no fault")
    if cycle:
        parts.append(str(cycle))
    if seed is not None:
        parts.append(f"seed {seed}")
    if extra:
        parts.append(extra)
    return ", ".join(parts)


def plot_test_quantities(verdicts: pd.DataFrame, system: str, out: str | Path,
                         fault: str | None = None, t0: float | None = None,
                         title: str | None = None, y_top: float = Y_TOP) -> Path:
    """Draw Tn per test of ``system`` to ``out`` (.png/.svg/.pdf); returns the path.

    ``t0`` marks the fault onset. ``out``'s folder must exist (the commands check it
    before their run; nothing is created here).
    """
    import matplotlib.pyplot as plt

    fig = figure_of(verdicts, system, fault, t0, title, y_top)
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def figure_of(verdicts: pd.DataFrame, system: str, fault: str | None = None, t0: float | None = None,
              title: str | None = None, y_top: float = Y_TOP):
    """The matplotlib figure of :func:`plot_test_quantities` (not saved)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    tests = tests_of(verdicts, system)
    t = verdicts["t"].to_numpy()
    dtc = dtc_confirmed(verdicts, system)
    fig, axes = plt.subplots(len(tests), 1, sharex=True, figsize=(8, 1.55 * len(tests) + 1.3),
                             squeeze=False)
    for ax, test in zip(axes[:, 0], tests):
        tn = verdicts[f"Tn_{system}_{test}"].to_numpy(dtype=float)
        valid = verdicts[f"valid_{system}_{test}"].to_numpy(dtype=bool)
        for a, b in _spans(~valid):
            ax.axvspan(t[a], t[min(b, len(t) - 1)], color="0.88", lw=0)
        ax.plot(t, np.minimum(tn, 0.985 * y_top), lw=0.8, color="C0")  # clipped, in view
        ax.axhline(1.0, color="C3", lw=0.9, ls="--")
        top = np.nanmax(tn) if np.isfinite(tn).any() else 0.0
        if top > y_top:
            ax.text(0.995, 0.93, f"clipped: max {top:.3g}", transform=ax.transAxes, ha="right",
                    va="top", fontsize=7, color="C0")
        if t0 is not None:
            ax.axvline(t0, color="k", lw=0.8, ls=":")
        ta = first_alarm(verdicts, system, test)
        if ta is not None:
            ax.plot([ta], [1.0], marker="v", color="C1", ms=6, zorder=5)
            ax.annotate(f"{ta:.1f} s", (ta, 1.0), xytext=(3, 5), textcoords="offset points",
                        fontsize=7, color="C1")
        if dtc is not None:
            ax.axvline(dtc[0], color="C2", lw=0.9, ls="-.")
        ax.set_ylim(0, y_top)
        ax.set_ylabel(f"T{test[1:]}/J")
    axes[-1, 0].set_xlabel("t [s]")
    if t0 is not None:
        axes[0, 0].annotate("onset", (t0, y_top), xytext=(2, -10), textcoords="offset points",
                            fontsize=7)
    if dtc is not None:
        axes[0, 0].annotate(f"DTC {dtc[1]} {dtc[0]:.1f} s", (dtc[0], y_top), xytext=(2, -20),
                            textcoords="offset points", fontsize=7, color="C2")
    handles = [Line2D([], [], color="C0", lw=0.8, label="T/J (4.12)"),
               Line2D([], [], color="C3", lw=0.9, ls="--", label="threshold (T = J)"),
               Patch(color="0.88", label="test invalid"),
               Line2D([], [], color="C1", marker="v", ls="", label="first alarm")]
    if t0 is not None:
        handles.append(Line2D([], [], color="k", lw=0.8, ls=":", label="fault onset"))
    if dtc is not None:
        handles.append(Line2D([], [], color="C2", lw=0.9, ls="-.", label="DTC confirmed"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=7, frameon=False)
    head = title or (system.upper() + (f", fault {fault}" if fault else ""))
    axes[0, 0].set_title(head, fontsize=9)
    fig.tight_layout(rect=(0, 0.045, 1, 1))
    return fig
