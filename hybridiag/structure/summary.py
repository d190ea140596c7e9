"""Everything ``hybridiag design`` reports about one sensor set, as plain data."""

from __future__ import annotations

from dataclasses import dataclass

from . import analysis
from .model import Model

CAUSALITIES = ("int", "der", "mixed", "algebraic")


@dataclass(frozen=True)
class MsoReport:
    number: int  # 1-based, in the order of analysis.msos (size, then equation index)
    equations: tuple[str, ...]
    faults: tuple[str, ...]
    sensors: tuple[str, ...]
    generators: tuple[analysis.Generator, ...]  # one per residual equation, in equation order

    @property
    def size(self) -> int:
        return len(self.equations)

    def residuals(self, model: Model, causality: str) -> list[str]:
        return [model.equations[g.residual].name for g in self.generators if g.causality == causality]

    def icds_residuals(self, model: Model) -> list[str]:
        return [model.equations[g.residual].name for g in self.generators if g.icds]


@dataclass(frozen=True)
class Loop:
    """An algebraic loop: the variables solved together, the equations they need, and
    the generators (MSO number, residual equation) whose computation contains it."""

    variables: tuple[str, ...]
    equations: tuple[str, ...]
    where: tuple[tuple[int, str], ...]


@dataclass(frozen=True)
class Design:
    model: Model
    msos: tuple[MsoReport, ...]
    isolability: list[list[bool]]  # [i][j]: fault i not isolable from fault j
    detectable: tuple[str, ...]
    loops: tuple[Loop, ...]

    @property
    def candidates(self) -> int:
        return sum(m.size for m in self.msos)

    @property
    def integral_no_loop(self) -> int:
        """MSOs with a residual equation of integral causality and no algebraic loop."""
        return sum(1 for m in self.msos if any(g.integral_no_loop for g in m.generators))

    @property
    def icds_feasible(self) -> int:
        return sum(1 for m in self.msos if m.icds_residuals(self.model))


def design(model: Model) -> Design:
    """MSOs, their faults and sensors, the causality sweep of each, every loop, isolability."""
    sets = analysis.msos(model)
    name = [e.name for e in model.equations]
    reports = []
    loops: dict[tuple[tuple[str, ...], tuple[str, ...]], list[tuple[int, str]]] = {}
    for k, s in enumerate(sets, 1):
        gens = tuple(analysis.sweep(model, s))
        reports.append(MsoReport(k, tuple(name[i] for i in sorted(s)), analysis.faults_of(model, s),
                                 analysis.sensors_of(model, s), gens))
        for g in gens:
            for xs, b in g.loops:
                key = (tuple(sorted(xs)), tuple(name[i] for i in b))
                loops.setdefault(key, []).append((k, name[g.residual]))
    return Design(model, tuple(reports), analysis.isolability(model, sets),
                  analysis.detectable(model, sets),
                  tuple(Loop(xs, eqs, tuple(w)) for (xs, eqs), w in sorted(loops.items())))
