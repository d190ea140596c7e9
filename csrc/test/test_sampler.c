/* Pure-C tests of hd_can and hd_sampler on the generated default matrix: what an ECU
 * team gets when it lifts csrc/ without Python. */
#include "hd_test_frames.h"
#include <string.h>
#include <math.h>
#include "hd_check.h"
#include "hd_can_default.h"
#include "hd_sampler.h"

#define CAP 5000
static int64_t k_[CAP];
static double t_[CAP], tc_[CAP], val_[CAP * HD_CAN_DEFAULT_N_SLOT];
static uint32_t valid_[CAP], stale_[CAP], win_[CAP];

static hd_smp_out out_with(int32_t cap)
{
    hd_smp_out o;
    o.cap = cap;
    o.n = 0;
    o.k = k_;
    o.t = t_;
    o.t_close = tc_;
    o.value = val_;
    o.valid = valid_;
    o.stale = stale_;
    o.window = win_;
    return o;
}

/* one frame of message i at t, every signal at raw value r */
static hd_can_frame frame_of(int32_t i, double t, uint64_t r, uint32_t cnt)
{
    return frame_with(i, t, r, cnt, 0);
}

static int32_t inputs[HD_CAN_DEFAULT_N_IN]; /* message index of each input */

static int32_t burst(hd_can_frame *f, double t0, uint32_t cnt, uint64_t raw)
{
    int32_t j;
    for (j = 0; j < HD_CAN_DEFAULT_N_IN; ++j) f[j] = frame_of(inputs[j], t0 + 3e-4 * j, raw, cnt);
    return HD_CAN_DEFAULT_N_IN;
}

/* raw value at the sample of slot s (its signal's scale and offset undone) */
static double raw_of_slot(int32_t s, double v)
{
    int32_t i;
    for (i = 0; i < hd_can_default.n_sig; ++i) {
        if (hd_can_default.sig[i].slot == s) {
            return (v - hd_can_default.sig[i].offset) / hd_can_default.sig[i].scale;
        }
    }
    return -1.0;
}

static int32_t slot_of(int32_t input, int32_t k)
{
    const hd_can_message *m = &hd_can_default.msg[inputs[input]];
    return hd_can_default.sig[m->sig0 + (uint32_t)k].slot;
}

/* Alignment (hd_sampler.h): bursts stamped within align_tol give the samples of the
 * unaligned sampler bit for bit; senders on their own phases, each sending raw values
 * that grow linearly in time, give samples in which every interpolated signal has the
 * raw value of one common instant, and the stepped slot the value of the frame before. */
