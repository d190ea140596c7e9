/* hd_ds2.h - Diagnosis system 2 (4.5.2, 4.6.2, App. B.1, Tables 4.5-4.6): five sensors
 * including the engine speed (w_e, w_gb, I_b, I_em, U_em); two static, two dynamic tests.
 * The test table is hd_ds2_system (hd_system.h); use it through hd_runtime.h.
 *   T1 r = U_em,ctrl - U_em,sens                                      f_pe, f_em,U,sens
 *   T2 r = I_b,sens - I_em U~_em/(n U_oc - n R_b I_b,sens)            f_em,R, f_b,sc
 *   T3 (4.6)-(4.8), T_em from U_em,ctrl, w_e = w_e,sens               f_em,ka, f_em,R, f_pe
 *   T4 (4.6)-(4.9), B.1, T_em = k_a I_b U_b / U~_em,sens              f_em,ka, f_b,sc, f_em,U,sens
 * T3 and T4 need the clutch engaged 3 s and a gear, and hold their CUSUM 10 s after
 * becoming valid; T4 is invalid while |U~_em| < 1 V.
 */
#ifndef HD_DS2_H
#define HD_DS2_H
#include "hd_types.h"
#define HD_DS2_N_TESTS 4
#endif
