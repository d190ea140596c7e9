"""The one signal vocabulary (DESIGN.md, "One vocabulary"), as data.

C struct fields, DBC signal names, DataFrame columns and CLI options all use these
names; modules import them from here instead of retyping them.
"""

from __future__ import annotations

# Sensors (true value + noise + sensor fault, sampled at 80 Hz), Table 4.2.
SENSORS: tuple[str, ...] = (
    "w_gb_sens", "w_e_sens", "w_em_sens", "w_w_sens",
    "I_b_sens", "I_em_sens", "U_em_sens", "T_em_sens",
    "U_b_sens_a", "U_b_sens_b",
)

# What the ECU itself commands (no noise).
CONTROL: tuple[str, ...] = (
    "gear", "clutch_ped", "U_em_ctrl", "T_em_req", "T_e_req", "ice_ctrl", "T_b_ctrl",
)

# Known signals a truck's bus carries besides sensors and controls.
KNOWN: tuple[str, ...] = ("alpha", "soc_ctrl", "m_f_r")

# What the diagnosis core reads, in the order of the C input struct. A NaN in a
# DataFrame column (or a cleared validity bit in C) means "not available at this
# sample" and makes the tests that need the signal invalid.
DIAG_INPUTS: tuple[str, ...] = (
    "gear", "clutch_ped", "U_em_ctrl", "T_em_req", "ice_ctrl", "T_b_ctrl",
    "alpha", "soc_ctrl", "m_f_r",
    "w_gb_sens", "w_e_sens", "w_em_sens",
    "I_b_sens", "I_em_sens", "U_em_sens", "T_em_sens",
    "U_b_sens_a", "U_b_sens_b",
)

# Faults of Table 4.1 plus the DS3 sensor pair (and f_em_k of chapter 6).
FAULTS: tuple[str, ...] = (
    "f_em_ka", "f_em_R", "f_pe", "f_b_sc",
    "f_em_U_sens", "f_b_U_sens_a", "f_b_U_sens_b", "f_gb_w_sens",
    "f_em_k",
)

SYSTEMS: tuple[str, ...] = ("ds1", "ds2", "ds3")
