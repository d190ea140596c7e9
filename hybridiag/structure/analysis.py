"""Structural analysis of a :class:`~hybridiag.structure.model.Model` (thesis 4.1.1, 5.1-5.3).

- :func:`overdetermined` -- the structurally overdetermined part M+ of the
  Dulmage-Mendelsohn decomposition (Dulmage and Mendelsohn 1958), from a maximum matching.
- :func:`msos` -- every minimal structurally overdetermined set, by the lumping algorithm
  of Krysander, Aslund and Frisk (2008): remove one equivalence class of a proper
  overdetermined set at a time, each MSO reached once.
- :func:`sweep` -- per MSO and per choice of residual equation, the computation of the
  other (just-determined) equations: its blocks in order (5.4), the causality of every
  differential constraint (5.2), every algebraic loop and every step that is not uniquely
  solvable. Nothing is resolved silently: a loop is reported, never solved for a root.
- :func:`isolability` -- which single faults a set of tests can tell apart (4.6.1).

Sets of equations are frozensets of equation indices into ``model.equations``.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

from .model import Model


def _graph(model: Model, eqs) -> dict[int, tuple[str, ...]]:
    return {i: model.equations[i].unknowns for i in eqs}


def _max_matching(adj: dict[int, tuple[str, ...]]) -> dict[int, str]:
    """A maximum matching equation -> variable (augmenting paths; the models are small)."""
    var_of: dict[str, int] = {}

    def augment(e: int, seen: set[str]) -> bool:
        for x in adj[e]:
            if x in seen:
                continue
            seen.add(x)
            if x not in var_of or augment(var_of[x], seen):
                var_of[x] = e
                return True
        return False

    for e in sorted(adj):
        augment(e, set())
    return {e: x for x, e in var_of.items()}


def redundancy(model: Model, eqs) -> int:
    """phi(M) = |M| - |X(M)| for a set whose structure is overdetermined everywhere."""
    xs = {x for i in eqs for x in model.equations[i].unknowns}
    return len(eqs) - len(xs)


def overdetermined(model: Model, eqs=None) -> frozenset[int]:
    """M+: the equations reachable from an unmatched equation by alternating paths."""
    eqs = range(len(model.equations)) if eqs is None else eqs
    adj = _graph(model, eqs)
    match = _max_matching(adj)
    eq_of = {x: e for e, x in match.items()}
    todo = [e for e in adj if e not in match]
    plus = set(todo)
    while todo:
        e = todo.pop()
        for x in adj[e]:
            f = eq_of.get(x)
            if f is not None and f not in plus:
                plus.add(f)
                todo.append(f)
    return frozenset(plus)


def msos(model: Model) -> list[frozenset[int]]:
    """All MSO sets, sorted by size then by equation index."""
    found: set[frozenset[int]] = set()

    def sub(m: frozenset[int], removable: frozenset[int]) -> None:
        if redundancy(model, m) == 1:
            found.add(m)
            return
        # Equivalence classes: e' is in [e] when no PSO subset of m without e holds e'.
        classes: list[frozenset[int]] = []
        seen: set[int] = set()
        for e in sorted(m):
            if e in seen:
                continue
            c = m - overdetermined(model, m - {e})
            classes.append(c)
            seen |= c
        left = set(removable)
        for c in classes:
            if not c <= left:
                continue  # holds an equation an earlier branch kept: every MSO here keeps it
            left -= c
            rest = m - c
            sub(rest, frozenset(left & rest))

    top = overdetermined(model)
    if top:
        sub(top, top)
    return sorted(found, key=lambda s: (len(s), sorted(s)))


def faults_of(model: Model, eqs) -> tuple[str, ...]:
    """The faults a residual from these equations is structurally sensitive to."""
    fs = {f for i in eqs for f in model.equations[i].faults}
    return tuple(f for f in model.faults if f in fs)


def sensors_of(model: Model, eqs) -> tuple[str, ...]:
    used = {k for i in eqs for k in model.equations[i].known}
    return tuple(s for s in model.sensors if s in used)


@dataclass(frozen=True)
class Generator:
    """A residual generator: an MSO with one of its equations as the residual equation."""

    residual: int
    order: tuple[tuple[tuple[str, ...], tuple[int, ...]], ...]  # (variables, equations) blocks
    causality: str  # "algebraic", "int", "der" or "mixed"
    loops: tuple[tuple[tuple[str, ...], tuple[int, ...]], ...]
    not_unique: tuple[tuple[int, str], ...]  # (equation, variable) solved non-uniquely

    @property
    def integral_no_loop(self) -> bool:
        """Integral (or no) causality and no algebraic loop; steps may be non-unique."""
        return self.causality in ("algebraic", "int") and not self.loops

    @property
    def icds(self) -> bool:
        """Integral causality, no loop, every step unique: the ICDS rules of 5.3.1."""
        return self.causality in ("algebraic", "int") and not self.loops and not self.not_unique


def _sccs(nodes: list[int], succ: dict[int, list[int]]) -> list[list[int]]:
    """Tarjan's strongly connected components, iteratively; dependencies first."""
    index: dict[int, int] = {}
    low: dict[int, int] = {}
    on: set[int] = set()
    stack: list[int] = []
    out: list[list[int]] = []
    counter = 0
    for root in nodes:
        if root in index:
            continue
        work = [(root, iter(succ[root]))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            advanced = False
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(succ[w])))
                    advanced = True
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                out.append(sorted(comp))
    return out


