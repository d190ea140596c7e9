/* libFuzzer target: the CAN decode and the sampler on arbitrary frames.
 *
 * The fuzzer's bytes give a timing (timeout, max_gap, close_early) and a frame stream:
 * times stepping by arbitrary amounts (back, forward, huge, NaN), and frames of the
 * default matrix (hd_test_frames.h: any raw values, counter and checksum filled in, so
 * the counters, the schedule rule and alignment see frames they use), those with any
 * DLC and payload, or arbitrary ids, DLC, flags and payload. The stream goes through one sampler
 * in one call and through a second one in chunks of arbitrary sizes with a small output
 * that fills up. Properties: both give the same samples, bit for bit, and the same
 * counts (chunking never matters); sample times go back only at a restart;
 * times are finite; a held value marked valid is finite; one call never emits more than
 * max_gap / Ts + 2 samples per frame it consumed (bounded work per frame). */
#include <math.h>
#include "fuzz_common.h"
#include "hd_can_default.h"
#include "hd_sampler.h"
#include "hd_test_frames.h"

#define MAX_FRAMES 512
#define TS 0.0125
#define MAX_GAP_N 160 /* max_gap of at most 2 s here, to keep the buffers small */
#define CAP_ALL (MAX_FRAMES * (MAX_GAP_N + 3) + 8)

static hd_can_frame frames[MAX_FRAMES];
static int64_t k_a[CAP_ALL], k_b[CAP_ALL];
static double t_a[CAP_ALL], t_b[CAP_ALL], tc_a[CAP_ALL], tc_b[CAP_ALL];
static double v_a[(size_t)CAP_ALL * HD_SMP_MAX_SLOT], v_b[(size_t)CAP_ALL * HD_SMP_MAX_SLOT];
static uint32_t valid_a[CAP_ALL], valid_b[CAP_ALL], stale_a[CAP_ALL], stale_b[CAP_ALL];
static uint32_t win_a[CAP_ALL], win_b[CAP_ALL];

