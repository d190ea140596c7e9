/* bench_board.c - the x86 benchmark's drive (csrc/test/bench_step.c, scenario.h) on the
 * board: Thumb-2 instructions per hd_step of each system, to set beside callgrind's x86
 * count of the same drive (bench/bench_core.py), and of all of them through hd_step_all. SysTick under qemu -icount, as in
 * pil_runner.c. The scenario's sin/pow come from newlib here and from glibc on x86, so
 * the inputs may differ in their last bits; the paths through the core are the same.
 * usage: qemu ... -kernel bench_board.elf (prints one line per system and mode) */
#include "hd_runtime.h"
#include "hd_calib_default.h"
#include "scenario.h"
#include "pil_target.h"
#include <stdio.h>

#define STEPS 9600 /* 2 min of drive, bench_core.py's default */

int main(void)
{
    int32_t sys, k, invalid, r;
    const uint32_t n = 1000000u;
    uint32_t t0, t1, spin;
    pil_clock_start();
    t0 = pil_clock_now();
    pil_spin(n);
    t1 = pil_clock_now();
    spin = pil_clock_ticks(t0, t1);
    printf("clock spin_insn %lu spin_ticks %lu\n", (unsigned long)(2u * n), (unsigned long)spin);
    for (sys = 1; sys <= HD_N_SYSTEMS; sys++) {
        for (invalid = 0; invalid < 2; invalid++) {
            static hd_state st;
            hd_input in;
            hd_output out;
            unsigned int seed = 1u;
            unsigned long ticks = 0u, tmax = 0u;
            if (hd_init(&st, &hd_calib_default, sys) != HD_OK) {
                return 2;
            }
            for (k = 0; k < STEPS; k++) {
                uint32_t d;
                scenario(k, &seed, &in);
                if (invalid) {
                    in.valid = 0u;
                }
                t0 = pil_clock_now();
                hd_step(&st, &in, &out);
                t1 = pil_clock_now();
                d = pil_clock_ticks(t0, t1);
                ticks += d;
                tmax = d > tmax ? d : tmax;
            }
            printf("bench %ld %s steps %d ticks %lu ticks_max %lu\n", (long)sys, invalid ? "invalid" : "drive",
                   STEPS, ticks, tmax);
        }
    }
    for (r = 0; r < 2; r++) {
        /* every system together through hd_step_all: one front end for all; then the
         * three of chapter 4 (DS1-DS3) alone */
        static hd_state st[HD_N_SYSTEMS];
        hd_state *ptr[HD_N_SYSTEMS];
        hd_output out[HD_N_SYSTEMS];
        hd_input in;
        unsigned int seed = 1u;
        unsigned long ticks = 0u, tmax = 0u;
        const int32_t n_all = r == 0 ? HD_N_SYSTEMS : 3;
        for (sys = 0; sys < n_all; sys++) {
            if (hd_init(&st[sys], &hd_calib_default, sys + 1) != HD_OK) {
                return 2;
            }
            ptr[sys] = &st[sys];
        }
        for (k = 0; k < STEPS; k++) {
            uint32_t d;
            scenario(k, &seed, &in);
            t0 = pil_clock_now();
            (void)hd_step_all(ptr, n_all, &in, out);
            t1 = pil_clock_now();
            d = pil_clock_ticks(t0, t1);
            ticks += d;
            tmax = d > tmax ? d : tmax;
        }
        printf("bench 0 %s steps %d ticks %lu ticks_max %lu\n", r == 0 ? "together" : "together_ch4", STEPS, ticks,
               tmax);
    }
    return 0;
}
