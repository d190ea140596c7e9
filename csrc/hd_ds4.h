/* hd_ds4.h - Diagnosis system 4 (chapter 6): the three observers of hd_ekf.h, their
 * CUSUM tests and the decision structure of Table 6.1.
 *
 *          f_em,k  f_em,R  f_pe
 *   T1 (O_em,k)      X      X
 *   T2 (O_em,R) X           X
 *   T3 (O_pe)   X     X
 *
 * Inputs from the runtime's hd_input: T_em_req, w_em_sens, U_b_sens_a (6.16) and
 * T_em_sens, I_b_sens (6.20). A sample with any of them unavailable, U_b_sens_a <
 * U_b_min or |w_em_sens| < w_min is invalid for all three tests (the observers pause,
 * the CUSUMs hold). Each test reports the estimate of its observer beside its verdict.
 * The DTC rule is the runtime's (hd_runtime.h) with DS4's own debounce_n.
 *
 * Caller-owned state, never allocates, bounded work (three observer steps), step
 * cannot fail.
 */
#ifndef HD_DS4_H
#define HD_DS4_H
#include "hd_types.h"
#include "hd_cusum.h"
#include "hd_ekf.h"
#include "hd_runtime.h"

typedef struct {
    hd_real r[HD_DS4_N_TESTS];   /* lagged residual (6.29) of each test, -; 0 while invalid */
    hd_real est[HD_DS4_N_TESTS]; /* estimate of the test's fault (f_em_k, f_em_R, f_pe), - */
    hd_real T[HD_DS4_N_TESTS];   /* CUSUM test quantity (4.2), >= 0, held while invalid */
    hd_real Tn[HD_DS4_N_TESTS];  /* T / J (4.12) */
    uint32_t valid;              /* bit i: test i ran at this sample */
    uint32_t alarm;              /* bit i: Tn[i] > 1 */
    uint32_t diag;               /* single-fault candidates, fault bits HD_F_x */
    int32_t diag_status;         /* HD_DIAG_x */
    uint32_t dtc;                /* confirmed faults, latched */
} hd_ds4_output;

typedef struct {
    const hd_ds4_calib *cal;     /* not owned */
    hd_ekf ekf[HD_DS4_N_TESTS];
    hd_cusum cusum[HD_DS4_N_TESTS];
    uint32_t dtc;
    uint32_t alone_fault;
    int32_t alone_n;
} hd_ds4_state;

/* Table 6.1 as fault masks; signature must hold HD_DS4_N_TESTS entries. Cannot fail. */
void hd_ds4_signatures(uint32_t *signature);

/* HD_OK, HD_ERR_ARG (NULL) or HD_ERR_CALIB (hd_ds4_calib_check). */
int32_t hd_ds4_init(hd_ds4_state *st, const hd_ds4_calib *cal);

/* Observers, CUSUMs and DTCs restart (estimates back to 0). */
void hd_ds4_reset(hd_ds4_state *st);

void hd_ds4_step(hd_ds4_state *st, const hd_input *in, hd_ds4_output *out);

/* n samples; returns n, or HD_ERR_ARG for NULL pointers or n < 0. */
int32_t hd_ds4_run(hd_ds4_state *st, const hd_input *in, hd_ds4_output *out, int32_t n);

#endif
