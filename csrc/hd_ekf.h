/* hd_ekf.h - chapter 6: the map-based PMSM model and its three one-state EKFs.
 *
 * The machine model of the observers is (6.15)-(6.17): the loss map of 3.5.2 for
 * the fault-free machine and electricmotor_quasistatic3 (3.12)-(3.17) for how each
 * fault (6.2) moves the delivered torque (6.5) and the losses (6.9):
 *
 *   U_ctrl = (T_req/k0 + c_f w/k0) R0 + k0 w                              (6.6)
 *   k = k0(1 + f_em_k), R = R0(1 + f_em_R), U_em = U_ctrl(1 + f_pe)       (6.2)
 *   DT     = k/R (U_em - k w) - k0/R0 (U_ctrl - k0 w)                     (6.5)
 *   T_lim  = min(max(T_min(w, U_b), T_req + DT), T_max(w, U_b))           (3.2), (6.4)
 *   T_em   = T_lim through 1/(tau s + 1), exact ZOH a_T = exp(-Ts/tau)   (3.3)
 *   P_em,e = T_em w + P_map(T_em, w, U_b) + (R/k^2 - R0/k0^2)(T_em + c_f w)^2
 *                                                                         (3.4), (6.8)-(6.9)
 *   y = [T_em,sens, I_b,sens],  h = [T_em, P_em,e / U_b]                  (6.17), (6.20)
 *
 * Observer j (0: O_em,k, 1: O_em,R, 2: O_pe) estimates fault j as x1 with the other
 * two set to zero (6.5.1): x1' = 0 plus process noise Q_j (6.19); measurement update
 * (6.21) with K = P H^T (H P H^T + R)^-1 ((6.22) with the inverse, THESIS_MAP), P =
 * (1 - K H) P (6.23), H by the central difference (6.26) with step eps; time update
 * x1 = x1 (6.27), P = P + Q (6.28). The residual of test j is the change of the
 * estimate r = K (y - y^) (6.29); CUSUM (4.1)-(4.2) and Table 6.1 do the rest
 * (csrc/hd_ds4.c, the tests of Diagnosis system 4, run by hd_runtime.c).
 *
 * Departure: r passes a first-order lag a_r = exp(-Ts/tau_r) before the CUSUM, rf =
 * a_r rf + (1 - a_r) r (a_r = 0 is the thesis's r). The observer that matches the
 * fault sees white innovations, so its r is white and the lag shrinks it by about
 * sqrt(2 tau_r/Ts); an observer whose fault is the wrong one follows an "apparent
 * fault" that moves with the operating point (6.18), a slow, correlated r that the
 * lag keeps (docs/ch6.md).
 *
 * Departure from (6.17): the thesis's h takes T_em = T_lim, i.e. without the lag (3.3)
 * the plant has. With a lag of tens of ms the torque of a changing request is off by
 * tens of Nm, far more than a 3 % fault moves it, so each observer carries the lag:
 * s = the lagged T_lim of its own estimate, and ds = d s / d x1 (the lag of dT_lim/dx1),
 * s' and ds' computed at the end of each step from the updated estimate. h_1 = s and
 * H_1 = ds are then exact for a constant estimate. Both start, when the observer
 * (re)starts, at s = T_em,sens and ds = dT_lim/dx1 at that sample.
 *
 * Departure: the inputs' timing as measurement noise. Through a bus the request and
 * the sensors come from different senders (the request up to a period behind the torque
 * it caused, docs/ch6.md "Through the bus with real timing"): a timing error of d
 * samples moves y - y^ by d v, v = [dT, g dT], dT = (T_lim - s)(1 - a_T) the lagged
 * torque's change over the sample, g = d(P_em,e/U_b)/dT. S = H P H^T + R then also gets
 * skew_c^2 v v^T (the request: one error in both outputs) and skew_s^2 diag(v1^2, v2^2)
 * (each sensor its own sender); both vanish while the torque is steady, and skew_c =
 * skew_s = 0 is the update above exactly.
 * Maps: P_map is trilinear on a uniform (T, w, U_b) grid, T_max and T_min bilinear
 * on (w, U_b), all clamped at the edges, w taken as |w|: the same arithmetic as the
 * simulator (sim/pmsm.py). Bounded work: every step does the same fixed number of
 * table reads. Never allocates, cannot fail after init.
 */