def _integrating_matching(model: Model, adj: dict[int, tuple[str, ...]]) -> dict[int, str] | None:
    """A perfect matching that integrates as many differential constraints as it can:
    each one held to its state (x := integral of x_dot) unless the set cannot be
    solved that way, fewest released first (5.3: integral causality preferred)."""
    dif = [e for e in adj if model.equations[e].diff]
    for n_free in range(len(dif) + 1):
        for free in combinations(dif, n_free):
            sub = {e: ((model.equations[e].diff[0],) if e in dif and e not in free else xs)
                   for e, xs in adj.items()}
            m = _max_matching(sub)
            if len(m) == len(adj):
                return m
    return None


def generator(model: Model, mso, residual: int) -> Generator:
    """Compute the just-determined part mso - {residual} (5.4) and classify it.

    An integrated state is known from the past (its integrator has memory), so the
    equation that integrates it waits for nothing in the present: only what is left
    strongly connected after cutting those edges is an algebraic loop."""
    rest = sorted(set(mso) - {residual})
    adj = _graph(model, rest)
    n_var = len({x for e in rest for x in adj[e]})
    match = _integrating_matching(model, adj) if n_var == len(rest) else None
    if match is None:
        raise ValueError("not a just-determined set: the residual equation's set is no MSO")
    eq_of = {x: e for e, x in match.items()}

    def integrates(e: int) -> bool:
        d = model.equations[e].diff
        return d is not None and match[e] == d[0]

    succ = {e: ([] if integrates(e) else [eq_of[x] for x in adj[e] if x != match[e]]) for e in rest}
    order, loops, bad = [], [], []
    n_int = n_der = 0
    for b in _sccs(rest, succ):
        xs = tuple(match[e] for e in b)
        order.append((xs, tuple(b)))
        if len(b) > 1:
            loops.append((xs, tuple(b)))
        for e in b:
            eq = model.equations[e]
            if eq.diff:
                if integrates(e):
                    n_int += 1
                else:
                    n_der += 1  # x_dot := d/dt x
            elif len(b) == 1 and match[e] in eq.not_unique:
                bad.append((e, match[e]))
    if model.equations[residual].diff:
        n_der += 1  # r = d/dt x - x_dot needs x differentiated (5.3.2)
    causality = ("algebraic" if n_int == n_der == 0 else
                 "int" if n_der == 0 else "der" if n_int == 0 else "mixed")
    return Generator(residual, tuple(order), causality, tuple(loops), tuple(bad))


def sweep(model: Model, mso) -> list[Generator]:
    """Every residual equation of an MSO (5.4.1): one generator per equation."""
    return [generator(model, mso, e) for e in sorted(mso)]


def isolability(model: Model, tests) -> list[list[bool]]:
    """im[i][j]: fault i cannot be isolated from fault j by these tests (single faults,
    the intersection rule of 4.6.1): no test reacts to fault i and not to fault j."""
    sig = [set(faults_of(model, t)) for t in tests]
    fs = model.faults
    return [[not any(fi in s and fj not in s for s in sig) for fj in fs] for fi in fs]


def detectable(model: Model, tests) -> tuple[str, ...]:
    hit = {f for t in tests for f in faults_of(model, t)}
    return tuple(f for f in model.faults if f in hit)
