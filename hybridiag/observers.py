"""The chapter 6 observers (csrc/hd_ekf.h) over a whole table: the three one-state EKFs
of Diagnosis system 4 without the CUSUM and isolation around them, for tuning and for
plots of the estimates (Fig 6.4).

Inputs (6.16), (6.20): T_em_req, w_em_sens, U_b_sens_a, T_em_sens, I_b_sens; a NaN in
any of them makes the sample invalid (every observer pauses).
"""

from __future__ import annotations

import numpy as np

from ._core import load_core
from .errors import InputError

INPUTS = ("T_em_req", "w_em_sens", "U_b_sens_a", "T_em_sens", "I_b_sens")
OBSERVERS = ("f_em_k", "f_em_R", "f_pe")  # O_em,k, O_em,R, O_pe: Tests 1-3 of Table 6.1


def run_observers(df, precision: str = "float", calib=None) -> tuple[np.ndarray, np.ndarray]:
    """(r, x): (n, 3) residuals (6.29) and estimates of O_em,k, O_em,R, O_pe."""
    missing = [c for c in INPUTS if c not in df]
    if missing:
        raise InputError(f"the chapter 6 observers need the columns {', '.join(missing)}")
    ffi, lib = load_core(precision)
    n = len(df)
    cols = np.column_stack([np.asarray(df[c], dtype=np.float64) for c in INPUTS])
    valid = np.all(np.isfinite(cols), axis=1).astype(np.uint8)
    cols = np.where(np.isfinite(cols), cols, 0.0)
    dt = np.float64 if precision == "double" else np.float32
    # hd_ds4_meas: the five signals, then T_min, T_max (filled by the core)
    meas = np.ascontiguousarray(np.column_stack([cols, np.zeros((n, 2))]).astype(dt))
    r = np.zeros((n, 3), dtype=dt)
    x = np.zeros((n, 3), dtype=dt)
    cal = calib if calib is not None else lib.hd_ds4_calib_default_ptr()
    if lib.hd_ds4_calib_check(cal) != 0:
        raise InputError("the chapter 6 calibration is out of its ranges (hd_ekf.h)")
    ekf = ffi.new("hd_ekf[3]")
    for j in range(3):
        lib.hd_ekf_reset(cal, j, ffi.addressof(ekf[j]))
    ret = lib.hd_ds4_observers_run(
        cal, ekf, ffi.cast("hd_ds4_meas *", ffi.from_buffer(meas)), ffi.from_buffer(valid),
        ffi.cast("hd_real *", ffi.from_buffer(r)), ffi.cast("hd_real *", ffi.from_buffer(x)), n)
    if ret != n:
        raise InputError("the chapter 6 observers refused their input")
    return r.astype(np.float64), x.astype(np.float64)


def diagnose_ds4(df, precision: str = "float"):
    """Diagnosis system 4 over a table through the runtime (hybridiag.Diagnoser('ds4')):
    per test r_/T_/Tn_/valid_/alarm_ and est_ds4_tN (the estimate of the test's fault:
    t1 f_em_k, t2 f_em_R, t3 f_pe), diag_ds4 and dtc_ds4."""
    from .runtime import Diagnoser

    return Diagnoser("ds4", precision).run(df)
