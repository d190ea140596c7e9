#!/usr/bin/env python3
"""Build the chapter 6 PMSM loss map (3.5.2, (3.1)-(3.2)) from a d-q machine model and
write hybridiag/data/pmsm_map.json.

The thesis's map is measured data it does not print. This one is computed from a
surface-magnet synchronous machine with its inverter, so that it has what a measured
map has and (3.17) lacks: field weakening above a voltage-dependent base speed (the
maximum-torque line moves down with U_b, as 3.5.2 says), iron losses that grow with
speed and shrink with the flux, inverter conduction and switching losses linear in the
current, so the efficiency has islands instead of the smooth bowl of (3.17).

Per operating point (T, w, U_b), w the rotor speed (rad/s), T the shaft torque:
  w_e = p w                           electrical speed
  i_q = (T + T_f(w)) / (1.5 p psi)    torque current (T_f friction + windage)
  i_d = 0 while |v| <= v_max, else the least negative i_d with |v| = v_max
        (v_d = R_s i_d - w_e L i_q, v_q = R_s i_q + w_e (L i_d + psi),
         v_max = m U_b / sqrt(3))
  losses = 1.5 R_s |i|^2                                   copper
         + (k_h w_e + k_e w_e^2) (psi_t / psi)^2           iron, psi_t = |psi + L i_dq|
         + T_f(w) w                                        friction, windage
         + 1.5 R_on |i|^2 + (2 sqrt2/pi) V_0 |i| * 1.5     inverter conduction
         + k_sw U_b |i|                                    inverter switching
T_max(w, U_b): the largest torque with |i| <= I_max, |v| <= v_max (field weakening
allowed) and T w <= P_max (the 33 kW rating); T_min the same in generator mode.
All constants are in ``CONST`` below with their reason; the grid is uniform so the C
core indexes it without a search.

usage: python tools/gen_pmsm_map.py [--check]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "hybridiag" / "data" / "pmsm_map.json"

CONST = {
    "p": (4, "pole pairs, common for a traction PMSM of this size"),
    "psi": (0.09, "Wb, magnet flux linkage: no-load base speed ~390 rad/s at 256 V"),
    "L": (0.50e-3, "H, L_d = L_q (surface magnets); psi/L = 180 A < I_max: field weakening to any speed; "
          "full-torque base speed ~170 rad/s at 256 V"),
    "R_s": (0.035, "ohm per phase, chosen so that (3.17) fitted to the map lands near 3.5.4's k, R_em"),
    "I_max": (450.0, "A peak phase current limit: ~215 Nm peak torque"),
    "m": (0.95, "modulation limit of the inverter (fraction of the SVPWM voltage U_b/sqrt3)"),
    "k_h": (0.22, "W s/rad, hysteresis loss per electrical rad/s"),
    "k_e": (2.2e-4, "W s^2/rad^2, eddy-current loss"),
    "c_f1": (0.0025, "Nm s/rad, bearing friction (viscous)"),
    "c_f3": (1.0e-8, "Nm s^3/rad^3, windage"),
    "R_on": (0.004, "ohm, inverter conduction resistance per phase"),
    "V_0": (0.8, "V, inverter conduction threshold (IGBT/diode)"),
    "k_sw": (0.0008, "W/(V A), inverter switching loss per volt and ampere"),
    "P_max": (33000.0, "W, the 33 kW machine of 3.5.1 (rating, both directions)"),
    "w_fade": (40.0, "rad/s: T_min fades linearly to 0 at standstill (one grid step), "
               "so regeneration never drives a stopping truck backwards"),
}
GRID = {
    "T": (-240.0, 20.0, 25),   # Nm: -240 .. 240, EMS requests at most +-200 Nm
    "w": (0.0, 40.0, 20),      # rad/s: 0 .. 760; u_em = 3 puts the EM at 3x the joint speed
    "U_b": (200.0, 30.0, 4),   # V: 200 .. 290 around the 256 V pack
}


def _c(name):
    return CONST[name][0]


def operating_point(T, w, U_b, limit_voltage=True):
    """(loss W, feasible) at shaft torque T, speed w >= 0, battery voltage U_b."""
    p, psi, L, Rs = _c("p"), _c("psi"), _c("L"), _c("R_s")
    we = p * w
    T_f = _c("c_f1") * w + _c("c_f3") * w ** 3
    iq = (T + T_f) / (1.5 * p * psi)
    vmax = _c("m") * U_b / math.sqrt(3.0)

    def vmag(id_):
        vd = Rs * id_ - we * L * iq
        vq = Rs * iq + we * (L * id_ + psi)
        return math.hypot(vd, vq)

    id_ = 0.0
    feasible = True
    if limit_voltage and vmag(0.0) > vmax:
        lo, hi = -psi / L, 0.0  # |v| falls monotonically from i_d = 0 to -psi/L: bisect there
        if vmag(lo) > vmax:
            feasible = False
            id_ = lo
        else:
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if vmag(mid) > vmax:
                    hi = mid
                else:
                    lo = mid
            id_ = lo
    i = math.hypot(id_, iq)
    if i > _c("I_max"):
        feasible = False
    psi_t = math.hypot(psi + L * id_, L * iq)
    loss = (1.5 * Rs * i * i
            + (_c("k_h") * we + _c("k_e") * we * we) * (psi_t / psi) ** 2
            + T_f * w
            + 1.5 * _c("R_on") * i * i + 1.5 * (2.0 * math.sqrt(2.0) / math.pi) * _c("V_0") * i
            + _c("k_sw") * U_b * i)
    return loss, feasible


def torque_limit(w, U_b, sign):
    """Largest |T| in direction sign (+1 motor, -1 generator) that is feasible."""
    lo, hi = 0.0, 400.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        ok = operating_point(sign * mid, w, U_b)[1] and mid * w <= _c("P_max")
        if ok:
            lo = mid
        else:
            hi = mid
    return sign * lo


def axis(name):
    x0, dx, n = GRID[name]
    return [x0 + i * dx for i in range(n)]


def build() -> dict:
    Ts, ws, Us = axis("T"), axis("w"), axis("U_b")
    # losses everywhere on the grid, also beyond the limits (without the voltage limit
    # there, so interpolation next to the limit line stays smooth)
    loss = [[[round(operating_point(T, w, U, limit_voltage=True)[0]
                    if operating_point(T, w, U)[1] else operating_point(T, w, U, limit_voltage=False)[0], 1)
              for T in Ts] for w in ws] for U in Us]
    t_max = [[round(torque_limit(w, U, +1), 2) for w in ws] for U in Us]
    t_min = [[round(torque_limit(w, U, -1) * min(1.0, w / _c("w_fade")), 2) for w in ws] for U in Us]
    return {
        "about": "PMSM + inverter loss map P_em,l(T, w, U_b) (3.1) and torque limits (3.2) of "
                 "chapter 6, computed by tools/gen_pmsm_map.py from a d-q machine model "
                 "(the thesis prints no numbers). Index order: P_loss[U_b][w][T], "
                 "T_max[U_b][w], T_min[U_b][w]. Units: W, Nm, rad/s, V.",
        "constants": {k: {"value": v, "origin": o} for k, (v, o) in CONST.items()},
        "T0": GRID["T"][0], "dT": GRID["T"][1], "nT": GRID["T"][2],
        "w0": GRID["w"][0], "dw": GRID["w"][1], "nw": GRID["w"][2],
        "U0": GRID["U_b"][0], "dU": GRID["U_b"][1], "nU": GRID["U_b"][2],
        "P_loss": loss, "T_max": t_max, "T_min": t_min,
    }


def render(m: dict) -> str:
    return json.dumps(m, indent=1) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="fail if the file differs")
    a = ap.parse_args(argv)
    text = render(build())
    if a.check:
        if not OUT.exists() or OUT.read_text() != text:
            print(f"{OUT} differs from tools/gen_pmsm_map.py", file=sys.stderr)
            return 1
        return 0
    OUT.write_text(text)
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
