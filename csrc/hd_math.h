/* hd_math.h - private: the only math the step may use, in the precision of hd_real.
 *
 * Only operations that every IEEE libm computes to the same bits (DESIGN.md):
 * + - * /, sqrt, fabs, fmin, fmax (inline, below), floor. No expf/logf/powf/trigonometry: constants
 * such as exp(-Ts/tau) are precomputed into the calibration, sin() is a polynomial.
 * Not a public header (cffi never sees it).
 */
#ifndef HD_MATH_H
#define HD_MATH_H
#include <math.h>
#include "hd_types.h"

#ifdef HD_REAL_DOUBLE
static inline hd_real hd_fabs(hd_real x) { return fabs(x); }
static inline hd_real hd_sqrt(hd_real x) { return sqrt(x); }
static inline hd_real hd_floor(hd_real x) { return floor(x); }
#else
static inline hd_real hd_fabs(hd_real x) { return fabsf(x); }
static inline hd_real hd_sqrt(hd_real x) { return sqrtf(x); }
static inline hd_real hd_floor(hd_real x) { return floorf(x); }
#endif

/* fmin and fmax as C99 F.9.9 defines them (a NaN argument yields the other one; equal
 * arguments, +0 and -0 included, yield b, as glibc's SSE and newlib's C versions do),
 * inline: newlib's fminf/fmaxf cost two __fpclassifyf calls each on a Cortex-M4F. */
static inline hd_real hd_fmin(hd_real a, hd_real b) { return (a < b || b != b) ? a : b; }
static inline hd_real hd_fmax(hd_real a, hd_real b) { return (a > b || b != b) ? a : b; }

/* x is neither NaN nor +-Inf (x - x is NaN exactly for those; no fast-math here). */
static inline bool hd_isfinite(hd_real x) { return (x - x) == (hd_real)0; }

/* Clamp to [lo, hi]; lo <= hi. */
static inline hd_real hd_clamp(hd_real x, hd_real lo, hd_real hi)
{
    return hd_fmin(hd_fmax(x, lo), hi);
}

/* Guarded division: *q = n / d if |d| >= eps and the quotient is finite.
 * Returns false (and *q = 0) otherwise: the caller's test is invalid at this sample. */
static inline bool hd_div(hd_real n, hd_real d, hd_real eps, hd_real *q)
{
    hd_real v;
    *q = (hd_real)0;
    if (!(hd_fabs(d) >= eps)) {
        return false;
    }
    v = n / d;
    if (!hd_isfinite(v)) {
        return false;
    }
    *q = v;
    return true;
}

#endif
