"""The map-based PMSM of chapter 6 (3.5.2, A.3.5) with the fault model of 6.2.

Fault-free behaviour is the loss map (3.1) and the torque limits (3.2) of
``hybridiag/data/pmsm_map.json`` (built by tools/gen_pmsm_map.py); the faults act
through ``electricmotor_quasistatic3`` (3.12)-(3.17):

  U_ctrl   = (T_req/k0 + c_f w/k0) R0 + k0 w                         (6.6)
  DT_em    = k/R (U_em - k w) - k0/R0 (U_ctrl - k0 w)                (6.5)
             with k = k0(1+f_em_k), R = R0(1+f_em_R), U_em = U_ctrl(1+f_pe)  (6.2)
  T_lim    = min(max(T_min, T_req + DT_em), T_max)                   (3.2), (6.4)
  T_em     = T_lim through 1/(tau s + 1), exact ZOH                  (3.3)
  DP_em,l  = (R/k^2 - R0/k0^2)(T_em + c_f w)^2                        (6.9)
  P_em,e   = T_em w + P_map(T_em, w, U_b) + DP_em,l                  (3.4)-(3.5), (6.8)

The ECU's observers (csrc/hd_ekf.c) evaluate the very same table with the very same
trilinear interpolation (clamped at the grid's edges), so the fault-free map is
exact in the ECU: the map is the machine, as in the thesis.
"""

from __future__ import annotations

import json
import math
from functools import lru_cache
from importlib import resources

from hybridiag.errors import ParameterError

MAP_FILE = "pmsm_map.json"


@lru_cache(maxsize=4)
def load_map(name: str = MAP_FILE) -> dict:
    """The shipped loss map as a dict (grids, P_loss[U][w][T], T_max[U][w], T_min[U][w])."""
    path = resources.files("hybridiag") / "data" / name
    try:
        m = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise ParameterError(f"cannot read the PMSM map {name}: {e}") from None
    for key in ("T0", "dT", "nT", "w0", "dw", "nw", "U0", "dU", "nU", "P_loss", "T_max", "T_min"):
        if key not in m:
            raise ParameterError(f"PMSM map {name} lacks '{key}'")
    return m


def _cell(x: float, x0: float, dx: float, n: int) -> tuple[int, float]:
    """Index i (0 .. n-2) and fraction (0 .. 1) of x on a uniform grid, clamped."""
    u = (x - x0) / dx
    if u <= 0.0:
        return 0, 0.0
    if u >= n - 1:
        return n - 2, 1.0
    i = int(math.floor(u))
    return i, u - i


class PMSMMap:
    """Trilinear P_loss(T, w, U_b) and bilinear T_max/T_min(w, U_b); w taken as |w|."""

    def __init__(self, m: dict):
        self.T0, self.dT, self.nT = float(m["T0"]), float(m["dT"]), int(m["nT"])
        self.w0, self.dw, self.nw = float(m["w0"]), float(m["dw"]), int(m["nw"])
        self.U0, self.dU, self.nU = float(m["U0"]), float(m["dU"]), int(m["nU"])
        self.P = [float(v) for plane in m["P_loss"] for row in plane for v in row]
        self.Tmax = [float(v) for row in m["T_max"] for v in row]
        self.Tmin = [float(v) for row in m["T_min"] for v in row]
        if len(self.P) != self.nT * self.nw * self.nU or len(self.Tmax) != self.nw * self.nU \
                or len(self.Tmin) != self.nw * self.nU:
            raise ParameterError("PMSM map: table sizes do not match the grids")

    def limits(self, w: float, U_b: float) -> tuple[float, float]:
        iw, fw = _cell(abs(w), self.w0, self.dw, self.nw)
        iu, fu = _cell(U_b, self.U0, self.dU, self.nU)
        nw = self.nw
        out = []
        for tab in (self.Tmin, self.Tmax):
            a = tab[iu * nw + iw] + fw * (tab[iu * nw + iw + 1] - tab[iu * nw + iw])
            b = tab[(iu + 1) * nw + iw] + fw * (tab[(iu + 1) * nw + iw + 1] - tab[(iu + 1) * nw + iw])
            out.append(a + fu * (b - a))
        return out[0], out[1]

    def loss(self, T: float, w: float, U_b: float) -> float:
        it, ft = _cell(T, self.T0, self.dT, self.nT)
        iw, fw = _cell(abs(w), self.w0, self.dw, self.nw)
        iu, fu = _cell(U_b, self.U0, self.dU, self.nU)
        nT, nw, P = self.nT, self.nw, self.P
        acc = []
        for u in (iu, iu + 1):
            base = (u * nw + iw) * nT + it
            p00, p01 = P[base], P[base + 1]
            p10, p11 = P[base + nT], P[base + nT + 1]
            a = p00 + ft * (p01 - p00)
            b = p10 + ft * (p11 - p10)
            acc.append(a + fw * (b - a))
        return acc[0] + fu * (acc[1] - acc[0])