#ifndef HD_EKF_H
#define HD_EKF_H
#include "hd_types.h"

#define HD_PMSM_NT 25 /* torque breakpoints of the loss map */
#define HD_PMSM_NW 20 /* speed breakpoints */
#define HD_PMSM_NU 4  /* battery-voltage breakpoints */
#define HD_DS4_N_TESTS 3
#define HD_DS4_OBS_K 0 /* O_em,k: Test 1 of Table 6.1 */
#define HD_DS4_OBS_R 1 /* O_em,R: Test 2 */
#define HD_DS4_OBS_PE 2 /* O_pe: Test 3 */

/* Loss map (3.1) and torque limits (3.2) of the PMSM with its power electronics. */
typedef struct {
    hd_real T0;  /* first torque breakpoint, Nm */
    hd_real dT;  /* torque step, Nm, > 0 */
    hd_real w0;  /* first speed breakpoint, rad/s */
    hd_real dw;  /* speed step, rad/s, > 0 */
    hd_real U0;  /* first voltage breakpoint, V */
    hd_real dU;  /* voltage step, V, > 0 */
    hd_real P_loss[HD_PMSM_NU * HD_PMSM_NW * HD_PMSM_NT]; /* W, [iU][iw][iT] */
    hd_real T_max[HD_PMSM_NU * HD_PMSM_NW];  /* Nm, [iU][iw], motor limit, >= 0 */
    hd_real T_min[HD_PMSM_NU * HD_PMSM_NW];  /* Nm, [iU][iw], generator limit, <= 0 */
} hd_pmsm_map;

/* Calibration of the observers of Diagnosis system 4 (their CUSUM nu, J and the DTC
 * debounce are the runtime's, hd_calib.h). Const, may live in flash. */
typedef struct {
    hd_real k;        /* nominal k of (3.13)/(6.2a), Nm/A, > 0 */
    hd_real R_em;     /* nominal R_em of (6.2b), ohm, > 0 */
    hd_real c_f;      /* friction constant (3.12), Nm s/rad, >= 0 */
    hd_real a_T;      /* exp(-Ts/tau_em), torque lag (3.3), [0, 1) */
    hd_real eps;      /* step of the central difference (6.26), -, > 0 */
    hd_real U_b_min;  /* U_b below this makes the tests invalid, V, > 0 */
    hd_real w_min;    /* |w_em| below this makes the tests invalid, rad/s, >= 0 */
    hd_real a_r;      /* exp(-Ts/tau_r): lag on the residual (6.29) before the CUSUM, [0, 1); 0 = none */
    hd_real x_lim;    /* estimates are kept in [-x_lim, x_lim], -, (0, 1) */
    hd_real P0[HD_DS4_N_TESTS];  /* initial P of each observer, > 0 */
    hd_real Q[HD_DS4_N_TESTS];   /* process noise (6.28), per sample, >= 0 */
    hd_real P_max;    /* P is kept <= P_max, > 0 */
    hd_real R_T;      /* variance of T_em,sens, Nm^2, > 0 */
    hd_real R_I;      /* variance of I_b,sens (incl. what U_b,sens noise adds to P/U_b), A^2, > 0 */
    hd_real skew_c;   /* rms timing error of the request against the sensors, samples, >= 0 (0: none) */
    hd_real skew_s;   /* rms timing error of one sensor against the other, samples, >= 0 (0: none) */
    hd_pmsm_map map;
} hd_ds4_calib;

/* One observer. Read-only for the caller. */
typedef struct {
    hd_real x;   /* estimate of its fault x1, -, |x| <= x_lim */
    hd_real P;   /* covariance, 0 < P <= P_max */
    hd_real s;   /* lagged T_lim of the estimate, Nm (the h_1 of the next sample) */
    hd_real ds;  /* d s / d x1, Nm */
    hd_real rf;  /* the residual through the lag a_r, - */
    bool live;   /* s and ds hold the previous sample's values */
} hd_ekf;