static void test_alignment(const hd_smp_config *base)
{
    static double v0[CAP * HD_CAN_DEFAULT_N_SLOT];
    hd_smp_config a = *base, z = *base;
    hd_smp_state sa, sz;
    hd_smp_out o;
    hd_can_frame f[HD_CAN_DEFAULT_N_IN];
    int32_t k, j, n0, s, gear = slot_of(1, 0);
    a.align = 1;
    a.align_tol = 4.5e-4; /* frames 0.3 ms apart are back to back */
    a.align_lag = 2 * a.Ts;
    a.hold = 1u << (uint32_t)gear;
    CHECK(hd_smp_init(&sa, &a, &hd_can_default) == HD_OK);
    CHECK(hd_smp_init(&sz, &z, &hd_can_default) == HD_OK);
    {
        hd_smp_config bad = a;
        bad.align_lag = 2.0 * a.timeout;
        CHECK(hd_smp_init(&sa, &bad, &hd_can_default) == HD_ERR_ARG);
        bad = a;
        bad.hold = 1u << (uint32_t)HD_CAN_DEFAULT_N_SLOT;
        CHECK(hd_smp_init(&sa, &bad, &hd_can_default) == HD_ERR_ARG);
        bad = a;
        bad.align = 2;
        CHECK(hd_smp_init(&sa, &bad, &hd_can_default) == HD_ERR_ARG);
        CHECK(hd_smp_init(&sa, &a, &hd_can_default) == HD_OK);
    }
    /* bursts with values changing every sample */
    o = out_with(CAP);
    for (k = 0; k < 40; ++k) {
        n0 = burst(f, 0.00625 + k * 0.0125, (uint32_t)k, (uint64_t)(100 + 3 * k));
        CHECK(hd_smp_feed(&sz, &z, &hd_can_default, f, n0, &o) == n0);
    }
    CHECK(o.n == 40);
    memcpy(v0, val_, sizeof(double) * (size_t)(o.n * HD_CAN_DEFAULT_N_SLOT));
    o = out_with(CAP);
    for (k = 0; k < 40; ++k) {
        n0 = burst(f, 0.00625 + k * 0.0125, (uint32_t)k, (uint64_t)(100 + 3 * k));
        CHECK(hd_smp_feed(&sa, &a, &hd_can_default, f, n0, &o) == n0);
    }
    CHECK(o.n == 40 && memcmp(v0, val_, sizeof(double) * (size_t)(o.n * HD_CAN_DEFAULT_N_SLOT)) == 0);

    /* EEC1 (no counter) sent late in each period, its phase then slipping across the
     * window boundary: window 5 left without its frame, window 6 with two: skipped, not
     * lost; then a frame really missing: lost */
    CHECK(hd_smp_init(&sz, &z, &hd_can_default) == HD_OK);
    o = out_with(CAP);
    for (k = 0; k < 30; ++k) {
        double t0 = 0.00625 + k * 0.0125;
        for (j = 1; j < HD_CAN_DEFAULT_N_IN; ++j) {
            f[0] = frame_of(inputs[j], t0 + 3e-4 * j, 100, (uint32_t)k);
            CHECK(hd_smp_feed(&sz, &z, &hd_can_default, f, 1, &o) == 1);
        }
        if (k != 20) {
            f[0] = frame_of(inputs[0], t0 + (k < 5 ? 0.0063 : 0.0068), 100, (uint32_t)k);
            CHECK(hd_smp_feed(&sz, &z, &hd_can_default, f, 1, &o) == 1);
        }
        if (k == 6) {
            CHECK(sz.stats.lost[0] == 0 && o.n == 7); /* window 5 closed without EEC1 */
        }
    }
    CHECK(sz.stats.lost[0] == 1 && sz.stats.received[0] == 29);

    /* senders Ts / 10 apart: message j's k-th frame at k Ts + j Ts / 10 with raw value
     * 100 + 10 k + j, i.e. raw = 100 + 10 t / Ts for every message; the unaligned
     * sampler on the same frames as the contrast */
    CHECK(hd_smp_init(&sa, &a, &hd_can_default) == HD_OK);
    CHECK(hd_smp_init(&sz, &z, &hd_can_default) == HD_OK);
    o = out_with(CAP);
    for (k = 0; k < 12; ++k) {
        for (j = 0; j < HD_CAN_DEFAULT_N_IN; ++j) {
            f[j] = frame_of(inputs[j], k * 0.0125 + j * 0.00125, (uint64_t)(100 + 10 * k + j), (uint32_t)k);
        }
        CHECK(hd_smp_feed(&sz, &z, &hd_can_default, f, HD_CAN_DEFAULT_N_IN, &o) == HD_CAN_DEFAULT_N_IN);
    }
    n0 = o.n;
    memcpy(v0, val_, sizeof(double) * (size_t)(o.n * HD_CAN_DEFAULT_N_SLOT));
    o = out_with(CAP);
    for (k = 0; k < 12; ++k) {
        for (j = 0; j < HD_CAN_DEFAULT_N_IN; ++j) {
            f[j] = frame_of(inputs[j], k * 0.0125 + j * 0.00125, (uint64_t)(100 + 10 * k + j), (uint32_t)k);
        }
        CHECK(hd_smp_feed(&sa, &a, &hd_can_default, f, HD_CAN_DEFAULT_N_IN, &o) == HD_CAN_DEFAULT_N_IN);
    }
    CHECK(o.n >= 10 && o.n == n0);
    for (k = 3; k < o.n; ++k) {
        const double *v = &val_[(size_t)k * HD_CAN_DEFAULT_N_SLOT];
        double r0 = -1.0, lo = 1e9, hi = -1e9, tau;
        for (s = 0; s < HD_CAN_DEFAULT_N_SLOT; ++s) {
            double r = raw_of_slot(s, v[s]), rz = raw_of_slot(s, v0[(size_t)k * HD_CAN_DEFAULT_N_SLOT + (size_t)s]);
            if (s == gear) {
                continue;
            }
            if (r0 < 0.0) r0 = r;
            CHECK_NEAR(r, r0, 1e-6); /* one instant for every message */
            lo = rz < lo ? rz : lo;
            hi = rz > hi ? rz : hi;
        }
        CHECK(hi - lo >= 5.0); /* the latest values: up to a period apart */
        tau = (r0 - 100.0) / 10.0 * 0.0125; /* the common instant */
        CHECK(tau <= o.t_close[k] + 1e-12 && tau >= o.t_close[k] - a.align_lag - 1e-12);
        /* gear (ETC2, input 1, at k Ts + Ts / 10): the frame in effect at tau */
        CHECK_NEAR(raw_of_slot(gear, v[gear]), 100.0 + 10.0 * floor((tau - 0.00125) / 0.0125 + 1e-9) + 1.0, 1e-6);
    }
}

