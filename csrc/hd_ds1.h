/* hd_ds1.h - Diagnosis system 1 (4.5.1, 4.6.1, Tables 4.3-4.4): five sensors including
 * the EM torque sensor (w_gb, I_b, I_em, U_em, T_em), four static tests.
 * The test table is hd_ds1_system (hd_system.h); use it through hd_runtime.h.
 *   T1 r = U_em,sens - U_em,ctrl                                   f_pe, f_em,U,sens
 *   T2 r = T_em,sens - k_a (U~_em - k_i w_em)/R_em, gears >= 5     f_em,ka, f_em,R, f_pe
 *   T3 r = I_b - I_b,sens, I_b from I_em U~_em = I_b U_b           f_em,R, f_b,sc
 *   T4 r = T_em,sens U~_em - I_b,sens U_b k_a                      f_em,ka, f_b,sc, f_em,U,sens
 */
#ifndef HD_DS1_H
#define HD_DS1_H
#include "hd_types.h"
#define HD_DS1_N_TESTS 4
#endif
