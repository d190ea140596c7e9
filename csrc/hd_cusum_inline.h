/* hd_cusum_inline.h - private: the CUSUM arithmetic of hd_cusum.h as inline functions,
 * for the runtime's test loop (a call per test and sample costs more than the
 * arithmetic on an ECU); hd_cusum.c's public functions are these. */
#ifndef HD_CUSUM_INLINE_H
#define HD_CUSUM_INLINE_H
#include "hd_cusum.h"
#include "hd_math.h"

#define HD_CUSUM_T_CAP ((hd_real)1e30)

/* hd_cusum_update */
static inline void hd_cusum_step(hd_cusum *c, const hd_cusum_cfg *cfg, hd_real r)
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
    s = hd_fmin(hd_fabs(r), HD_CUSUM_T_CAP) - cfg->nu;       /* (4.1a), |r| capped */
    c->T = hd_clamp(c->T + s, (hd_real)0, HD_CUSUM_T_CAP);    /* (4.1b)-(4.2), Page's form */
}

/* hd_cusum_norm */
static inline hd_real hd_cusum_tn(const hd_cusum *c, const hd_cusum_cfg *cfg)
{
    return cfg->J > (hd_real)0 ? c->T / cfg->J : (hd_real)0; /* (4.12) */
}

#endif
