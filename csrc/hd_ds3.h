/* hd_ds3.h - Diagnosis system 3 (4.5.3, 4.6.3, App. B.2-B.5, Tables 4.7-4.8): three
 * sensors (w_gb, U_b,a, U_b,b); two static, four dynamic tests.
 * The test table is hd_ds3_system (hd_system.h); use it through hd_runtime.h.
 *   T1 r = U_b,sens,a - U_b,sens,b                         f_b,U,sens,a, f_b,U,sens,b
 *   T2 r = U_b,sens,b - U_b (battery, EM, gearbox)         f_em,R, f_pe, f_b,sc, f_b,U,sens,b, f_gb,w,sens
 *   T3 (4.6)-(4.8), B.2: T_em from U_em,ctrl              f_em,ka, f_em,R, f_pe, f_gb,w,sens
 *   T4 (4.6)-(4.8), B.3: both roots of (4.11), U_b,a       f_em,ka, f_em,R, f_b,sc, f_b,U,sens,a, f_gb,w,sens
 *   T5 (4.6)-(4.8), B.4: I_em = I_b U_b/U~_em, U_b,b       f_em,ka, f_pe, f_b,sc, f_b,U,sens,b, f_gb,w,sens
 *   T6 (4.6)-(4.8), B.5: w_gb from the EM, U_b,b           f_em,ka, f_em,R, f_pe, f_b,sc, f_b,U,sens,b
 * T2-T6 need the clutch engaged 3 s and a gear; T3-T6 hold their CUSUM 10 s after
 * becoming valid; T5-T6 are invalid while |U~_em| < 1 V.
 */
#ifndef HD_DS3_H
#define HD_DS3_H
#include "hd_types.h"
#define HD_DS3_N_TESTS 6
#endif
