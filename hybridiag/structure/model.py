"""The structural model of the truck (thesis 4.1.1, 4.5, 5.1-5.2), as data.

Every equation of the diagnosis model that the simulator and the C core implement, with
the unknowns, known signals and faults it contains, the thesis equation (or appendix
section) it comes from, and, for a differential constraint ``d/dt x = x_dot``, which is the
state and which its derivative (5.2). As in the thesis's diagnosis model, the clutch is
engaged and a gear is selected (the C tests are invalid otherwise, 4.6.2).

Names follow the vocabulary (hybridiag/signals.py): true values are ``w_gb``, ``U_b``, ...;
``Uf_em`` is the filtered voltage U~_em of (2.23); a derivative is ``d_<state>``.

The modelling choices that move the MSO counts are options of :func:`build`
(docs/structure.md explains each):

- ``u_gb_unknown`` (default True): u_gb = f(gear) is an equation with its own unknown u_gb,
  as every residual-generator list of 4.6 and App. B writes it. False: u_gb is a known
  signal (a table lookup of the known gear).
- ``T_gbl_speed`` (default ``"w_e"``, A.3.8): the speed the gearbox idle-loss map reads;
  ``"w_mj"`` is the gearbox input shaft, the same value with the clutch engaged.
- ``em_form`` (default ``"split"``): the EM as (4.10a) I_em = (U~_em - w_em k_i)/R_em,
  (B.1) T_em = k_a I_em and the power balance I_b U_b = I_em U~_em (4.10b), the form
  the residual generators of 4.6 and App. B use. ``"literal"`` is A.3.4 as printed:
  T_em = (U~_em k_a - w_em k_a k_i)/R_em, I_em = T_em/k_a, I_b = I_em U~_em/U_b.
- ``engine_speed`` (default ``"w_e"``, A.3.2): the speed the engine's friction and fuel
  maps (2.37), (2.29) read; ``"w_mj"`` is the joint speed, the same value with the clutch
  engaged.
- ``filter_ode`` (default True): U~_em = U_em/(tau_em s + 1) as a state equation plus its
  differential constraint; False: one (static) equation between U_em and U~_em.
- ``clutch_direct`` (default False): the engaged clutch as (2.41) w_c = w_e and A.3.7
  w_c = w_mj with the clutch speed w_c its own unknown; True: one equation w_e = w_mj,
  as the lists of B.2-B.5 write it.
- ``fuel_ode`` (default True): the fuel flow (2.29) and its integral (2.30) as two
  equations with d/dt m_f_r = d_m_f_r; False: one equation m_f_r = integral of
  ice_ctrl w_e/(4 pi q_LHV), the integration fixed as (5.9) says the MCDS does.

:data:`VARIANTS` names the combinations docs/structure.md reports ("thesis-ch5" gives
chapter 5's 79 MSOs, 2162 candidate residual generators and 74 MSOs with an integral,
loop-free residual equation for DS2's sensors, but not Table 4.4-4.8's signatures).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..errors import InputError
from ..signals import SENSORS

# Control signals and known inputs the diagnosis model reads (4.6, App. B).
KNOWN_INPUTS: tuple[str, ...] = ("U_em_ctrl", "ice_ctrl", "T_b_ctrl", "gear", "alpha")

# Sensor -> the true (unknown) variable it measures (4.5).
SENSOR_OF: dict[str, str] = {
    "w_gb_sens": "w_gb", "w_e_sens": "w_e", "w_em_sens": "w_em", "w_w_sens": "w_w",
    "I_b_sens": "I_b", "I_em_sens": "I_em", "U_em_sens": "U_em", "T_em_sens": "T_em",
    "U_b_sens_a": "U_b", "U_b_sens_b": "U_b",
}

# The sensor faults the vocabulary names (4.4, Table 4.1, 4.6.3).
SENSOR_FAULT: dict[str, str] = {
    "U_em_sens": "f_em_U_sens", "U_b_sens_a": "f_b_U_sens_a",
    "U_b_sens_b": "f_b_U_sens_b", "w_gb_sens": "f_gb_w_sens",
}

# The component faults (4.3a)-(4.3d), in the vocabulary's order.
COMPONENT_FAULTS: tuple[str, ...] = ("f_em_ka", "f_em_R", "f_pe", "f_b_sc")

# Each system's own sensors and monitored faults (4.5, 4.6; the system declarations, hybridiag/data/systems/).
SYSTEM_SENSORS: dict[str, tuple[str, ...]] = {
    "ds1": ("w_gb_sens", "I_b_sens", "I_em_sens", "U_em_sens", "T_em_sens"),
    "ds2": ("w_e_sens", "w_gb_sens", "I_b_sens", "I_em_sens", "U_em_sens"),
    "ds3": ("w_gb_sens", "U_b_sens_a", "U_b_sens_b"),
    "ds2i": ("w_e_sens", "w_gb_sens", "I_b_sens", "I_em_sens", "U_em_sens"),  # ICDS (5.3)
}
SYSTEM_FAULTS: dict[str, tuple[str, ...]] = {
    "ds1": COMPONENT_FAULTS + ("f_em_U_sens",),
    "ds2": COMPONENT_FAULTS + ("f_em_U_sens",),
    "ds3": COMPONENT_FAULTS + ("f_b_U_sens_a", "f_b_U_sens_b", "f_gb_w_sens"),
    "ds2i": COMPONENT_FAULTS + ("f_em_U_sens",),
}


@dataclass(frozen=True)
class Equation:
    """One model equation: its name, thesis reference, and what it contains.

    ``unknowns`` lists every unknown in the equation; ``diff`` is ``(x, x_dot)`` for a
    differential constraint d/dt x = x_dot; ``not_unique`` the unknowns it cannot be solved
    for uniquely (a square, a saturation, a flat table, a division by a signal that
    can be zero), which is what 5.3.1's "globally invertible" rules out.
    """

    name: str
    ref: str
    component: str
    text: str
    unknowns: tuple[str, ...]
    known: tuple[str, ...] = ()
    faults: tuple[str, ...] = ()
    diff: tuple[str, str] | None = None
    not_unique: tuple[str, ...] = ()


@dataclass(frozen=True)
class Model:
    """A structural model: equations (model + sensors), the chosen sensors and faults."""

    equations: tuple[Equation, ...]
    sensors: tuple[str, ...]
    faults: tuple[str, ...]
    options: dict = field(default_factory=dict, compare=False)

    def index(self, name: str) -> int:
        for i, e in enumerate(self.equations):
            if e.name == name:
                return i
        raise InputError(f"no equation '{name}' in the model")

    @property
    def unknowns(self) -> tuple[str, ...]:
        seen: dict[str, None] = {}
        for e in self.equations:
            for x in e.unknowns:
                seen.setdefault(x, None)
        return tuple(seen)


def _E(name, ref, component, text, unknowns, known=(), faults=(), diff=None, not_unique=()):
    return Equation(name, ref, component, text, tuple(unknowns), tuple(known), tuple(faults),
                    diff, tuple(not_unique))


def model_equations(*, u_gb_unknown: bool = True, T_gbl_speed: str = "w_e",
                    em_form: str = "split", filter_ode: bool = True,
                    engine_speed: str = "w_e", clutch_direct: bool = False,
                    fuel_ode: bool = True) -> list[Equation]:
    """The truck's equations without sensors (clutch engaged, a gear selected)."""
    if T_gbl_speed not in ("w_e", "w_mj"):
        raise InputError(f"T_gbl_speed must be w_e or w_mj, not '{T_gbl_speed}'")
    if engine_speed not in ("w_e", "w_mj"):
        raise InputError(f"engine_speed must be w_e or w_mj, not '{engine_speed}'")
    if em_form not in ("split", "literal"):
        raise InputError(f"em_form must be split or literal, not '{em_form}'")
    ugb = ("u_gb",) if u_gb_unknown else ()
    ugb_k = () if u_gb_unknown else ("gear",)
    eqs: list[Equation] = []
    add = eqs.append

    # Power electronics (4.3c): the delivered voltage, f_pe its fault.
    add(_E("pe", "(4.3c)", "power electronics", "U_em = U_em_ctrl", ["U_em"], ["U_em_ctrl"], ["f_pe"]))

    # Electric machine, electricmotor_quasistatic2 (2.22)-(2.26), A.3.4.
    if filter_ode:
        add(_E("em_filt", "(2.23)", "electric machine", "d_Uf_em = (U_em - Uf_em)/tau_em",
               ["d_Uf_em", "U_em", "Uf_em"]))
        add(_E("em_filt_d", "(5.2)", "electric machine", "d/dt Uf_em = d_Uf_em",
               ["Uf_em", "d_Uf_em"], diff=("Uf_em", "d_Uf_em")))
    else:
        add(_E("em_filt", "(2.23)", "electric machine", "Uf_em = U_em/(tau_em s + 1)",
               ["Uf_em", "U_em"]))
    if em_form == "split":
        add(_E("em_I", "(4.10a)", "electric machine", "I_em = (Uf_em - w_em k_i)/R_em",
               ["I_em", "Uf_em", "w_em"], faults=["f_em_R"]))
        add(_E("em_T", "(B.1)", "electric machine", "T_em = k_a I_em",
               ["T_em", "I_em"], faults=["f_em_ka"]))
        add(_E("em_P", "(4.10b)", "electric machine", "I_b U_b = I_em Uf_em",
               ["I_b", "U_b", "I_em", "Uf_em"]))
    else:
        add(_E("em_T", "A.3.4", "electric machine", "T_em = (Uf_em k_a - w_em k_a k_i)/R_em",
               ["T_em", "Uf_em", "w_em"], faults=["f_em_ka", "f_em_R"]))
        add(_E("em_I", "A.3.4", "electric machine", "I_em = T_em/k_a",
               ["I_em", "T_em"], faults=["f_em_ka"]))
        add(_E("em_P", "A.3.4", "electric machine", "I_b = I_em Uf_em/U_b",
               ["I_b", "U_b", "I_em", "Uf_em"], not_unique=["U_b", "Uf_em", "I_em"]))

    # Battery, buffer_simple2 (2.8)-(2.9), A.3.3; f_b_sc by (4.3d).
    add(_E("bat_U", "(2.8)", "battery", "U_b = n U_oc - n R_b I_b",
           ["U_b", "U_oc", "I_b"], faults=["f_b_sc"]))
    add(_E("bat_oc", "Fig 2.4", "battery", "U_oc = f(SoC)", ["U_oc", "soc"], not_unique=["soc"]))
    add(_E("bat_soc", "(2.9)", "battery", "d_soc = -I_b/Q_b", ["d_soc", "I_b"]))
    add(_E("bat_soc_d", "(5.2)", "battery", "d/dt soc = d_soc", ["soc", "d_soc"], diff=("soc", "d_soc")))

    # Engine, engine_scalable1 (2.34)-(2.37), A.3.2; fuel tank (2.29)-(2.30), A.3.1.
    add(_E("ice_T", "(2.35)", "engine",
           "T_e = (ice_ctrl 4 eta_ei/(N_cyl pi S B^2) - p_me0f - p_me0g) N_cyl S B^2/16",
           ["T_e", "p_me0f"], ["ice_ctrl"]))
    we = engine_speed
    add(_E("ice_pme", "(2.37)", "engine", f"p_me0f = k1 (k2 + k3 S^2 {we}^2) Pi_bl sqrt(k4/B)",
           ["p_me0f", we], not_unique=[we]))
    if fuel_ode:
        add(_E("ice_mf", "(2.29)", "engine", f"d_m_f_r = ice_ctrl {we}/(4 pi q_LHV)",
               ["d_m_f_r", we], ["ice_ctrl"], not_unique=[we]))
        add(_E("fuel_d", "(2.30)", "fuel tank", "d/dt m_f_r = d_m_f_r",
               ["m_f_r", "d_m_f_r"], diff=("m_f_r", "d_m_f_r")))
    else:
        add(_E("ice_mf", "(2.29)-(2.30), (5.9)", "engine",
               f"m_f_r = integral of ice_ctrl {we}/(4 pi q_LHV)", ["m_f_r", we], ["ice_ctrl"],
               not_unique=[we]))

    # Clutch, engaged (2.39)-(2.41), A.3.6.
    add(_E("cl_T", "(2.40)", "clutch", "T_c = T_e", ["T_c", "T_e"]))
    if clutch_direct:
        add(_E("cl_w", "B.2-B.5", "clutch", "w_e = w_mj", ["w_e", "w_mj"]))
    else:
        add(_E("cl_w", "(2.41)", "clutch", "w_c = w_e", ["w_c", "w_e"]))

    # Mechanical joint (2.42)-(2.43), A.3.7.
    add(_E("mj_T", "(2.42)", "mechanical joint", "T_mj = u_em T_em + T_c", ["T_mj", "T_em", "T_c"]))
    add(_E("mj_J", "(2.43)", "mechanical joint", "J_mj = J_em u_em^2 + J_c + J_e", ["J_mj"]))
    add(_E("mj_wem", "A.3.7", "mechanical joint", "w_em = u_em w_mj", ["w_em", "w_mj"]))
    if not clutch_direct:
        add(_E("mj_wc", "A.3.7", "mechanical joint", "w_c = w_mj", ["w_c", "w_mj"]))

    # Gearbox, gearbox_manual1 (2.44)-(2.45), A.3.8.
    if u_gb_unknown:
        add(_E("gb_u", "A.3.8", "gearbox", "u_gb = f(gear)", ["u_gb"], ["gear"]))
    add(_E("gb_J", "A.3.8", "gearbox", "J_gb = f(gear)", ["J_gb"], ["gear"]))
    add(_E("gb_eta", "(4.6)", "gearbox", "eta_gb = eta_pos if T_mj > T_gbl else eta_neg",
           ["eta_gb", "T_mj", "T_gbl"], not_unique=["T_mj", "T_gbl"]))
    add(_E("gb_l", "(2.44)", "gearbox", f"T_gbl = f(gear, {T_gbl_speed})",
           ["T_gbl", T_gbl_speed], ["gear"]))
    add(_E("gb_T", "(2.44)", "gearbox", "T_gb = (T_mj - T_gbl) eta_gb u_gb",
           ["T_gb", "T_mj", "T_gbl", "eta_gb", *ugb], ugb_k, not_unique=["eta_gb", *ugb]))
    add(_E("gb_Jtot", "(4.6)", "gearbox", "J_tot = (J_gb + J_mj) u_gb^2",
           ["J_tot", "J_gb", "J_mj", *ugb], ugb_k))
    add(_E("gb_w", "(2.45)", "gearbox", "w_mj = u_gb w_gb", ["w_mj", "w_gb", *ugb], ugb_k,
           not_unique=ugb))  # u_gb = w_mj/w_gb: no ratio at standstill

    # Chassis, chassis_simple4 (2.51)-(2.60), A.3.9.
    add(_E("ch_mv", "A.3.9", "chassis", "m_v = m_v0 - m_f_r", ["m_v", "m_f_r"]))
    add(_E("ch_Td", "(2.53)", "chassis", "T_d = rho C_d A_f w_w^2 r_w^3/2", ["T_d", "w_w"],
           not_unique=["w_w"]))
    add(_E("ch_Tr", "(2.52)", "chassis", "T_r = sat(1000 w_w, m_v g C_r r_w)", ["T_r", "m_v", "w_w"],
           not_unique=["m_v", "w_w"]))
    add(_E("ch_Tg", "(2.54)", "chassis", "T_g = m_v g r_w sin(alpha)", ["T_g", "m_v"], ["alpha"],
           not_unique=["m_v"]))
    add(_E("ch_Tb", "A.3.9", "chassis", "T_b = T_b_ctrl", ["T_b"], ["T_b_ctrl"]))
    add(_E("ch_Tnet", "(2.55)", "chassis", "T_net = T_gb u_f - T_d - T_b - T_r - T_g",
           ["T_net", "T_gb", "T_d", "T_b", "T_r", "T_g"]))
    add(_E("ch_dw", "(5.10)", "chassis", "d_w_w = T_net/(J_tot u_f^2 + m_v r_w^2)",
           ["d_w_w", "T_net", "J_tot", "m_v"], not_unique=["J_tot", "m_v"]))
    add(_E("ch_dw_d", "(5.2)", "chassis", "d/dt w_w = d_w_w", ["w_w", "d_w_w"], diff=("w_w", "d_w_w")))
    add(_E("ch_w", "(5.12)", "chassis", "w_w = w_gb/u_f", ["w_w", "w_gb"]))
    return eqs


