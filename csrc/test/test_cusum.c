/* CUSUM (4.1)-(4.2) in Page's form on known sequences, hold-off, guards. */
#include "hd_cusum.h"
#include "hd_check.h"

int main(void)
{
    hd_cusum c;
    const hd_cusum_cfg cfg = {(hd_real)1, (hd_real)5};
    const hd_real r[] = {3, -3, 0.5f, 0.5f, 0.5f, 5, 0, 0, 0, 0, 0, 0, 0, 0};
    const double T_expect[] = {2, 4, 3.5, 3, 2.5, 6.5, 5.5, 4.5, 3.5, 2.5, 1.5, 0.5, 0, 0};
    int i;
    unsigned int seed = 12345u;
    double g = 0.0, gmin = 0.0;

    hd_cusum_reset(&c);
    for (i = 0; i < (int)(sizeof r / sizeof r[0]); i++) {
        hd_cusum_update(&c, &cfg, r[i]);
        CHECK_NEAR(c.T, T_expect[i], 1e-6);
        /* alarm = T/J > 1 (4.12): only at the 5 -> 6.5 step and while T > 5 */
        CHECK((hd_cusum_norm(&c, &cfg) > (hd_real)1) == (T_expect[i] > 5.0));
    }

    /* Page's form equals (4.2) with the minimum over 0..t of g, on a random sequence */
    hd_cusum_reset(&c);
    for (i = 0; i < 20000; i++) {
        double x;
        seed = seed * 1103515245u + 12345u;
        x = ((double)(seed >> 8) / 16777216.0) * 4.0 - 2.0; /* uniform -2..2: |x| mean 1 */
        hd_cusum_update(&c, &cfg, (hd_real)x);
        g += fabs((double)(hd_real)x) - 1.0; /* (4.1) */
        gmin = g < gmin ? g : gmin;
        CHECK_NEAR(c.T, g - gmin, 1e-3 * (1.0 + g - gmin)); /* (4.2) */
    }

    /* hold-off: n updates leave T unchanged, then it runs again */
    hd_cusum_reset(&c);
    hd_cusum_hold(&c, 3);
    for (i = 0; i < 3; i++) {
        hd_cusum_update(&c, &cfg, (hd_real)10);
        CHECK(c.T == (hd_real)0);
    }
    hd_cusum_update(&c, &cfg, (hd_real)10);
    CHECK_NEAR(c.T, 9.0, 0.0);
    hd_cusum_hold(&c, -5);
    CHECK(c.holdoff == 0);

    /* guards: NaN/Inf leave T unchanged; absurd |r| is capped, T stays finite */
    hd_cusum_update(&c, &cfg, (hd_real)NAN);
    hd_cusum_update(&c, &cfg, (hd_real)INFINITY);
    hd_cusum_update(&c, &cfg, -(hd_real)INFINITY);
    CHECK_NEAR(c.T, 9.0, 0.0);
    for (i = 0; i < 100; i++) {
        hd_cusum_update(&c, &cfg, (hd_real)3e38);
    }
    CHECK(isfinite(c.T) && c.T <= (hd_real)1e30 && c.T > (hd_real)1e29);
    CHECK(isfinite(hd_cusum_norm(&c, &cfg)));
    DONE("test_cusum");
}
