"""``hybridiag design``: which tests exist for a sensor set (thesis 4.5, 5.4.1).

For the chosen sensors: the MSOs of the truck's structural model with their sizes, the
faults each is sensitive to and the sensors it reads, the single-fault isolability of all
of them together, and per MSO the causality sweep -- which residual equations give an
integral-, derivative- or mixed-causality generator, which are ICDS-feasible (5.3.1), and
every algebraic loop a choice leaves (listed, never solved: (4.11) has two roots).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from .errors import InputError
from .structure import model as smodel
from .structure.summary import Design, design


def add_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--sensors", help="comma-separated sensor names of the vocabulary, e.g. "
                   "w_gb_sens,U_b_sens_a,U_b_sens_b")
    g.add_argument("--system", choices=sorted(smodel.SYSTEM_SENSORS),
                   help="a thesis system's own sensors and monitored faults")
    p.add_argument("--faults", help="comma-separated monitored faults (default: the four component "
                   "faults and the vocabulary's fault of each chosen sensor that has one)")
    p.add_argument("--mso", type=int, metavar="N", help="print MSO N's full causality sweep")
    p.add_argument("--residual", metavar="EQ",
                   help="with --mso: the computation order for this residual equation")
    p.add_argument("--plot", metavar="FILE", help="figure: MSO sizes and ICDS-feasible residual "
                   "equations (as Fig 5.1) and the isolability matrix (.png, .pdf, .svg)")
    p.add_argument("--json", metavar="FILE", help="everything above as JSON")
    p.add_argument("--variant", choices=sorted(smodel.VARIANTS), default="default",
                   help="a named modelling variant (docs/structure.md); the switches below "
                   "change it further")
    p.add_argument("--T-gbl-speed", dest="T_gbl_speed", choices=("w_e", "w_mj"),
                   help="the speed the gearbox loss map reads (A.3.8: w_e)")
    p.add_argument("--engine-speed", dest="engine_speed", choices=("w_e", "w_mj"),
                   help="the speed the engine's friction and fuel maps read (A.3.2: w_e)")
    p.add_argument("--em-form", choices=("split", "literal"),
                   help="EM equations: (4.10a)/(B.1)/(4.10b) (split) or A.3.4 as printed (literal)")
    p.add_argument("--u-gb-known", action="store_true", help="treat u_gb = f(gear) as a known signal")
    p.add_argument("--filter-static", action="store_true",
                   help="U~_em = U_em/(tau s + 1) as one static equation instead of a state")
    p.add_argument("--clutch-direct", action="store_true",
                   help="the engaged clutch as one equation w_e = w_mj (B.2-B.5), no w_c")
    p.add_argument("--fuel-static", action="store_true",
                   help="the fuel flow and its integral as one equation (5.9)")
    p.add_argument("--check-toolbox", action="store_true",
                   help="compare MSOs and sweep with the Fault Diagnosis Toolbox (hybridiag[design])")


def _split(s: str | None) -> list[str] | None:
    return None if s is None else [x.strip() for x in s.split(",") if x.strip()]


def _build(args) -> smodel.Model:
    opts = dict(smodel.VARIANTS[args.variant])
    for key in ("T_gbl_speed", "em_form", "engine_speed"):
        if getattr(args, key):
            opts[key] = getattr(args, key)
    for flag, key in (("u_gb_known", "u_gb_unknown"), ("filter_static", "filter_ode"),
                      ("fuel_static", "fuel_ode")):
        if getattr(args, flag):
            opts[key] = False
    if args.clutch_direct:
        opts["clutch_direct"] = True
    if args.system:
        if args.faults:
            raise InputError("--faults goes with --sensors; --system uses the system's own faults")
        return smodel.build_system(args.system, **opts)
    faults = _split(args.faults)
    if faults is not None:
        from .signals import FAULTS

        for f in faults:
            if f not in FAULTS:
                raise InputError(f"unknown fault '{f}' (choose from {', '.join(FAULTS)})")
    return smodel.build(_split(args.sensors), faults, **opts)


def _describe(o: dict) -> str:
    return (f"T_gb,l on {o.get('T_gbl_speed', 'w_e')}, engine maps on {o.get('engine_speed', 'w_e')}, "
            f"EM {o.get('em_form', 'split')}, "
            f"u_gb {'an unknown' if o.get('u_gb_unknown', True) else 'known'}, "
            f"filter {'a state' if o.get('filter_ode', True) else 'static'}, "
            f"clutch {'w_e = w_mj' if o.get('clutch_direct') else 'through w_c'}, "
            f"fuel {'flow + integral' if o.get('fuel_ode', True) else 'one equation'}")


def _table(d: Design) -> list[str]:
    m = d.model
    lines = [f"{'MSO':>4} {'size':>4}  {'int':>3} {'der':>3} {'mix':>3} {'alg':>3} {'loop':>4}  "
             "faults | sensors | ICDS-feasible residual equations"]
    for r in d.msos:
        n = {c: len(r.residuals(m, c)) for c in ("int", "der", "mixed", "algebraic")}
        loops = sum(1 for g in r.generators if g.loops)
        icds = r.icds_residuals(m)
        lines.append(f"{r.number:>4} {r.size:>4}  {n['int']:>3} {n['der']:>3} {n['mixed']:>3} "
                     f"{n['algebraic']:>3} {loops:>4}  {','.join(r.faults) or '-'} | "
                     f"{','.join(r.sensors)} | {','.join(icds) or 'none'}")
    return lines


def _isolability(d: Design) -> list[str]:
    fs = d.model.faults
    w = max(len(f) for f in fs)
    lines = ["isolability of single faults with all MSOs as tests (X: the row's fault cannot be "
             "told from the column's):", " " * (w + 1) + " ".join(f"{k + 1:>2}" for k in range(len(fs)))]
    for i, f in enumerate(fs):
        row = " ".join(f"{'X' if d.isolability[i][j] else '.':>2}" for j in range(len(fs)))
        lines.append(f"{f:<{w}} {row}   ({i + 1})")
    return lines


def _loops(d: Design) -> list[str]:
    if not d.loops:
        return ["algebraic loops: none"]
    lines = [f"algebraic loops: {len(d.loops)} distinct (flagged, not solved: each needs its own "
             "solution, e.g. the two roots of (4.11)):"]
    for lp in d.loops:
        msos = sorted({k for k, _ in lp.where})
        shown = ",".join(map(str, msos[:12])) + (",..." if len(msos) > 12 else "")
        lines.append(f"  {{{', '.join(lp.variables)}}} from {', '.join(lp.equations)}: "
                     f"{len(lp.where)} generators in {len(msos)} MSOs ({shown})")
    return lines


def _mso_detail(d: Design, n: int, residual: str | None) -> list[str]:
    m = d.model
    if not 1 <= n <= len(d.msos):
        raise InputError(f"--mso {n}: there are {len(d.msos)} MSOs (1..{len(d.msos)})")
    r = d.msos[n - 1]
    lines = [f"MSO {n}: {r.size} equations; faults {', '.join(r.faults) or '-'}; sensors "
             f"{', '.join(r.sensors)}", f"  {'residual equation':<24} {'causality':<10} ICDS  "
             "loops | not uniquely solvable"]
    for g in r.generators:
        e = m.equations[g.residual]
        loops = "; ".join("{" + ",".join(xs) + "}" for xs, _ in g.loops) or "-"
        bad = ", ".join(f"{x} from {m.equations[i].name}" for i, x in g.not_unique) or "-"
        lines.append(f"  {e.name + ' ' + e.ref:<24} {g.causality:<10} {'yes' if g.icds else 'no ':<4}  "
                     f"{loops} | {bad}")
    if residual:
        gens = {m.equations[g.residual].name: g for g in r.generators}
        if residual not in gens:
            raise InputError(f"--residual {residual}: not an equation of MSO {n} ({', '.join(gens)})")
        g = gens[residual]
        lines.append(f"computation with {residual} as residual equation (blocks in order):")
        for xs, b in g.order:
            eqs = [m.equations[i] for i in b]
            tag = "  LOOP" if len(b) > 1 else ""
            how = ""
            if len(b) == 1 and eqs[0].diff:
                how = "  (integrate)" if xs[0] == eqs[0].diff[0] else "  (differentiate)"
            lines.append(f"  {', '.join(xs)} := {'; '.join(f'{e.name}: {e.text}' for e in eqs)}{how}{tag}")
        lines.append(f"  residual: {m.equations[g.residual].text}")
    return lines


def _to_json(d: Design) -> dict:
    m = d.model
    name = [e.name for e in m.equations]
    return {
        "sensors": list(m.sensors), "faults": list(m.faults), "options": m.options,
        "equations": [{"name": e.name, "ref": e.ref, "component": e.component, "text": e.text,
                       "unknowns": list(e.unknowns), "known": list(e.known), "faults": list(e.faults),
                       "diff": list(e.diff) if e.diff else None} for e in m.equations],
        "msos": [{"number": r.number, "size": r.size, "equations": list(r.equations),
                  "faults": list(r.faults), "sensors": list(r.sensors),
                  "sweep": [{"residual": name[g.residual], "causality": g.causality, "icds": g.icds,
                             "loops": [{"variables": list(xs), "equations": [name[i] for i in b]}
                                       for xs, b in g.loops],
                             "not_unique": [[name[i], x] for i, x in g.not_unique]}
                            for g in r.generators]} for r in d.msos],
        "isolability": {"faults": list(m.faults), "not_isolable": d.isolability},
        "detectable": list(d.detectable),
        "loops": [{"variables": list(lp.variables), "equations": list(lp.equations),
                   "where": [list(w) for w in lp.where]} for lp in d.loops],
    }


def plot(d: Design, out: str, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = d.model
    fs = m.faults
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [1.6, 1]})
    k = [r.number for r in d.msos]
    a1.bar(k, [r.size for r in d.msos], color="0.75", label="equations in the MSO")
    a1.bar(k, [sum(g.integral_no_loop for g in r.generators) for r in d.msos], color="0.45",
           label="integral, loop-free residual equations")
    a1.bar(k, [len(r.icds_residuals(m)) for r in d.msos], color="k",
           label="ICDS-feasible (every step unique besides)")
    a1.set_xlabel("MSO")
    a1.set_ylabel("equations")
    a1.set_title(f"{len(d.msos)} MSOs, {d.candidates} candidate residual generators")
    a1.legend(loc="upper left", fontsize=8)
    im = [[1.0 if d.isolability[i][j] else 0.0 for j in range(len(fs))] for i in range(len(fs))]
    a2.imshow(im, cmap="Greys", vmin=0, vmax=1.4)
    a2.set_xticks(range(len(fs)), fs, rotation=60, ha="right", fontsize=8)
    a2.set_yticks(range(len(fs)), fs, fontsize=8)
    a2.set_title("isolability: dark = row not isolable from column")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    from .formats.registry import check_output

    if args.residual and args.mso is None:
        raise InputError("--residual needs --mso N")
    if args.plot:
        check_output(args.plot, (".png", ".pdf", ".svg"), "--plot")
    if args.json:
        check_output(args.json, (".json",), "--json")
    t0 = time.perf_counter()
    m = _build(args)
    d = design(m)
    dt = time.perf_counter() - t0
    what = f"system {args.system}" if args.system else "sensors"
    out = [f"{what}: {', '.join(m.sensors)}", f"faults: {', '.join(m.faults)}",
           f"model: {len(m.equations)} equations ({len(m.sensors)} sensor equations), "
           f"{len(m.unknowns)} unknowns; variant {args.variant}: {_describe(m.options)}",
           f"MSOs: {len(d.msos)} (sizes {min((r.size for r in d.msos), default=0)}.."
           f"{max((r.size for r in d.msos), default=0)}), {d.candidates} candidate residual generators, "
           f"{d.integral_no_loop} MSOs with an integral, loop-free residual equation, "
           f"{d.icds_feasible} with an ICDS-feasible one (every step unique besides) ({dt:.2f} s)"]
    if args.mso is not None:
        out += _mso_detail(d, args.mso, args.residual)
    else:
        out += _table(d)
        undet = [f for f in m.faults if f not in d.detectable]
        out.append(f"not detectable: {', '.join(undet)}" if undet else "every fault is detectable")
        out += _isolability(d)
        out += _loops(d)
    if args.check_toolbox:
        from .structure.toolbox import compare

        c = compare(m, [frozenset(m.index(e) for e in r.equations) for r in d.msos])
        out.append(f"Fault Diagnosis Toolbox: {c['msos_toolbox']} MSOs, "
                   f"{'the same sets' if c['same_msos'] else 'DIFFERENT sets'}; causality sweep "
                   f"differs in {c['sweep_differ']} of {c['sweep_cells']} generators")
    sys.stdout.write("\n".join(out) + "\n")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(_to_json(d), fh, indent=1)
    if args.plot:
        plot(d, args.plot, f"hybridiag design: {', '.join(m.sensors)}")
        print(f"figure: {args.plot}")
    return 1 if args.check_toolbox and not (c["same_msos"] and c["sweep_differ"] == 0) else 0
