#include "hd_cusum.h"
#include "hd_cusum_inline.h"

void hd_cusum_reset(hd_cusum *c)
{
    c->T = (hd_real)0;
    c->holdoff = 0;
}

void hd_cusum_hold(hd_cusum *c, int32_t n) { c->holdoff = n > 0 ? n : 0; }

void hd_cusum_update(hd_cusum *c, const hd_cusum_cfg *cfg, hd_real r) { hd_cusum_step(c, cfg, r); }

hd_real hd_cusum_norm(const hd_cusum *c, const hd_cusum_cfg *cfg) { return hd_cusum_tn(c, cfg); }