static hd_smp_out out_of(int64_t *k, double *t, double *tc, double *v, uint32_t *valid, uint32_t *stale,
                         uint32_t *win, int32_t cap)
{
    hd_smp_out o;
    o.cap = cap;
    o.n = 0;
    o.k = k;
    o.t = t;
    o.t_close = tc;
    o.value = v;
    o.valid = valid;
    o.stale = stale;
    o.window = win;
    return o;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fz_bytes b = {data, size};
    hd_smp_config cfg;
    static hd_smp_state sa, sb;
    hd_smp_out oa, ob;
    int32_t n = 0, i, done, total_b = 0, cap_b;
    int64_t backs = 0;
    int32_t n_in = 0, n_slot = 0;
    uint8_t how0;
    double t = 1000.0;
    const hd_can_matrix *mx = &hd_can_default;

    for (i = 0; i < mx->n_msg; ++i) {
        if (mx->msg[i].input >= n_in) n_in = mx->msg[i].input + 1;
    }
    for (i = 0; i < mx->n_sig; ++i) {
        if (mx->sig[i].slot >= n_slot) n_slot = mx->sig[i].slot + 1;
    }
    cfg.Ts = TS;
    cfg.timeout = TS * (double)(1 + fz_u8(&b) % 16u);
    cfg.max_gap = TS * (double)(1 + fz_u8(&b) % MAX_GAP_N);
    how0 = fz_u8(&b);
    cfg.close_early = (int32_t)(how0 & 1u);
    cfg.grace = (how0 & 2u) != 0u ? TS / 4.0 : 0.0; /* the grace of a spread burst, or none */
    cfg.n_in = n_in;
    cfg.n_slot = n_slot;
    cfg.align = (int32_t)((how0 >> 2) & 1u); /* every sample at the common instant, or the latest values */
    cfg.align_tol = (how0 & 8u) != 0u ? (double)n_in * 3e-4 : 0.0;
    cfg.align_lag = cfg.timeout < 2.0 * TS ? cfg.timeout : 2.0 * TS;
    cfg.hold = (how0 & 16u) != 0u ? 1u : 0u;
    for (i = 0; i < HD_SMP_MAX_IN; ++i) {
        cfg.cycle[i] = (how0 & 32u) != 0u ? TS : 0.0; /* the schedule rule, or none */
    }
    cfg.sched_hold = 2.0 * TS;
    FZ_REQUIRE(hd_smp_init(&sa, &cfg, mx) == HD_OK && hd_smp_init(&sb, &cfg, mx) == HD_OK);

    while (n < MAX_FRAMES && b.n > 0) {
        hd_can_frame *f = &frames[n++];
        uint8_t how = fz_u8(&b);
        int16_t step;
        fz_take(&b, &step, sizeof step);
        if ((how & 0x0Fu) == 0x0Fu) {
            t += (double)step * 1e3; /* a jump, back or forward */
        } else if ((how & 0x0Fu) == 0x0Eu) {
            t = (how & 0x10u) ? NAN : INFINITY;
        } else {
            if (!isfinite(t)) t = 1000.0;
            t += (double)step * 1e-5;
        }
        if (how & 0x20u) {
            int32_t mi = (int32_t)(fz_u8(&b) % (uint32_t)mx->n_msg);
            uint64_t raw;
            uint8_t cnt = fz_u8(&b);
            fz_take(&b, &raw, sizeof raw);
            *f = frame_with(mi, t, raw, cnt, (cnt & 0x10u) != 0u);
            if (how & 0x40u) { /* the same id, any DLC and payload */
                f->dlc = fz_u8(&b);
                fz_take(&b, f->data, 8);
            }
        } else {
            memset(f, 0, sizeof *f);
            f->t = t;
            f->id = fz_u32(&b);
            f->ext = fz_u8(&b);
            f->dlc = fz_u8(&b);
            fz_take(&b, f->data, 8);
        }
        f->flags = (how & 0x80u) ? fz_u8(&b) : 0u;
        f->channel = 0;
    }

    /* A: all frames in one call, an output that holds everything */
    oa = out_of(k_a, t_a, tc_a, v_a, valid_a, stale_a, win_a, CAP_ALL);
    FZ_REQUIRE(hd_smp_feed(&sa, &cfg, mx, frames, n, &oa) == n);
    FZ_REQUIRE(hd_smp_flush(&sa, &cfg, &oa) >= 0);
    FZ_REQUIRE((double)oa.n <= (double)n * (cfg.max_gap / TS + 2.0) + 1.0);

    /* B: chunks of arbitrary sizes into an output just large enough for one frame */
    cap_b = (int32_t)(cfg.max_gap / TS) + 3 + (int32_t)(fz_u8(&b) % 64u);
    done = 0;
    while (done < n) {
        int32_t chunk = 1 + (int32_t)(fz_u8(&b) % 32u), got;
        if (chunk > n - done) chunk = n - done;
        ob = out_of(k_b + total_b, t_b + total_b, tc_b + total_b, v_b + (size_t)total_b * (size_t)n_slot,
                    valid_b + total_b, stale_b + total_b, win_b + total_b, cap_b);
        got = hd_smp_feed(&sb, &cfg, mx, frames + done, chunk, &ob);
        FZ_REQUIRE(got >= 1 && got <= chunk);
        FZ_REQUIRE((double)ob.n <= (double)got * (cfg.max_gap / TS + 2.0));
        done += got;
        total_b += ob.n;
    }
    ob = out_of(k_b + total_b, t_b + total_b, tc_b + total_b, v_b + (size_t)total_b * (size_t)n_slot,
                valid_b + total_b, stale_b + total_b, win_b + total_b, cap_b);
    FZ_REQUIRE(hd_smp_flush(&sb, &cfg, &ob) >= 0);
    total_b += ob.n;

    FZ_REQUIRE(total_b == oa.n);
    FZ_REQUIRE(memcmp(&sa.stats, &sb.stats, sizeof sa.stats) == 0);
    for (i = 0; i < oa.n; ++i) {
        int32_t s;
        FZ_REQUIRE(k_a[i] == k_b[i] && valid_a[i] == valid_b[i] && stale_a[i] == stale_b[i]);
        FZ_REQUIRE(memcmp(&t_a[i], &t_b[i], sizeof(double)) == 0 && isfinite(t_a[i]));
        if (i > 0 && !(t_a[i] > t_a[i - 1])) {
            backs++; /* time goes back only where the grid was anchored anew */
        }
        for (s = 0; s < n_slot; ++s) {
            if (valid_a[i] & (1u << (uint32_t)s)) {
                const double va = v_a[(size_t)i * (size_t)n_slot + (size_t)s];
                FZ_REQUIRE(isfinite(va));
                FZ_REQUIRE(memcmp(&va, &v_b[(size_t)i * (size_t)n_slot + (size_t)s], sizeof va) == 0);
            }
        }
    }
    FZ_REQUIRE(backs <= sa.stats.restarts);
    FZ_REQUIRE(sa.stats.samples == oa.n);
    return 0;
}
