/* hd_filter_inline.h - private: the filters of hd_filter.h as inline functions, for the
 * residual generators and the front end (a call per filter and sample costs more than
 * the arithmetic on an ECU); hd_filter.c's public functions are these. */
#ifndef HD_FILTER_INLINE_H
#define HD_FILTER_INLINE_H
#include "hd_filter.h"

/* hd_lag_gap */
static inline void hd_lag_gap_i(hd_lag *f, int32_t n)
{
    f->ready = false;
    f->wait = n > 0 ? n : 0;
}

/* hd_lag_update */
static inline void hd_lag_update_i(hd_lag *f, hd_real a, hd_real u)
{
    if (!f->init) {
        f->y = u; /* start from the first available value, not from 0 */
        f->init = true;
    }
    f->y = a * f->y + ((hd_real)1 - a) * u;
    if (f->wait > 0) {
        f->wait -= 1;
    }
    f->ready = f->wait == 0;
}

/* hd_vt_reinit */
static inline void hd_vt_reinit_i(hd_vt *v, hd_real alpha, hd_real a, hd_real w_lp)
{
    v->gamma = -alpha * a * w_lp; /* (4.8), filtered w */
}

/* hd_vt_residual */
static inline hd_real hd_vt_residual_i(const hd_vt *v, hd_real alpha, hd_real a, hd_real w)
{
    return v->gamma + alpha * a * w; /* (4.7d) */
}

/* hd_vt_update */
static inline void hd_vt_update_i(hd_vt *v, hd_real alpha, hd_real a, hd_real w, hd_real b, hd_real Ts)
{
    /* (4.7c) */
    v->gamma = v->gamma + Ts * (-alpha * v->gamma - alpha * alpha * a * w + alpha * b);
}

#endif
