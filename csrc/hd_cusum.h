/* hd_cusum.h - CUSUM test quantity, 4.1.2 (4.1)-(4.2), in Page's bounded form.
 *
 *   s(t) = |r(t)| - nu                      (4.1a)
 *   g(t+1) = g(t) + s(t)                    (4.1b)
 *   T(t) = g(t) - min_{i<t} g(i)            (4.2)
 * is computed recursively as T = max(0, T + |r| - nu) with g(0) = 0, which equals
 * (4.2) with the minimum taken over 0..t (so T >= 0) and keeps the state bounded (no
 * ever-falling g). T is additionally capped at
 * 1e30 so that an absurd but finite |r| can never overflow it to Inf.
 * The test alarms when T / J > 1 (normalisation (4.12)); alarms are not latched.
 *
 * Hold-off: after hd_cusum_hold(c, n) the next n updates leave T unchanged (4.6.2:
 * the CUSUM is not updated for 10 s after a dynamic test becomes valid).
 *
 * Bounded work, never allocates, cannot fail.
 */
#ifndef HD_CUSUM_H
#define HD_CUSUM_H
#include "hd_types.h"

typedef struct {
    hd_real nu; /* offset nu, unit of the residual, >= 0 */
    hd_real J;  /* threshold J, unit of the residual times samples, > 0 */
} hd_cusum_cfg;

typedef struct {
    hd_real T;       /* test quantity, 0 .. 1e30 */
    int32_t holdoff; /* updates still to skip, >= 0 */
} hd_cusum;

/* T = 0, no hold-off. */
void hd_cusum_reset(hd_cusum *c);

/* Skip the next n updates (n <= 0: none). */
void hd_cusum_hold(hd_cusum *c, int32_t n);

/* One update with residual r: T = min(max(0, T + |r| - nu), cap) (4.1)-(4.2), unless
 * in hold-off (then the hold-off counter falls by one). A non-finite r leaves T
 * unchanged (the caller should not pass one: such a sample is invalid). */
void hd_cusum_update(hd_cusum *c, const hd_cusum_cfg *cfg, hd_real r);

/* T / J (4.12); 0 if J <= 0. */
hd_real hd_cusum_norm(const hd_cusum *c, const hd_cusum_cfg *cfg);

#endif