class MapMachine:
    """Map-based PMSM (em.model = 3), the interface of sim/machines.py.

    State x = T_em, the delivered torque (3.3). ``u_ctrl`` is U_em,ctrl of (6.6) from
    the measured speed (what the bus carries as U_em_ctrl); the machine itself, like
    Fig 6.2, takes T_em_req and the true speed.
    """

    def __init__(self, p: dict):
        em = p["em_map"]
        self.k0 = float(em["k"])
        self.R0 = float(em["R_em"])
        self.c_f = float(em["c_f"])
        self.tau = float(em["tau_em"])
        self.u_em = float(em["u_em"])
        self.J_em = float(em["J_em"])
        self.map = PMSMMap(load_map(str(em.get("map_file", MAP_FILE))))

    def controller(self):
        k0, R0, c_f = self.k0, self.R0, self.c_f

        def ctrl(T_em_req: float, w: float) -> float:
            return (T_em_req / k0 + c_f * w / k0) * R0 + k0 * w  # (6.6)

        return ctrl

    def initial_state(self, T_em_req: float, w_em: float) -> float:
        lo, hi = self.map.limits(w_em, 256.0)
        return min(max(lo, T_em_req), hi)

    def plant(self, f_em_ka: float, f_em_R: float, f_pe: float, dt: float, f_em_k: float = 0.0):
        if f_em_ka != 0.0:
            raise ParameterError("f_em_ka is a fault of the DC machine (4.3a); "
                                 "the map machine has f_em_k (6.2a)")
        k0, R0, c_f = self.k0, self.R0, self.c_f
        k = k0 * (1.0 + f_em_k)  # (6.2a)
        R = R0 * (1.0 + f_em_R)  # (6.2b)
        pe = 1.0 + f_pe  # (6.2c)
        gT, g0 = k / R, k0 / R0
        dPc = R / (k * k) - R0 / (k0 * k0)  # (6.9)
        a = math.exp(-dt / self.tau)  # exact ZOH lag of (3.3)
        b = 1.0 - a
        limits, loss = self.map.limits, self.map.loss

        def step(x: float, u_ctrl: float, w_em: float, U_b: float, T_req: float = 0.0):
            U0 = (T_req / k0 + c_f * w_em / k0) * R0 + k0 * w_em  # (6.6), Fig 6.2: true speed
            dT = gT * (pe * U0 - k * w_em) - g0 * (U0 - k0 * w_em)  # (6.5)
            lo, hi = limits(w_em, U_b)
            T_lim = T_req + dT  # (6.4)
            if T_lim < lo:
                T_lim = lo
            elif T_lim > hi:
                T_lim = hi  # (3.2)
            T = x
            s = T + c_f * w_em
            P_l = loss(T, w_em, U_b) + dPc * s * s  # (3.1), (6.8)-(6.9)
            I = s / k  # (3.13)
            return (a * x + b * T_lim, pe * U0, I, T, T * w_em + P_l, P_l, 0.0)

        return step
