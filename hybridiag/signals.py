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

# Controls that step (an integer gear, a pedal pressed or released at a shift): a sampler
# that takes every message at one common instant holds these at the value in effect then
# instead of interpolating between two frames (csrc/hd_sampler.h "Alignment"). The other
# controls are the EMS's requests, filtered (3.18) and updated every period: samples of a
# continuous trajectory, interpolated like the sensors.
STEPPED: tuple[str, ...] = ("gear", "clutch_ped")

# Known signals a truck's bus carries besides sensors and controls.
KNOWN: tuple[str, ...] = ("alpha", "soc_ctrl", "m_f_r")

# What the diagnosis core reads, in the order of the C input struct: the one list of
# the input vector. tools/gen_systems.py makes C's HD_IN_x, hd_input (csrc/hd_input.h)
# and its value order of it. Each entry: name, what it is (SI unit, range) for hd_input's
# field comment. A NaN in a DataFrame column (or a cleared validity bit in C) means "not
# available at this sample" and makes the tests that need the signal invalid.
DIAG_INPUT_DOC: tuple[tuple[str, str], ...] = (
    ("gear", "selected gear, 0 (neutral) .. 12; a non-integer is unavailable"),
    ("clutch_ped", "clutch pedal, 0 pressed (open) .. 1 released (engaged)"),
    ("U_em_ctrl", "requested machine voltage, V"),
    ("T_em_req", "EM torque request, Nm"),
    ("ice_ctrl", "engine control signal p_mf V_d, J"),
    ("T_b_ctrl", "mechanical brake torque at the wheels, Nm, >= 0"),
    ("alpha", "road grade angle, rad"),
    ("soc_ctrl", "battery controller's SoC estimate, 0 .. 1 (outside: unavailable)"),
    ("m_f_r", "fuel used since start, kg, >= 0"),
    ("w_gb_sens", "gearbox output speed, rad/s"),
    ("w_e_sens", "engine speed, rad/s"),
    ("w_em_sens", "EM speed, rad/s"),
    ("I_b_sens", "battery current, A, positive = discharge"),
    ("I_em_sens", "EM current, A"),
    ("U_em_sens", "EM voltage, V"),
    ("T_em_sens", "EM torque, Nm"),
    ("U_b_sens_a", "battery voltage, sensor a, V"),
    ("U_b_sens_b", "battery voltage, sensor b, V"),
)
DIAG_INPUTS: tuple[str, ...] = tuple(name for name, _ in DIAG_INPUT_DOC)

# Faults of Table 4.1 plus the DS3 sensor pair, in the order of C's HD_F_x (generated
# from this list by tools/gen_systems.py).
FAULTS: tuple[str, ...] = (
    "f_em_ka", "f_em_R", "f_pe", "f_b_sc",
    "f_em_U_sens", "f_b_U_sens_a", "f_b_U_sens_b", "f_gb_w_sens",
    "f_em_k",
)
# The unit of each fault's size: parameter faults are relative, p = (1 + f) p_nom ("-");
# sensor faults are offsets in their sensor's unit (thesis_tables.json fault_sizes).
FAULT_UNITS: dict[str, str] = {
    "f_em_ka": "-", "f_em_R": "-", "f_pe": "-", "f_b_sc": "-", "f_em_k": "-",
    "f_em_U_sens": "V", "f_b_U_sens_a": "V", "f_b_U_sens_b": "V", "f_gb_w_sens": "rad/s",
}