/* The known signals and measurements of one sample (6.16), (6.20). */
typedef struct {
    hd_real T_em_req; /* torque request, Nm */
    hd_real w_em;     /* machine speed, rad/s (w_em_sens) */
    hd_real U_b;      /* battery voltage, V (U_b_sens_a) */
    hd_real T_em;     /* T_em_sens, Nm */
    hd_real I_b;      /* I_b_sens, A */
    hd_real T_min;    /* the torque limits (3.2) at (w_em, U_b): hd_pmsm_limits, Nm */
    hd_real T_max;
} hd_ds4_meas;

/* What the three observers share at one sample: its measurements with the limits, the
 * machine-independent terms of (6.5)-(6.6) and (6.9), and the loss map's cell in speed
 * and voltage (only the torque differs between the lookups of a sample). Filled by
 * hd_ds4_sample_of; the same values, in the same operations, as each observer would
 * compute alone. */
typedef struct {
    hd_ds4_meas m;   /* T_min/T_max filled */
    hd_real U0;      /* U_ctrl (6.6), V */
    hd_real c;       /* T_req - k0/R0 (U_ctrl - k0 w) (6.5), Nm */
    hd_real cw;      /* c_f w (3.12), Nm */
    hd_real g0;      /* R0/k0^2 (6.9) */
    int32_t iw;      /* loss-map cell of |w| and its fraction */
    hd_real fw;
    int32_t iu;      /* loss-map cell of U_b and its fraction */
    hd_real fu;
    int32_t base;    /* (iu NW + iw) NT: the cell's first P_loss entry at torque index 0 */
} hd_ds4_sample;

/* 0 if cal is in its documented ranges, else HD_ERR_CALIB. Bounded work. */
int32_t hd_ds4_calib_check(const hd_ds4_calib *cal);

/* P_map(T, w, U_b) (3.1), W, and the limits (3.2), Nm. Bounded work, cannot fail. */
hd_real hd_pmsm_loss(const hd_pmsm_map *m, hd_real T, hd_real w, hd_real U_b);
void hd_pmsm_limits(const hd_pmsm_map *m, hd_real w, hd_real U_b, hd_real *T_min, hd_real *T_max);

/* Observer j (HD_DS4_OBS_x): x = 0, P = P0[j], not live. */
void hd_ekf_reset(const hd_ds4_calib *cal, int32_t j, hd_ekf *e);

/* Mark the observer as restarting (an invalid sample came between): the lag state is
 * taken again from the measurement; x and P are kept (the fault is constant). */
void hd_ekf_pause(hd_ekf *e);

/* One sample of observer j: measurement update (6.21)-(6.26), residual r (6.29) and
 * its lag rf, time update (6.27)-(6.28) and the torque lag state for the next sample.
 * m must be finite with U_b >= cal->U_b_min (the caller's validity rule). Returns r
 * (rf is in e->rf). m->T_min/T_max must hold hd_pmsm_limits of this sample (looked
 * up once for the three observers). Cannot fail. */
hd_real hd_ekf_step(const hd_ds4_calib *cal, int32_t j, hd_ekf *e, const hd_ds4_meas *m);

/* The shared part of a sample for the observers: m's five signals (finite, U_b >=
 * cal->U_b_min) into *smp, with the limits looked up. Cannot fail. */
void hd_ds4_sample_of(const hd_ds4_calib *cal, const hd_ds4_meas *m, hd_ds4_sample *smp);

/* hd_ekf_step on a sample filled by hd_ds4_sample_of (the same bits; the three
 * observers of one sample share smp). Returns r. Cannot fail. */
hd_real hd_ekf_step_at(const hd_ds4_calib *cal, int32_t j, hd_ekf *e, const hd_ds4_sample *smp);

/* The three observers over n samples: sample i is valid if valid[i] != 0, its
 * measurements are finite, m[i].U_b >= U_b_min and |m[i].w_em| >= w_min; then r[3i+j]
 * = the lagged residual rf of observer j (6.29), else r = 0 and every observer pauses. x[3i+j] = estimate after sample i.
 * ekf holds HD_DS4_N_TESTS observers, carried along. Returns n, or HD_ERR_ARG for NULL
 * pointers or n < 0. Work is n times three observer steps. */
int32_t hd_ds4_observers_run(const hd_ds4_calib *cal, hd_ekf *ekf, const hd_ds4_meas *m,
                             const uint8_t *valid, hd_real *r, hd_real *x, int32_t n);

#endif
