"""The thesis's tests as sets of model equations (4.6, App. B), with the residual equation.

Only the equations are declared: which sensors each test reads and which faults it
reacts to are derived from the model (tools/gen_signatures.py), and each set must be an
MSO of its system's model. The sets are read off the substitution chains of 4.6.1-4.6.3
and B.1-B.5; (4.6) is the chain ch_Tnet, gb_T, ch_dw with (5.10) as residual equation.
"""

from __future__ import annotations

# Equations shared by the dynamic tests (4.6): the wheel-speed dynamics and every torque
# and inertia of the driveline except the EM's, which each test gets its own way.
_DRIVELINE = (
    "gb_u", "ice_mf", "fuel_d", "ch_mv", "gb_eta", "mj_T", "cl_T", "gb_Jtot", "gb_J", "mj_J",
    "ch_Td", "ch_Tr", "ch_Tb", "ch_w", "ice_T", "ice_pme", "ch_Tg", "gb_l", "gb_T",
    "ch_Tnet", "ch_dw", "ch_dw_d", "s_w_gb_sens",
)
_W_E_FROM_W_MJ = ("cl_w", "mj_wc")  # omega_e = omega_mj, clutch engaged (B.2-B.5)
_BATTERY = ("bat_U", "bat_oc", "bat_soc", "bat_soc_d")
_FILTER_CTRL = ("em_filt", "em_filt_d", "pe")  # U~_em from U_em,ctrl through tau_em
_W_EM = ("mj_wem", "gb_w")  # w_em = u_em u_gb w_gb

# system -> test -> (equations, residual equation)
TESTS: dict[str, dict[str, tuple[tuple[str, ...], str]]] = {
    "ds1": {
        "t1": (("pe", "s_U_em_sens"), "s_U_em_sens"),
        "t2": (("s_T_em_sens", "em_T", "em_I", *_FILTER_CTRL, *_W_EM, "gb_u", "s_w_gb_sens"),
               "s_T_em_sens"),
        # r = I_b - I_b,sens (4.6.1): I_b from I_b U_b = I_em U~_em and the battery, a loop
        # (a quadratic in I_b) that the C core solves for the plant's root.
        "t3": (("s_I_b_sens", "s_I_em_sens", "em_I", *_W_EM, "gb_u", "s_w_gb_sens", "em_P",
                *_BATTERY), "s_I_b_sens"),
        "t4": (("s_I_b_sens", "s_U_em_sens", "s_T_em_sens", "em_filt", "em_filt_d", "em_T", "em_P",
                *_BATTERY), "em_P"),
    },
    "ds2": {
        "t1": (("pe", "s_U_em_sens"), "s_U_em_sens"),
        "t2": (("s_I_b_sens", "s_I_em_sens", "em_I", *_W_EM, "gb_u", "s_w_gb_sens", "em_P",
                *_BATTERY), "em_P"),  # I_b = I_b,sens in U_b (4.6.2)
        "t3": ((*_DRIVELINE, "s_w_e_sens", "em_T", "em_I", *_FILTER_CTRL, *_W_EM), "ch_dw"),
        "t4": ((*_DRIVELINE, "s_w_e_sens", "em_T", "em_P", "em_filt", "em_filt_d", "s_U_em_sens",
                *_BATTERY, "s_I_b_sens"), "ch_dw"),
    },
    "ds3": {
        "t1": (("s_U_b_sens_a", "s_U_b_sens_b"), "s_U_b_sens_a"),
        "t2": (("s_U_b_sens_b", *_BATTERY, "em_P", "em_I", *_FILTER_CTRL, *_W_EM, "gb_u",
                "s_w_gb_sens"), "bat_U"),  # r = U_b,sens,b - U_b (4.6.3)
        "t3": ((*_DRIVELINE, *_W_E_FROM_W_MJ, "em_T", "em_I", *_FILTER_CTRL, *_W_EM), "ch_dw"),
        "t4": ((*_DRIVELINE, *_W_E_FROM_W_MJ, "em_T", "em_I", "em_P", *_BATTERY, *_W_EM,
                "s_U_b_sens_a"), "ch_dw"),
        "t5": ((*_DRIVELINE, *_W_E_FROM_W_MJ, "em_T", "em_P", *_FILTER_CTRL, *_BATTERY, "gb_w",
                "s_U_b_sens_b"), "ch_dw"),
        # B.5: the speeds come from the EM; the driveline's own w_gb sensor is not used.
        "t6": (tuple(e for e in _DRIVELINE if e != "s_w_gb_sens") + (
            *_W_E_FROM_W_MJ, "em_T", "em_I", "em_P", *_FILTER_CTRL, *_BATTERY, *_W_EM,
            "s_U_b_sens_b"), "ch_dw"),
    },
}
# Beyond the thesis: DS3 Test 7 is Test 6's MSO with (2.8) as residual equation, a
# generator in integral causality (docs/structure.md, "DS3 Test 7").
TESTS["ds3"]["t7"] = (TESTS["ds3"]["t6"][0], "bat_U")

# The ICDS of 5.4.1: DS2 Tests 3 and 4 with (5.11) w_gb = w_gb,sens as residual equation.
ICDS_RESIDUAL = "s_w_gb_sens"
TESTS["ds2i"] = {
    **{t: TESTS["ds2"][t] for t in ("t1", "t2")},
    **{t: (TESTS["ds2"][t][0], ICDS_RESIDUAL) for t in ("t3", "t4")},
}

# The tests each thesis table (4.4, 4.6, 4.8) holds; any other test is the project's own.
THESIS_TESTS: dict[str, tuple[str, ...]] = {s: tuple(t for t in TESTS[s] if (s, t) != ("ds3", "t7"))
                                            for s in TESTS}
