"""Electric machines behind one small interface, so that the chapter 6 map-based
machine (params em.model = 3) can plug in without touching the drivetrain.

A machine provides
- ``u_em`` (ratio EM : joint), ``J_em`` (rotor inertia, kg m^2);
- ``controller()`` -> ``ctrl(T_em_req, w_em_sens) -> u_ctrl``: the local controller,
  nominal parameters, run once per 80 Hz sample; ``u_ctrl`` is published as ``U_em_ctrl``;
- ``initial_state(T_em_req, w_em)``: the steady state that delivers T_em_req;
- ``plant(f_em_ka, f_em_R, f_pe, dt, f_em_k)`` -> ``step(x, u_ctrl, w_em, U_b, T_em_req) -> (x_next, U_em,
  I_em, T_em, P_el, P_cu, P_k)``: outputs at the current instant from the state x
  (sample convention of docs/model.md) and the state one step dt later; ``P_el`` is the
  electrical power taken from the DC link, ``P_cu`` and ``P_k`` the losses, with
  ``P_el = T_em w_em + P_cu + P_k``. ``U_b`` is the battery voltage of the previous
  step (the map-based machine's torque limits and losses depend on it, (3.1)-(3.2); the
  DC machine ignores it, and T_em_req, which the map machine takes as its input,
  Fig 6.2). A new closure is built whenever a fault starts, so the hot
  loop never looks up an attribute.
"""

from __future__ import annotations

import math

from hybridiag.errors import ParameterError


class DCMachine:
    """``electricmotor_quasistatic2`` (2.22)-(2.26) with the corrected limits (A.2)-(A.3).

    State x = U~_em, the filtered voltage (2.22). Current by (2.25)/(4.10a):
    I_em = (U~_em - k_i w_em)/R_em (THESIS_MAP: (2.24) has the opposite sign).
    """

    def __init__(self, p: dict):
        em = p["em"]
        self.R = float(em["R_em"])
        self.ka = float(em["k_a"])
        self.ki = float(em["k_i"])
        self.tau = float(em["tau_em"])
        self.P_max = float(em["P_em_max"])
        self.w_min = float(em["w_em_min"])
        self.w_fade = float(em["w_regen_fade"])
        self.u_em = float(em["u_em"])
        self.J_em = float(em["J_em"])

    def controller(self):
        R, ka, ki, P_max, w_min = self.R, self.ka, self.ki, self.P_max, self.w_min
        w_fade = self.w_fade
        c_lim = ka * ki / R

        def ctrl(T_em_req: float, w: float) -> float:
            if T_em_req < 0.0 and w < w_fade:
                # regeneration fades out towards standstill (thesis silent): a machine
                # that kept braking at zero speed would drive the truck backwards
                T_em_req = T_em_req * w / w_fade if w > 0.0 else 0.0
            wg = w if w > 0.0 else -w
            if wg < w_min:
                wg = w_min  # guard of (A.2)-(A.3) at standstill (THESIS_MAP)
            U_up = (P_max + c_lim * w * w) * R / (ki * wg)  # (A.2), U_lo = -U_up (A.3)
            U = T_em_req * R / ka + ki * w  # U_unlimit with k_i w (THESIS_MAP)
            if U >= U_up:
                return U_up
            if U < -U_up:
                return -U_up
            return U

        return ctrl

    def initial_state(self, T_em_req: float, w_em: float) -> float:
        return self.controller()(T_em_req, w_em)

    def plant(self, f_em_ka: float, f_em_R: float, f_pe: float, dt: float, f_em_k: float = 0.0):
        if f_em_k != 0.0:
            raise ParameterError("f_em_k is a fault of the map machine (6.2a); "
                                 "the DC machine has f_em_ka (4.3a)")
        ka = (1.0 + f_em_ka) * self.ka  # (4.3a)
        R = (1.0 + f_em_R) * self.R  # (4.3b)
        pe = 1.0 + f_pe  # (4.3c) on the delivered voltage
        ki = self.ki
        a = math.exp(-dt / self.tau)  # exact ZOH lag of (2.22)
        b = 1.0 - a

        def step(x: float, u_ctrl: float, w_em: float, U_b: float, T_req: float = 0.0):
            U = pe * u_ctrl
            I = (x - ki * w_em) / R  # (2.25)
            T = ka * I  # (2.23)
            return (a * x + b * U, U, I, T, I * x, R * I * I, (ki - ka) * I * w_em)

        return step


MACHINES = {"dc": 1, "map": 3}  # --machine NAME -> params em.model


def with_machine(p: dict, machine: str | None) -> dict:
    """Parameters for the machine named ``dc`` (em.model 1, chapters 4-5) or ``map``
    (em.model 3, chapter 6): a copy whose em.model, u_em and J_em are the chosen
    machine's (the EMS and the drivetrain read them there). None or 'dc' with a
    model-1 file returns p itself."""
    if machine is None:
        return p
    if machine not in MACHINES:
        raise ParameterError(f"unknown machine '{machine}' (valid: {', '.join(MACHINES)})")
    model = MACHINES[machine]
    if int(p["em"].get("model", 1)) == model:
        return p
    q = dict(p)
    em = dict(p["em"])
    em["model"] = model
    if model == 3:
        em["u_em"] = float(p["em_map"]["u_em"])
        em["J_em"] = float(p["em_map"]["J_em"])
    q["em"] = em
    return q


def make_machine(p: dict):
    """The machine named by params em.model (1 = electricmotor_quasistatic2, 3 = map-based
    PMSM of 3.5.2 with the fault model of 6.2)."""
    model = int(p["em"].get("model", 1))
    if model == 1:
        return DCMachine(p)
    if model == 3:
        from .pmsm import MapMachine

        return MapMachine(p)
    raise ParameterError(f"em.model = {model}: 1 (electricmotor_quasistatic2) or 3 (map-based PMSM)")
