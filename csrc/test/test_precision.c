/* Built twice (float, -DHD_REAL_DOUBLE): prints the verdicts of the synthetic drive for
 * compare_precision.c. */
#include "hd_runtime.h"
#include "hd_calib_default.h"
#include "scenario.h"
#include <stdio.h>

int main(void)
{
    int32_t sys, k, i;
    hd_state st;
    hd_input in;
    hd_output out;
    unsigned int seed;
    for (sys = 1; sys <= HD_N_SYSTEMS; sys++) {
        if (hd_init(&st, &hd_calib_default, sys) != HD_OK) {
            return 1;
        }
        seed = 11u;
        for (k = 0; k < 80 * 300; k++) {
            scenario(k, &seed, &in);
            hd_step(&st, &in, &out);
            for (i = 0; i < HD_MAX_TESTS; i++) {
                printf("R %d %d %d %.9g %.9g %.9g\n", (int)sys, (int)k, (int)i, (double)out.r[i],
                       (double)out.Tn[i], (double)hd_calib_default.cusum[sys - 1][i].nu);
            }
            printf("D %d %d %u %u %u %d %u\n", (int)sys, (int)k, (unsigned)out.valid, (unsigned)out.alarm,
                   (unsigned)out.diag, (int)out.diag_status, (unsigned)out.dtc);
        }
    }
    return 0;
}
