/* hd_filter.h - the discrete filters of the residual generators.
 *
 * 1. First-order lag y' = (u - y)/tau, exact for a zero-order-held input
 *    (docs/model.md): y[k+1] = a y[k] + (1 - a) u[k], a = exp(-Ts/tau) precomputed in
 *    the calibration. Used for U~_em (2.22) and for the re-initialisation lag of (4.8).
 *    hd_lag_out() gives y[k] (the state at sample k), then hd_lag_update() moves it to
 *    k+1 - the same order as the plant. The first available input initialises y to
 *    that input. An unavailable input (hd_lag_gap) holds y and makes the lag not ready
 *    until it has seen n available inputs again: by then the held state has decayed
 *    (n ~ 3 tau / Ts), so a gap never hands a stale value to a residual. hd_lag_drop
 *    forgets the state (a restart).
 *
 * 2. Variable transformation (4.7) of a residual r~ = a w' + b filtered by
 *    alpha/(p + alpha), without differentiating w:
 *      Gamma = r - alpha a w                          (4.7b)
 *      Gamma' = -alpha Gamma - alpha^2 a w + alpha b  (4.7c), forward Euler on samples
 *      r = Gamma + alpha a w                          (4.7d)
 *    re-initialised, assuming no fault, to Gamma = -alpha a w_lp      (4.8)
 *    with w_lp the lagged w (Fig 4.5), so that r starts near 0.
 *
 * Bounded work, never allocates, cannot fail.
 */
#ifndef HD_FILTER_H
#define HD_FILTER_H
#include "hd_types.h"

typedef struct {
    hd_real y;     /* filter state, unit of the input */
    bool ready;    /* y follows the input (held, init and no gap in the last `wait` inputs) */
    bool init;     /* y holds a value */
    int32_t wait;  /* available inputs still to come after a gap before ready, >= 0 */
} hd_lag;

/* Forget the state (a restart). */
void hd_lag_drop(hd_lag *f);

/* The input is unavailable at this sample: hold y, ready again after n >= 0 available
 * inputs. */
void hd_lag_gap(hd_lag *f, int32_t n);

/* y[k+1] = a y[k] + (1 - a) u[k]; a in [0, 1). If no value is held, y = u first. */
void hd_lag_update(hd_lag *f, hd_real a, hd_real u);

typedef struct {
    hd_real gamma; /* Gamma of (4.7b), unit of the residual */
    hd_real rf;    /* r after the output lag a_r (departure, hd_gen_dyn), unit of the residual */
} hd_vt;

/* (4.8): Gamma = -alpha a w_lp. */
void hd_vt_reinit(hd_vt *v, hd_real alpha, hd_real a, hd_real w_lp);

/* (4.7d): r = Gamma + alpha a w. */
hd_real hd_vt_residual(const hd_vt *v, hd_real alpha, hd_real a, hd_real w);

/* (4.7c), forward Euler over Ts: Gamma += Ts (-alpha Gamma - alpha^2 a w + alpha b). */
void hd_vt_update(hd_vt *v, hd_real alpha, hd_real a, hd_real w, hd_real b, hd_real Ts);

#endif
