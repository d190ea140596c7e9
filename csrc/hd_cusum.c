#include "hd_cusum.h"
#include "hd_math.h"

#define T_CAP ((hd_real)1e30)

void hd_cusum_reset(hd_cusum *c)
{
    c->T = (hd_real)0;
    c->holdoff = 0;
}

void hd_cusum_hold(hd_cusum *c, int32_t n) { c->holdoff = n > 0 ? n : 0; }

void hd_cusum_update(hd_cusum *c, const hd_cusum_cfg *cfg, hd_real r)
{
    hd_real s;
    if (c->holdoff > 0) {
        c->holdoff -= 1;
        return;
    }
    if (!hd_isfinite(r)) { /* NaN or +-Inf: keep T */
        return;
    }
    /* |r| is capped first so that T + |r| stays finite */
    s = hd_fmin(hd_fabs(r), T_CAP) - cfg->nu;        /* (4.1a), |r| capped */
    c->T = hd_clamp(c->T + s, (hd_real)0, T_CAP);     /* (4.1b)-(4.2), Page's form */
}

hd_real hd_cusum_norm(const hd_cusum *c, const hd_cusum_cfg *cfg)
{
    return cfg->J > (hd_real)0 ? c->T / cfg->J : (hd_real)0; /* (4.12) */
}