/* Schedule (hd_sampler.h): bursts every Ts with up to 3 ms of jitter per frame and one
 * burst in 50 lost keep every sample valid; a receiver that stalls 100 ms and then gets
 * the held frames back to back makes them off schedule: their messages' signals are
 * invalid from the stall's end for sched_hold, and valid again afterwards. */
static void test_schedule(const hd_smp_config *base)
{
    hd_smp_config c = *base;
    static hd_can_frame f[400 * HD_CAN_DEFAULT_N_IN];
    hd_smp_state st;
    hd_smp_out o;
    int32_t i, j, n = 0, k;
    const uint32_t all = (1u << (uint32_t)c.n_slot) - 1u;
    uint32_t seed = 7u;
    for (j = 0; j < HD_SMP_MAX_IN; ++j) c.cycle[j] = j < c.n_in ? c.Ts : 0.0;
    c.sched_hold = 2.0 * c.Ts;
    for (i = 0; i < 400; ++i) {
        if (i % 50 == 25) continue; /* a lost burst */
        for (j = 0; j < c.n_in; ++j) {
            seed = seed * 1103515245u + 12345u;
            f[n++] = frame_of(inputs[j], 0.00625 + 0.0125 * i + 3e-4 * j + 3e-3 * (double)(seed >> 16) / 65536.0,
                              100, (uint32_t)i & 15u);
        }
    }
    /* in time order (the jitter may swap two frames of one burst, never of one message) */
    for (i = 1; i < n; ++i) {
        hd_can_frame x = f[i];
        for (j = i - 1; j >= 0 && f[j].t > x.t; --j) f[j + 1] = f[j];
        f[j + 1] = x;
    }
    CHECK(hd_smp_init(&st, &c, &hd_can_default) == HD_OK);
    o = out_with(CAP);
    CHECK(hd_smp_feed(&st, &c, &hd_can_default, f, n, &o) == n);
    CHECK(st.stats.off_schedule_frames == 0 && st.stats.off_schedule_samples == 0);
    for (k = 0; k < o.n; ++k) CHECK(o.stale[k] != 0u || o.valid[k] == all);

    /* the stall: the frames of [1.0, 1.1) s come at 1.1 s, 20 us apart */
    n = 0;
    for (i = 0; i < 200; ++i) {
        for (j = 0; j < c.n_in; ++j) f[n++] = frame_of(inputs[j], 0.00625 + 0.0125 * i + 3e-4 * j, 100, (uint32_t)i & 15u);
    }
    {
        double end = 1.1, t = end;
        for (i = 0; i < n; ++i) {
            if (f[i].t >= 1.0 && f[i].t < end) {
                f[i].t = t;
                t += 2e-5;
            } else if (f[i].t >= end && f[i].t < t) {
                f[i].t = t; /* still back to back */
                t += 2e-5;
            }
        }
    }
    CHECK(hd_smp_init(&st, &c, &hd_can_default) == HD_OK);
    o = out_with(CAP);
    CHECK(hd_smp_feed(&st, &c, &hd_can_default, f, n, &o) == n);
    CHECK(st.stats.off_schedule_frames > 50);
    CHECK(st.stats.off_schedule_samples > 0 && st.stats.off_schedule_samples < 20);
    for (k = 0; k < o.n; ++k) {
        const bool on = o.t_close[k] < 1.0999 || o.t_close[k] > 1.1 + 0.0125 * 12.0;
        if (on) CHECK(o.valid[k] == all);
    }
    CHECK(o.valid[o.n - 1] == all);
    /* the grid keeps time through it: the clump closes one window, not one per burst */
    CHECK(o.n == 200 && o.k[o.n - 1] == 199);
    /* without the cycle times, nothing is checked */
    for (j = 0; j < HD_SMP_MAX_IN; ++j) c.cycle[j] = 0.0;
    CHECK(hd_smp_init(&st, &c, &hd_can_default) == HD_OK);
    o = out_with(CAP);
    CHECK(hd_smp_feed(&st, &c, &hd_can_default, f, n, &o) == n);
    CHECK(st.stats.off_schedule_frames == 0);
    /* a cycle needs sched_hold >= Ts */
    c.cycle[0] = c.Ts;
    c.sched_hold = c.Ts / 2.0;
    CHECK(hd_smp_init(&st, &c, &hd_can_default) == HD_ERR_ARG);
}

