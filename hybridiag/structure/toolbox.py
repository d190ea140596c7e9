"""An independent check against the Fault Diagnosis Toolbox (``pip install hybridiag[design]``).

The same structure is handed to the toolbox's ``DiagnosisModel`` (a ``MatrixStruc``: 1 for
a variable in an equation, 3 for the derivative and 2 for the state of a differential
constraint); its MSO sets and its causality sweep (derivative causality for a
differential constraint used as residual equation, as 5.3.2 reasons) must equal ours.
"""

from __future__ import annotations

import contextlib
import io

from ..errors import InputError
from . import analysis
from .model import Model


def _toolbox():
    try:
        import faultdiagnosistoolbox as fdt  # noqa: PLC0415 (optional extra)
    except ImportError as e:
        msg = "the Fault Diagnosis Toolbox is not installed (pip install 'hybridiag[design]')"
        raise InputError(msg) from e
    return fdt


def toolbox_model(model: Model):
    fdt = _toolbox()
    xs = list(model.unknowns)
    X = [[0] * len(xs) for _ in model.equations]
    for i, e in enumerate(model.equations):
        for x in e.unknowns:
            X[i][xs.index(x)] = 1
        if e.diff:
            X[i][xs.index(e.diff[1])] = 3
            X[i][xs.index(e.diff[0])] = 2
    F = [[int(f in e.faults) for f in model.faults] for e in model.equations]
    with contextlib.redirect_stdout(io.StringIO()):  # the toolbox prints its warnings
        return fdt.DiagnosisModel({"type": "MatrixStruc", "X": X, "F": F, "Z": [],
                                   "x": xs, "f": list(model.faults)})


def compare(model: Model, msos: list[frozenset[int]], sweep: bool = True) -> dict:
    """How the toolbox's MSOs (and, with ``sweep``, its causality sweep) compare with ours."""
    dm = toolbox_model(model)
    with contextlib.redirect_stdout(io.StringIO()):
        theirs = {frozenset(int(i) for i in s) for s in dm.MSO()}
        cells = differ = 0
        for s in msos if sweep else ():
            ours = [g.causality for g in analysis.sweep(model, s)]
            th = list(dm.MSOCausalitySweep(sorted(s), diffres="der"))
            cells += len(ours)
            differ += sum(a != b for a, b in zip(ours, th))
    return {"msos_ours": len(msos), "msos_toolbox": len(theirs), "same_msos": set(msos) == theirs,
            "sweep_cells": cells, "sweep_differ": differ}
