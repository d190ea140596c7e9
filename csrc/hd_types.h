/* hd_types.h - basic types, sizes and constants of the hybridiag diagnosis core.
 *
 * The core is C99, fixed step (Ts = 12.5 ms, 80 Hz), no heap, no stdio, no globals
 * holding state: the caller owns every byte (hd_runtime.h is the entry point).
 *
 * hd_real is float (ECU FPUs are single precision); compile with -DHD_REAL_DOUBLE
 * for a double build. Both builds are tested to agree (docs/core.md).
 *
 * Error codes are small negative integers; 0 is success. A function returning void
 * cannot fail by contract.
 */
#ifndef HD_TYPES_H
#define HD_TYPES_H
#if !defined(__STDC_VERSION__) || (__STDC_VERSION__ < 199901L)
#error "hybridiag core needs C99"
#endif
#include <stdint.h>
#include <stdbool.h>
#include <stddef.h>

#ifdef HD_REAL_DOUBLE
typedef double hd_real;
#else
typedef float hd_real;
#endif

/* Return codes. */
#define HD_OK 0
#define HD_ERR_ARG (-1)     /* NULL pointer or unknown system id */
#define HD_ERR_CALIB (-2)   /* calibration out of its documented ranges */

/* Diagnosis systems (4.6.1-4.6.3). */
#define HD_SYS_DS1 1
#define HD_SYS_DS2 2
#define HD_SYS_DS3 3
#define HD_N_SYSTEMS 3

/* Inputs: index of each field of hd_input, = hybridiag.signals.DIAG_INPUTS order.
 * Bit i of hd_input.valid says input i is available. */
#define HD_IN_GEAR 0
#define HD_IN_CLUTCH_PED 1
#define HD_IN_U_EM_CTRL 2
#define HD_IN_T_EM_REQ 3
#define HD_IN_ICE_CTRL 4
#define HD_IN_T_B_CTRL 5
#define HD_IN_ALPHA 6
#define HD_IN_SOC_CTRL 7
#define HD_IN_M_F_R 8
#define HD_IN_W_GB_SENS 9
#define HD_IN_W_E_SENS 10
#define HD_IN_W_EM_SENS 11
#define HD_IN_I_B_SENS 12
#define HD_IN_I_EM_SENS 13
#define HD_IN_U_EM_SENS 14
#define HD_IN_T_EM_SENS 15
#define HD_IN_U_B_SENS_A 16
#define HD_IN_U_B_SENS_B 17
#define HD_N_INPUTS 18
#define HD_IN_ALL_VALID 262143 /* (1 << HD_N_INPUTS) - 1 */

/* Faults: bit i of a fault mask = hybridiag.signals.FAULTS[i]. */
#define HD_F_EM_KA 0
#define HD_F_EM_R 1
#define HD_F_PE 2
#define HD_F_B_SC 3
#define HD_F_EM_U_SENS 4
#define HD_F_B_U_SENS_A 5
#define HD_F_B_U_SENS_B 6
#define HD_F_GB_W_SENS 7
#define HD_F_EM_K 8 /* chapter 6, (6.2a) */
#define HD_N_FAULTS 9

/* Sizes. */
#define HD_MAX_TESTS 6   /* tests per system (DS3 has 6) */
#define HD_N_GEARS 12    /* gears 1..12; 0 = neutral */
#define HD_UOC_N 12      /* breakpoints of the per-cell U_oc(SoC) table */

/* diag_status of hd_output. */
#define HD_DIAG_NONE 0        /* no test alarms */
#define HD_DIAG_CANDIDATES 1  /* diag holds the single-fault candidates (>= 1 bit) */
#define HD_DIAG_UNEXPLAINED 2 /* alarms that no single fault explains ("?") */

#endif
