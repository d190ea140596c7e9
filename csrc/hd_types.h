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
#include "hd_ids.h" /* systems, inputs, faults, HD_MAX_TESTS: generated (tools/gen_systems.py) */

#ifdef HD_REAL_DOUBLE
typedef double hd_real;
#else
typedef float hd_real;
#endif

/* Return codes. */
#define HD_OK 0
#define HD_ERR_ARG (-1)     /* NULL pointer or unknown system id */
#define HD_ERR_CALIB (-2)   /* calibration out of its documented ranges */

/* Sizes. */
#define HD_N_GEARS 12    /* gears 1..12; 0 = neutral */
#define HD_UOC_N 12      /* breakpoints of the per-cell U_oc(SoC) table */

/* diag_status of hd_output. */
#define HD_DIAG_NONE 0        /* no test alarms */
#define HD_DIAG_CANDIDATES 1  /* diag holds the single-fault candidates (>= 1 bit) */
#define HD_DIAG_UNEXPLAINED 2 /* alarms that no single fault explains ("?") */

#endif
