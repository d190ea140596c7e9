/* libFuzzer target: every diagnosis system's step on arbitrary inputs.
 *
 * The fuzzer's bytes choose a system and a saved state of the synthetic drive of
 * scenario.h, then a sequence of operations: step with one field replaced by arbitrary
 * float bits, with validity bits cleared, with a spike, or with the whole input struct
 * raw; reset, clear the DTCs, or re-initialise. After every step: every r, T, Tn
 * finite; T, Tn >= 0; the alarm bits exactly the tests with Tn > 1; diagnosis and DTC
 * within the system's faults; and a test that is invalid at a sample never raises its T
 * there (an invalid input cannot lead to an alarm).
 *
 * An execution is at most MAX_STEPS steps. What needs a long drive (tests becoming
 * valid once the clutch and the lags have settled, hold-offs ending after a restart, a
 * reset or a gear change) is in the saved states instead, each taken a few steps before
 * that moment, so that a short input reaches it. Under ASan an execution so costs tens
 * of microseconds instead of the ~0.7 ms of 512 steps from one warm state. */
#include <math.h>
#include "fuzz_common.h"
#include "hd_calib_default.h"
#include "hd_runtime.h"
#include "../scenario.h"

#define MAX_OPS 64
#define MAX_STEPS 64   /* per input */
#define WARM_K 1200    /* clutch settled, hold-offs over: every test valid */
#define LEAD 16        /* a saved state is this many steps before its moment */
#define N_SNAP 24
#define PHASE_N 8400   /* steps watched after a cold start or a reset: gears 1 to 6 */

/* The saved states of one system, made once (the harness may hold state; the core may
 * not): the warm drive, and along a cold start (hd_init at k = 0) and a reset (hd_reset
 * at WARM_K) the state LEAD steps before each moment at which a test's validity changes
 * or a dynamic test's hold-off ends (clutch settled, lags settled, the re-initialisation
 * (4.8) at each gear change). */
typedef struct {
    hd_state st;
    unsigned int seed;
    int32_t k;
} snap;

static snap snaps[HD_N_SYSTEMS][N_SNAP];
static int32_t n_snaps[HD_N_SYSTEMS];
static int snaps_done = 0;

static uint32_t holding(const hd_state *st)
{
    uint32_t m = 0u;
    int32_t i;
    for (i = 0; i < HD_MAX_TESTS; ++i) {
        m |= st->test[i].cusum.holdoff > 0 ? 1u << (uint32_t)i : 0u;
    }
    return m;
}

/* drive n steps from (st, seed, k), saving the state LEAD steps before each event */
static void watch(int32_t s, hd_state st, unsigned int seed, int32_t k, int32_t n, int32_t cap)
{
    static snap ring[LEAD];
    hd_input in;
    hd_output out;
    uint32_t valid = 0u, hold = holding(&st);
    int32_t i, last = -LEAD;
    for (i = 0; i < n && n_snaps[s] < cap; ++i) {
        snap *r = &ring[i % LEAD];
        r->st = st;
        r->seed = seed;
        r->k = k;
        scenario(k++, &seed, &in);
        hd_step(&st, &in, &out);
        if (i > 0 && (out.valid != valid || holding(&st) != hold) && i - last >= LEAD) {
            snaps[s][n_snaps[s]++] = ring[(i >= LEAD ? i - LEAD + 1 : 0) % LEAD];
            last = i;
        }
        valid = out.valid;
        hold = holding(&st);
    }
}

static void make_snaps(void)
{
    int32_t s, k;
    for (s = 0; s < HD_N_SYSTEMS; ++s) {
        hd_state st;
        unsigned int seed = 1u;
        hd_input in;
        hd_output out;
        FZ_REQUIRE(hd_init(&st, &hd_calib_default, s + 1) == HD_OK);
        watch(s, st, seed, 0, PHASE_N, N_SNAP - 8);
        for (k = 0; k < WARM_K; ++k) {
            scenario(k, &seed, &in);
            hd_step(&st, &in, &out);
        }
        snaps[s][n_snaps[s]++] = (snap){st, seed, WARM_K};
        hd_reset(&st);
        watch(s, st, seed, WARM_K, PHASE_N, N_SNAP);
    }
    snaps_done = 1;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fz_bytes b = {data, size};
    hd_state st;
    hd_output out;
    hd_input in;
    int32_t system = 1 + (int32_t)(fz_u8(&b) % HD_N_SYSTEMS), n_tests, i, k, op_n, steps = 0;
    uint32_t faults, sig[HD_MAX_TESTS];
    unsigned int seed;
    hd_real T_prev[HD_MAX_TESTS];
    const snap *from;

    if (!snaps_done) {
        make_snaps();
    }
    FZ_REQUIRE(hd_system_info(system, &n_tests, &faults, sig) == HD_OK);
    from = &snaps[system - 1][fz_u8(&b) % (uint32_t)n_snaps[system - 1]];
    st = from->st;
    seed = from->seed;
    k = from->k;
    for (i = 0; i < HD_MAX_TESTS; ++i) {
        T_prev[i] = st.test[i].cusum.T;
    }
    for (op_n = 0; op_n < MAX_OPS && b.n > 0 && steps < MAX_STEPS; ++op_n) {
        uint8_t op = fz_u8(&b);
        /* a run of plain steps moves the drive on, so that tests become valid */
        int32_t run = 1 + (int32_t)(fz_u8(&b) % 16u) * ((op & 0x80u) ? 4 : 1);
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