# Named combinations of the options above (docs/structure.md, "Counts").
VARIANTS: dict[str, dict] = {
    # the residual generators' forms of 4.6 and App. B: Tables 4.4/4.6/4.8 exactly
    "default": {},
    # A.3.4's EM as printed, the gearbox loss map on its own input shaft, and the forms
    # the lists of 4.6/App. B write (one equation for the filter, for w_e = w_mj, for the
    # fuel integral (5.9)): 79 / 2162 / 74 for DS2's sensors as 5.4.1, DS1 50 (not 65),
    # and DS1 T3, DS2 T2, DS3 T2 react to f_em_ka against Tables 4.4/4.6/4.8
    "thesis-ch5": {"em_form": "literal", "T_gbl_speed": "w_mj", "filter_ode": False,
                   "clutch_direct": True, "fuel_ode": False},
}


def sensor_equation(sensor: str, fault: str | None) -> Equation:
    """y = y* (+ f_sens) (4.4)-(4.5); the noise is no part of the structure."""
    x = SENSOR_OF[sensor]
    text = f"{sensor} = {x}" + (f" + {fault}" if fault else "")
    ref = "(5.11)" if sensor == "w_gb_sens" else ("(4.4)" if fault else "(4.5)")
    return _E(f"s_{sensor}", ref, "sensor", text, [x], [sensor], [fault] if fault else [])


