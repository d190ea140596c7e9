/* Harness for bench/bench_core.py: steps one system n times over the synthetic drive
 * (scenario.h) so that callgrind can count the instructions spent inside hd_step.
 * usage: bench_step SYSTEM(1..3) N [invalid]   ("invalid": every input unavailable) */
#include "hd_runtime.h"
#include "hd_calib_default.h"
#include "scenario.h"
#include <stdio.h>
#include <stdlib.h>

int main(int argc, char **argv)
{
    hd_state st;
    hd_input in;
    hd_output out;
    unsigned int seed = 1u, acc = 0u;
    int32_t k, n, sys;
    if (argc < 3) {
        fprintf(stderr, "usage: bench_step SYSTEM N [invalid]\n");
        return 2;
    }
    sys = (int32_t)atoi(argv[1]);
    n = (int32_t)atoi(argv[2]);
    if (hd_init(&st, &hd_calib_default, sys) != HD_OK || n <= 0) {
        return 2;
    }
    for (k = 0; k < n; k++) {
        scenario(k, &seed, &in);
        if (argc > 3) {
            in.valid = 0u;
        }
        hd_step(&st, &in, &out);
        acc += out.valid ^ out.alarm;
    }
    printf("state_size %d sizeof_input %d sizeof_output %d check %u\n", (int)sizeof(hd_state), (int)sizeof(hd_input),
           (int)sizeof(hd_output), acc);
    return 0;
}
