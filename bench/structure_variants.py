#!/usr/bin/env python3
"""Which modelling choices reach the thesis's MSO counts (4.5: 65 for DS1's sensors; 5.4.1:
79 MSOs, 2162 candidate residual generators, 74 ICDS-feasible for DS2's five sensors)?

Sweeps the space docs/structure.md argues from the thesis text, one model at a time:

- the EM block: every subset of the five EM equations the thesis prints that determines
  T_em and I_em -- A.3.4's T_em = (U~_em k_a - w_em k_a k_i)/R_em ("lit", also DS1 T2,
  DS2 T3, B.2), (4.10a) I_em = (U~_em - w_em k_i)/R_em ("a", DS1 T3, B.3, B.5),
  (B.1) T_em = k_a I_em ("B1", also A.3.4's I_em = T_em/k_a), (4.10b) I_b U_b = I_em U~_em
  ("b", DS1 T3, (4.9)) and A.3.4's I_b = T_em U~_em/(k_a U_b) ("PT", DS1 T4's residual);
- u_gb = f(gear) an equation with its own unknown or a known signal;
- the speed (w_e or w_mj) each of the three speed maps reads: T_gb,l (A.3.8), p_me0,f
  (2.37) and the fuel flow (2.29).

The forms of the filter, the clutch and the fuel integral (``filter_ode``, ``clutch_direct``,
``fuel_ode``) change MSO sizes, never the counts (tests/test_structure_model.py), so they
are left at the default here. Per model it prints the counts for DS1, DS2 and DS3 and which
thesis tests (Tables 4.4/4.6/4.8) have no MSO with their sensors and signature. The blocks with
four or five EM equations have hundreds of MSOs: all of it took 13 minutes on a loaded
2-core machine (the two three-equation blocks of docs/structure.md: --em a+B1+b,lit+B1+b,
about 20 s); run it under nice.

usage: nice -n 10 python bench/structure_variants.py [--em a+B1+b,lit+B1+b]
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from hybridiag.structure import analysis, model  # noqa: E402

E = model.Equation
EM_POOL = {
    "lit": E("em_Tlit", "A.3.4", "electric machine", "T_em = (Uf_em k_a - w_em k_a k_i)/R_em",
             ("T_em", "Uf_em", "w_em"), (), ("f_em_ka", "f_em_R")),
    "a": E("em_I", "(4.10a)", "electric machine", "I_em = (Uf_em - w_em k_i)/R_em",
           ("I_em", "Uf_em", "w_em"), (), ("f_em_R",)),
    "B1": E("em_T", "(B.1)", "electric machine", "T_em = k_a I_em", ("T_em", "I_em"), (), ("f_em_ka",)),
    "b": E("em_P", "(4.10b)", "electric machine", "I_b U_b = I_em Uf_em", ("I_b", "U_b", "I_em", "Uf_em")),
    "PT": E("em_PT", "A.3.4", "electric machine", "I_b = T_em Uf_em/(k_a U_b)",
            ("I_b", "U_b", "T_em", "Uf_em"), (), ("f_em_ka",)),
}
SIGS = json.loads((ROOT / "hybridiag" / "data" / "signatures.json").read_text())["systems"]


def build(system: str, em, u_gb_unknown: bool, speeds: tuple[str, str, str]) -> model.Model:
    """A system's model with this EM block, u_gb choice and (T_gb,l, p_me0,f, fuel) speeds."""
    tgl, pme, mf = speeds
    m = model.build_system(system, u_gb_unknown=u_gb_unknown, T_gbl_speed=tgl)
    eqs = []
    for e in m.equations:
        if e.name in ("em_I", "em_T", "em_P"):
            continue
        if e.name == "ice_pme":
            e = E(**{**e.__dict__, "unknowns": ("p_me0f", pme)})
        if e.name == "ice_mf":
            e = E(**{**e.__dict__, "unknowns": ("d_m_f_r", mf)})
        eqs.append(e)
    for k in em:
        x = EM_POOL[k]
        eqs.append(E(**{**x.__dict__, "faults": tuple(f for f in x.faults if f in m.faults)}))
    return model.Model(tuple(eqs), m.sensors, m.faults, {})


def off_tables(m: model.Model, system: str, sets) -> list[str]:
    """Thesis tests with no MSO of this model carrying their sensors and table signature."""
    have = {(frozenset(analysis.sensors_of(m, s)), frozenset(analysis.faults_of(m, s))) for s in sets}
    return [t for t, v in SIGS[system]["tests"].items() if (system, t) != ("ds3", "t7")
            and (frozenset(v["sensors"]), frozenset(v["faults"])) not in have]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--em", help="EM blocks to sweep, e.g. a+B1+b,lit+B1+b (default: every subset)")
    a = ap.parse_args(argv)
    blocks = ([tuple(b.split("+")) for b in a.em.split(",")] if a.em else
              [c for k in range(2, len(EM_POOL) + 1) for c in itertools.combinations(EM_POOL, k)])
    ds1_seen: set[int] = set()
    print("EM block | u_gb | T_gb,l p_me0,f fuel speeds | DS1 MSOs/size | DS2 MSOs/size | DS3 MSOs/size "
          "| tests off Tables 4.4/4.6/4.8")
    for em in blocks:
        for ugb in (True, False):
            ds1 = None
            for speeds in itertools.product(("w_e", "w_mj"), repeat=3):
                row, off = [], []
                for system in ("ds1", "ds2", "ds3"):
                    if system == "ds1" and ds1 is not None:  # no engine-speed sensor: speeds move nothing
                        row.append(ds1[0])
                        off += ds1[1]
                        continue
                    m = build(system, em, ugb, speeds)
                    sets = analysis.msos(m)
                    row.append(f"{len(sets)}/{sum(map(len, sets))}")
                    off += [f"{system} {t}" for t in off_tables(m, system, sets)]
                    if system == "ds1":
                        ds1 = (row[0], [x for x in off if x.startswith("ds1")])
                        ds1_seen.add(len(sets))
                print(f"{'+'.join(em)} | {'unknown' if ugb else 'known'} | {' '.join(speeds)} | "
                      f"{' | '.join(row)} | {', '.join(off) or '-'}", flush=True)
    print(f"DS1 MSO counts seen: {sorted(ds1_seen)}; 65 {'reached' if 65 in ds1_seen else 'never reached'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