int main(void)
{
    hd_smp_config cfg = {0.0125, 5 * 0.0125, 60.0, 1, HD_CAN_DEFAULT_N_IN, HD_CAN_DEFAULT_N_SLOT, 0.0, 0, 0.0, 0.0, 0u,
                         {0.0}, 0.0};
    hd_smp_state st;
    hd_smp_out o;
    hd_can_frame f[64];
    int32_t i, n, msg, cnt;
    uint64_t u;
    double v;

    for (i = 0; i < hd_can_default.n_msg; ++i) {
        if (hd_can_default.msg[i].input >= 0) inputs[hd_can_default.msg[i].input] = i;
    }
    CHECK(hd_can_check(&hd_can_default) == HD_OK);
    CHECK(hd_smp_init(&st, &cfg, &hd_can_default) == HD_OK);
    CHECK(hd_smp_init(NULL, &cfg, &hd_can_default) == HD_ERR_ARG);
    {
        hd_smp_config bad = cfg;
        bad.Ts = 0.0;
        CHECK(hd_smp_init(&st, &bad, &hd_can_default) == HD_ERR_ARG);
        bad = cfg;
        bad.max_gap = cfg.Ts / 2.0; /* shorter than a period */
        CHECK(hd_smp_init(&st, &bad, &hd_can_default) == HD_ERR_ARG);
        bad.max_gap = cfg.Ts * (HD_SMP_MAX_GAP_SAMPLES + 1.0); /* unbounded samples per frame */
        CHECK(hd_smp_init(&st, &bad, &hd_can_default) == HD_ERR_ARG);
        CHECK(hd_smp_init(&st, &cfg, &hd_can_default) == HD_OK);
    }
    {
        /* a slot on a signal of a non-input message, beyond the slot bits: refused, and
         * (under the sanitizer build) without shifting a 32-bit value by the slot */
        static hd_can_matrix mx;
        int32_t j;
        mx = hd_can_default;
        for (j = 0; j < mx.n_msg && mx.msg[j].input >= 0; ++j) {
        }
        CHECK(j < mx.n_msg);
        mx.sig[mx.msg[j].sig0].slot = 40;
        CHECK(hd_smp_init(&st, &cfg, &mx) == HD_ERR_ARG);
        CHECK(hd_smp_init(&st, &cfg, &hd_can_default) == HD_OK);
    }

    /* decoding: PGN lookup ignores priority and source address; checksum and DLC checked */
    f[0] = frame_of(inputs[2], 0.0, 1000, 3);
    CHECK(hd_can_classify(&hd_can_default, &f[0], &msg, &u, &cnt) == HD_CAN_OK && cnt == 3);
    CHECK(hd_can_signal_value(&hd_can_default.sig[hd_can_default.msg[msg].sig0], u, &v));
    CHECK_NEAR(v, 1000 * 0.05 - 1600.0, 1e-9);
    f[1] = f[0];
    f[1].id = (f[1].id & ~0xFFu) | 0x33u;
    f[1].id = (f[1].id & 0x03FFFFFFu) | (0x06u << 26);
    CHECK(hd_can_classify(&hd_can_default, &f[1], &msg, &u, &cnt) == HD_CAN_OK);
    f[1] = f[0];
    f[1].data[0] ^= 0x01u;
    CHECK(hd_can_classify(&hd_can_default, &f[1], &msg, &u, &cnt) == HD_CAN_BAD_CRC);
    f[1] = f[0];
    f[1].dlc = 7;
    CHECK(hd_can_classify(&hd_can_default, &f[1], &msg, &u, &cnt) == HD_CAN_BAD_DLC);
    f[1] = f[0];
    f[1].ext = 0;
    CHECK(hd_can_classify(&hd_can_default, &f[1], &msg, &u, &cnt) == HD_CAN_UNKNOWN_ID);
    f[1] = f[0];
    f[1].flags = HD_CAN_FLAG_ERROR;
    CHECK(hd_can_classify(&hd_can_default, &f[1], &msg, &u, &cnt) == HD_CAN_ERROR_FRAME);
    f[1] = frame_of(inputs[2], 0.0, 0xFFFF, 3); /* not available */
    CHECK(hd_can_classify(&hd_can_default, &f[1], &msg, &u, &cnt) == HD_CAN_OK);
    CHECK(!hd_can_signal_value(&hd_can_default.sig[hd_can_default.msg[msg].sig0], u, &v));

    /* a burst of every input closes its window at once; its sample holds every value */
    o = out_with(CAP);
    n = burst(f, 0.00625, 0, 100);
    CHECK(hd_smp_feed(&st, &cfg, &hd_can_default, f, n, &o) == n);
    CHECK(o.n == 1 && o.k[0] == 0 && o.valid[0] == (1u << HD_CAN_DEFAULT_N_SLOT) - 1u);
    CHECK_NEAR(o.t[0], 0.0, 1e-12);
    CHECK(o.t_close[0] == f[n - 1].t && o.stale[0] == 0u);

    /* ten windows later (frames lost): nine stale-free held samples, then stale */
    o = out_with(CAP);
    n = burst(f, 0.00625 + 10 * 0.0125, 10, 100);
    CHECK(hd_smp_feed(&st, &cfg, &hd_can_default, f, n, &o) == n);
    CHECK(o.n == 10);
    CHECK(o.stale[3] == 0u && o.stale[5] == (1u << HD_CAN_DEFAULT_N_IN) - 1u);
    CHECK(o.valid[9] == (1u << HD_CAN_DEFAULT_N_SLOT) - 1u);
    CHECK(st.stats.lost[2] == 9 && st.stats.lost[0] == 0); /* counter vs no counter */

    /* a full output stops feeding; the rest goes in with an emptied one */
    o = out_with(3);
    n = burst(f, 0.00625 + 20 * 0.0125, 4, 100);
    CHECK(hd_smp_feed(&st, &cfg, &hd_can_default, f, n, &o) == HD_SMP_ERR_FULL);
    o = out_with(CAP);
    CHECK(hd_smp_feed(&st, &cfg, &hd_can_default, f, n, &o) == n && o.n == 10);

    /* an hour of silence: the grid is anchored anew, nothing emitted for the gap */
    o = out_with(CAP);
    n = burst(f, 3600.0, 5, 100);
    CHECK(hd_smp_feed(&st, &cfg, &hd_can_default, f, n, &o) == n);
    CHECK(o.n == 1 && st.stats.restarts == 1 && o.k[0] == 0);
    CHECK(hd_smp_flush(&st, &cfg, &o) == 0);
    test_alignment(&cfg);
    test_schedule(&cfg);
    DONE("test_sampler");
}
