/* libFuzzer target: every diagnosis system's step on arbitrary inputs.
 *
 * The fuzzer's bytes choose a system, then a sequence of operations on the synthetic
 * drive of scenario.h: step with one field replaced by arbitrary float bits, with
 * validity bits cleared, with a spike, or with the whole input struct raw; reset,
 * clear the DTCs, or re-initialise. After every step: every r, T, Tn finite; T, Tn >= 0;
 * the alarm bits exactly the tests with Tn > 1; diagnosis and DTC within the system's
 * faults; and a test that is invalid at a sample never raises its T there (an invalid
 * input cannot lead to an alarm). */
#include <math.h>
#include "fuzz_common.h"
#include "hd_calib_default.h"
#include "hd_runtime.h"
#include "../scenario.h"

#define MAX_OPS 256
#define MAX_STEPS 512  /* per input: keeps an execution around a millisecond */
#define WARM_K 1200    /* the drive is started from here: clutch settled, hold-offs over */

/* One warm state per system, made once (the harness may hold state; the core may not). */
static hd_state warm[HD_N_SYSTEMS];
static unsigned int warm_seed[HD_N_SYSTEMS];
static int warm_done = 0;

static void make_warm(void)
{
    int32_t s, k;
    hd_input in;
    hd_output out;
    for (s = 0; s < HD_N_SYSTEMS; ++s) {
        unsigned int seed = 1u;
        FZ_REQUIRE(hd_init(&warm[s], &hd_calib_default, s + 1) == HD_OK);
        for (k = 0; k < WARM_K; ++k) {
            scenario(k, &seed, &in);
            hd_step(&warm[s], &in, &out);
        }
        warm_seed[s] = seed;
    }
    warm_done = 1;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fz_bytes b = {data, size};
    hd_state st;
    hd_output out;
    hd_input in;
    int32_t system = 1 + (int32_t)(fz_u8(&b) % HD_N_SYSTEMS), n_tests, i, k = WARM_K, op_n, steps = 0;
    uint32_t faults, sig[HD_MAX_TESTS];
    unsigned int seed;
    hd_real T_prev[HD_MAX_TESTS];

    if (!warm_done) {
        make_warm();
    }
    FZ_REQUIRE(hd_system_info(system, &n_tests, &faults, sig) == HD_OK);
    st = warm[system - 1];
    seed = warm_seed[system - 1];
    for (i = 0; i < HD_MAX_TESTS; ++i) {
        T_prev[i] = st.test[i].cusum.T;
    }
    for (op_n = 0; op_n < MAX_OPS && b.n > 0 && steps < MAX_STEPS; ++op_n) {
        uint8_t op = fz_u8(&b);
        /* a run of plain steps moves the drive on, so that tests become valid */
        int32_t run = 1 + (int32_t)(fz_u8(&b) % 64u) * ((op & 0x80u) ? 8 : 1);
        int32_t r;
        switch (op & 0x7u) {
        case 5:
            hd_reset(&st);
            memset(T_prev, 0, sizeof T_prev);
            continue;
        case 6:
            hd_clear_dtc(&st);
            continue;
        case 7:
            FZ_REQUIRE(hd_init(&st, &hd_calib_default, system) == HD_OK);
            memset(T_prev, 0, sizeof T_prev);
            continue;
        default:
            break;
        }
        for (r = 0; r < run && steps < MAX_STEPS; ++r, ++steps) {
            scenario(k++, &seed, &in);
            if (r == run - 1 || steps == MAX_STEPS - 1) { /* the run's last step carries the bad value */
                uint8_t field = (uint8_t)(fz_u8(&b) % HD_N_INPUTS);
                hd_real *x = &in.gear + field; /* hd_input: HD_N_INPUTS hd_real, then valid */
                switch (op & 0x7u) {
                case 0: {
                    uint32_t bits = fz_u32(&b);
                    float f;
                    memcpy(&f, &bits, sizeof f);
                    *x = (hd_real)f;
                    break;
                }
                case 1:
                    in.valid &= ~fz_u32(&b);
                    break;
                case 2:
                    *x = *x * (hd_real)(1 + (int32_t)(fz_u8(&b) % 100u)) + (hd_real)(fz_u8(&b)) * (hd_real)100;
                    break;
                case 3:
                    fz_take(&b, &in, sizeof in);
                    break;
                default:
                    in.valid = fz_u32(&b);
                    break;
                }
            }
            hd_step(&st, &in, &out);
            FZ_REQUIRE((out.diag & ~faults) == 0u && (out.dtc & ~faults) == 0u);
            for (i = 0; i < HD_MAX_TESTS; ++i) {
                const uint32_t bit = 1u << (uint32_t)i;
                FZ_REQUIRE(isfinite(out.r[i]) && isfinite(out.T[i]) && isfinite(out.Tn[i]));
                FZ_REQUIRE(out.T[i] >= 0 && out.Tn[i] >= 0);
                FZ_REQUIRE(((out.alarm & bit) != 0u) == (out.Tn[i] > 1));
                if (i >= n_tests) {
                    FZ_REQUIRE((out.valid & bit) == 0u && (out.alarm & bit) == 0u);
                }
                if (!(out.valid & bit)) {
                    FZ_REQUIRE(out.T[i] <= T_prev[i]);
                }
                T_prev[i] = out.T[i];
            }
        }
    }
    return 0;
}
