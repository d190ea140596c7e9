#include "hd_filter.h"
#include "hd_filter_inline.h"

void hd_lag_drop(hd_lag *f)
{
    f->ready = false;
    f->init = false;
    f->wait = 0;
    f->y = (hd_real)0;
}

void hd_lag_gap(hd_lag *f, int32_t n) { hd_lag_gap_i(f, n); }

void hd_lag_update(hd_lag *f, hd_real a, hd_real u) { hd_lag_update_i(f, a, u); }

void hd_vt_reinit(hd_vt *v, hd_real alpha, hd_real a, hd_real w_lp) { hd_vt_reinit_i(v, alpha, a, w_lp); }

hd_real hd_vt_residual(const hd_vt *v, hd_real alpha, hd_real a, hd_real w) { return hd_vt_residual_i(v, alpha, a, w); }

void hd_vt_update(hd_vt *v, hd_real alpha, hd_real a, hd_real w, hd_real b, hd_real Ts)
{
    hd_vt_update_i(v, alpha, a, w, b, Ts);
}