def check_sensors(sensors) -> tuple[str, ...]:
    """The sensor names, checked against the vocabulary (one-line error otherwise)."""
    out: list[str] = []
    for s in sensors:
        s = s.strip()
        if not s:
            continue
        if s not in SENSOR_OF:
            known = ", ".join(SENSORS)
            raise InputError(f"unknown sensor '{s}' (choose from {known})")
        if s in out:
            raise InputError(f"sensor '{s}' given twice")
        out.append(s)
    if not out:
        raise InputError("no sensors given")
    return tuple(out)


def build(sensors, faults=None, **options) -> Model:
    """The model with these sensors. ``faults``: the monitored faults (default: the four
    component faults plus the vocabulary's fault of each chosen sensor that has one).
    A sensor fault not monitored is left out of its sensor equation, as 4.5.1 does."""
    sensors = check_sensors(sensors)
    if faults is None:
        faults = COMPONENT_FAULTS + tuple(SENSOR_FAULT[s] for s in sensors if s in SENSOR_FAULT)
    faults = tuple(faults)
    eqs = []
    for e in model_equations(**options):
        kept = tuple(f for f in e.faults if f in faults)
        eqs.append(e if kept == e.faults else Equation(**{**e.__dict__, "faults": kept}))
    for s in sensors:
        f = SENSOR_FAULT.get(s)
        eqs.append(sensor_equation(s, f if f in faults else None))
    return Model(tuple(eqs), sensors, faults, dict(options))


def build_system(system: str, **options) -> Model:
    """The model with a thesis system's own sensors and monitored faults."""
    if system not in SYSTEM_SENSORS:
        raise InputError(f"unknown system '{system}' (choose from {', '.join(SYSTEM_SENSORS)})")
    return build(SYSTEM_SENSORS[system], SYSTEM_FAULTS[system], **options)
