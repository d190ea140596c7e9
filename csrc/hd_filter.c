#include "hd_filter.h"

void hd_lag_drop(hd_lag *f)
{
    f->ready = false;
    f->init = false;
    f->wait = 0;
    f->y = (hd_real)0;
}

void hd_lag_gap(hd_lag *f, int32_t n)
{
    f->ready = false;
    f->wait = n > 0 ? n : 0;
}

void hd_lag_update(hd_lag *f, hd_real a, hd_real u)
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

void hd_vt_reinit(hd_vt *v, hd_real alpha, hd_real a, hd_real w_lp)
{
    v->gamma = -alpha * a * w_lp; /* (4.8), filtered w */
}

hd_real hd_vt_residual(const hd_vt *v, hd_real alpha, hd_real a, hd_real w)
{
    return v->gamma + alpha * a * w; /* (4.7d) */
}

void hd_vt_update(hd_vt *v, hd_real alpha, hd_real a, hd_real w, hd_real b, hd_real Ts)
{
    /* (4.7c) */
    v->gamma = v->gamma + Ts * (-alpha * v->gamma - alpha * alpha * a * w + alpha * b);
}
