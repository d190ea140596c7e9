/* pil_runner.c - processor-in-the-loop runner: golden vectors in, outputs out, streamed.
 *
 * The same file is built for the board (arm-none-eabi, semihosting file I/O) and for the
 * host (the x86 reference). It reads a vector file record by record and writes what the
 * core answers to an output file, so a drive of any length passes through a few KiB of
 * the board's RAM. port/pil/pil.py writes the vectors, runs both builds and compares the
 * two output files byte for byte. Record layouts: docs/porting.md, "Running the PIL
 * test on your own board".
 *
 * Every diagnosis system (1 .. HD_N_SYSTEMS) runs side by side on the default
 * calibration (const, in flash); the sampler runs on the default CAN matrix, and each
 * sample it emits is stepped through every system, as the ECU node does.
 *
 * On the board it also measures, around each hd_step and hd_smp_feed call, the SysTick
 * ticks (qemu -icount: a fixed number of instructions per tick, calibrated at start)
 * and the stack used (the region below the stack pointer painted before the call).
 *
 * usage (host): pil_runner VECTORS OUTPUTS; on the board the names are fixed:
 * vectors.bin and outputs.bin in qemu's working directory.
 */
#include "hd_runtime.h"
#include "hd_calib_default.h"
#include "hd_sampler.h"
#include "hd_can_default.h"
#include "pil_target.h"
#include <stdio.h>
#include <string.h>

#define PIL_MAGIC 0x56504448u /* "HDPV" */
#define PIL_VERSION 1u
#define N_SYS HD_N_SYSTEMS
#define SMP_CAP 4810          /* >= max_gap / Ts + 3 for max_gap 60 s, Ts 12.5 ms */
#define PROBE_BYTES 1024u     /* stack painted below the caller's stack pointer (2x the worst seen) */
#define PAINT 0xC5C5C5C5u
#define IO_BUF 8192

/* --- little-endian byte streams ------------------------------------------------------ */
static FILE *fin, *fout;
static char in_buf[IO_BUF], out_buf[IO_BUF];
static int io_error;

static void get_bytes(uint8_t *b, size_t n)
{
    if (fread(b, 1, n, fin) != n) {
        memset(b, 0, n);
        io_error = 1;
    }
}

static uint32_t get_u32(void)
{
    uint8_t b[4];
    get_bytes(b, 4);
    return (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) | ((uint32_t)b[3] << 24);
}

static uint64_t get_u64(void)
{
    uint64_t lo = get_u32();
    return lo | ((uint64_t)get_u32() << 32);
}

static float get_f32(void)
{
    uint32_t u = get_u32();
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

static double get_f64(void)
{
    uint64_t u = get_u64();
    double d;
    memcpy(&d, &u, sizeof d);
    return d;
}

static void put_u32(uint32_t v)
{
    uint8_t b[4] = {(uint8_t)v, (uint8_t)(v >> 8), (uint8_t)(v >> 16), (uint8_t)(v >> 24)};
    if (fwrite(b, 1, 4, fout) != 4) {
        io_error = 1;
    }
}

static void put_u64(uint64_t v)
{
    put_u32((uint32_t)v);
    put_u32((uint32_t)(v >> 32));
}

static void put_i32(int32_t v) { put_u32((uint32_t)v); }

static void put_real(hd_real x)
{
#ifdef HD_REAL_DOUBLE
    uint64_t u;
    memcpy(&u, &x, sizeof u);
    put_u64(u);
#else
    uint32_t u;
    memcpy(&u, &x, sizeof u);
    put_u32(u);
#endif
}

static void put_f64(double x)
{
    uint64_t u;
    memcpy(&u, &x, sizeof u);
    put_u64(u);
}

static void put_tag(char c)
{
    if (fputc(c, fout) == EOF) {
        io_error = 1;
    }
}

/* --- budgets (board only) ------------------------------------------------------------ */
typedef struct {
    uint64_t calls;
    uint64_t ticks;
    uint32_t ticks_max;
    uint32_t stack_max;
} budget;

static budget b_step[N_SYS], b_all, b_ch4, b_feed;

static void account(budget *b, uint32_t ticks, uint32_t stack)
{
    b->calls++;
    b->ticks += ticks;
    if (ticks > b->ticks_max) {
        b->ticks_max = ticks;
    }
    if (stack > b->stack_max) {
        b->stack_max = stack;
    }
}

#if PIL_ON_TARGET
#define PAINT_BELOW_SP(lo, hi)                                                     \
    volatile uint32_t *hi = (volatile uint32_t *)pil_sp();                         \
    volatile uint32_t *lo = hi - PROBE_BYTES / 4u;                                  \
    do {                                                                           \
        volatile uint32_t *p_;                                                     \
        for (p_ = lo; p_ < hi; p_++) {                                             \
            *p_ = PAINT;                                                           \
        }                                                                          \
    } while (0)

static uint32_t stack_used(volatile uint32_t *lo, volatile uint32_t *hi)
{
    volatile uint32_t *p = lo;
    while (p < hi && *p == PAINT) {
        p++;
    }
    return (uint32_t)((uintptr_t)hi - (uintptr_t)p);
}
#endif

/* hd_step with its ticks and stack; returns the ticks. */
__attribute__((noinline)) static uint32_t measured_step(hd_state *st, const hd_input *in, hd_output *out,
                                                        budget *b)
{
    uint32_t t0, t1, stack = 0u;
#if PIL_ON_TARGET
    PAINT_BELOW_SP(lo, hi);
#endif
    t0 = pil_clock_now();
    hd_step(st, in, out);
    t1 = pil_clock_now();
#if PIL_ON_TARGET
    stack = stack_used(lo, hi);
#endif
    account(b, pil_clock_ticks(t0, t1), stack);
    return pil_clock_ticks(t0, t1);
}

__attribute__((noinline)) static int32_t measured_feed(hd_smp_state *st, const hd_smp_config *cfg,
                                                       const hd_can_frame *f, hd_smp_out *out)
{
    uint32_t t0, t1, stack = 0u;
    int32_t rc;
#if PIL_ON_TARGET
    PAINT_BELOW_SP(lo, hi);
#endif
    t0 = pil_clock_now();
    rc = hd_smp_feed(st, cfg, &hd_can_default, f, 1, out);
    t1 = pil_clock_now();
#if PIL_ON_TARGET
    stack = stack_used(lo, hi);
#endif
    account(&b_feed, pil_clock_ticks(t0, t1), stack);
    return rc;
}

/* --- the systems ---------------------------------------------------------------------- */
static hd_state sys_state[N_SYS];
static hd_smp_state smp;
static hd_smp_config smp_cfg;
static int smp_ready;

static int64_t s_k[SMP_CAP];
static double s_t[SMP_CAP], s_tc[SMP_CAP], s_val[SMP_CAP * HD_SMP_MAX_SLOT];
static uint32_t s_valid[SMP_CAP], s_stale[SMP_CAP], s_win[SMP_CAP];
static hd_smp_out smp_out = {SMP_CAP, 0, s_k, s_t, s_tc, s_val, s_valid, s_stale, s_win};

static void put_output(const hd_output *o)
{
    int i;
    for (i = 0; i < HD_MAX_TESTS; i++) {
        put_real(o->r[i]);
    }
    for (i = 0; i < HD_MAX_TESTS; i++) {
        put_real(o->T[i]);
    }
    for (i = 0; i < HD_MAX_TESTS; i++) {
        put_real(o->Tn[i]);
    }
    put_u32(o->valid);
    put_u32(o->alarm);
    put_u32(o->diag);
    put_i32(o->diag_status);
    put_u32(o->dtc);
}

/* The same systems in twin states, stepped together by hd_step_all (what one 12.5 ms
 * task that runs every system calls): its cost is the "all" budget, and its outputs must
 * be those of hd_step on each system, bit for bit. */
static hd_state all_state[N_SYS];
static hd_state *all_ptr[N_SYS];
static unsigned long all_mismatch;
/* and the three systems of chapter 4 (DS1-DS3) alone, the ECU's smaller task */
#define N_CH4 3
static hd_state ch4_state[N_CH4];
static hd_state *ch4_ptr[N_CH4];

/* One hd_step_all over `n` states, its time and stack booked in `b`. */
__attribute__((noinline)) static void measured_many(hd_state *const *states, int32_t n, budget *b,
                                                    const hd_input *in, hd_output *out)
{
    uint32_t t0, t1, stack = 0u;
#if PIL_ON_TARGET
    PAINT_BELOW_SP(lo, hi);
#endif
    t0 = pil_clock_now();
    (void)hd_step_all(states, n, in, out);
    t1 = pil_clock_now();
#if PIL_ON_TARGET
    stack = stack_used(lo, hi);
#endif
    account(b, pil_clock_ticks(t0, t1), stack);
}

/* Step every system on one input; write their outputs. */
static void step_all(const hd_input *in)
{
    hd_output out[N_SYS], together[N_SYS], ch4[N_CH4];
    int s;
    for (s = 0; s < N_SYS; s++) {
        (void)measured_step(&sys_state[s], in, &out[s], &b_step[s]);
        put_output(&out[s]);
    }
    measured_many(all_ptr, N_SYS, &b_all, in, together);
    measured_many(ch4_ptr, N_CH4, &b_ch4, in, ch4);
    for (s = 0; s < N_SYS; s++) {
        if (memcmp(&out[s], &together[s], sizeof out[s]) != 0 ||
            (s < N_CH4 && memcmp(&out[s], &ch4[s], sizeof out[s]) != 0)) {
            all_mismatch++;
        }
    }
}

static void key_on(void)
{
    int s;
    put_tag('k');
    for (s = 0; s < N_SYS; s++) {
        put_i32(hd_init(&sys_state[s], &hd_calib_default, s + 1));
        (void)hd_init(&all_state[s], &hd_calib_default, s + 1);
        all_ptr[s] = &all_state[s];
        if (s < N_CH4) {
            (void)hd_init(&ch4_state[s], &hd_calib_default, s + 1);
            ch4_ptr[s] = &ch4_state[s];
        }
    }
}

/* One 80 Hz sample of the sampler as an hd_input: slots 0 .. HD_N_INPUTS - 1 are its
 * fields (hd_can_default.h), in the order of hd_input. */
static void sample_input(const hd_smp_out *o, int32_t i, hd_input *in)
{
    hd_real *f[HD_N_INPUTS] = {
        &in->gear, &in->clutch_ped, &in->U_em_ctrl, &in->T_em_req, &in->ice_ctrl, &in->T_b_ctrl,
        &in->alpha, &in->soc_ctrl, &in->m_f_r, &in->w_gb_sens, &in->w_e_sens, &in->w_em_sens,
        &in->I_b_sens, &in->I_em_sens, &in->U_em_sens, &in->T_em_sens, &in->U_b_sens_a, &in->U_b_sens_b,
    };
    int j;
    in->valid = o->valid[i] & (uint32_t)HD_IN_ALL_VALID;
    for (j = 0; j < HD_N_INPUTS; j++) {
        *f[j] = ((in->valid >> j) & 1u) != 0u ? (hd_real)o->value[i * smp_cfg.n_slot + j] : (hd_real)0;
    }
}

/* Samples the sampler emitted: each written, then stepped through every system. */
static void put_samples(int32_t rc)
{
    int32_t i, j;
    hd_input in;
    put_i32(rc);
    put_i32(smp_out.n);
    for (i = 0; i < smp_out.n; i++) {
        put_u64((uint64_t)smp_out.k[i]);
        put_f64(smp_out.t[i]);
        put_f64(smp_out.t_close[i]);
        for (j = 0; j < smp_cfg.n_slot; j++) {
            put_f64(smp_out.valid[i] >> j & 1u ? smp_out.value[i * smp_cfg.n_slot + j] : 0.0);
        }
        put_u32(smp_out.valid[i]);
        put_u32(smp_out.stale[i]);
        put_u32(smp_out.window[i]);
        sample_input(&smp_out, i, &in);
        step_all(&in);
    }
    smp_out.n = 0;
}

static void put_stats(const hd_smp_stats *s)
{
    int i;
    const int64_t head[11] = {s->frames_in, s->frames_used, s->frames_other, s->unknown_ids, s->bad_dlc,
                              s->bad_checksum, s->bad_time, s->error_frames, s->late_frames, s->restarts,
                              s->samples};
    for (i = 0; i < 11; i++) {
        put_u64((uint64_t)head[i]);
    }
    for (i = 0; i < HD_SMP_MAX_IN; i++) {
        put_u64((uint64_t)s->received[i]);
    }
    for (i = 0; i < HD_SMP_MAX_IN; i++) {
        put_u64((uint64_t)s->lost[i]);
    }
    for (i = 0; i < HD_CAN_MAX_SIG; i++) {
        put_u64((uint64_t)s->invalid_values[i]);
    }
}

/* --- records -------------------------------------------------------------------------- */
typedef struct {
    uint64_t records, steps, frames, samples;
} counts;

/* One record; returns 0 at the end ('Q' or end of file), 1 to go on, -1 on a bad record. */
static int record(counts *c)
{
    int tag = fgetc(fin);
    int s;
    c->records++;
    switch (tag) {
    case 'K': /* key on: hd_init every system */
        key_on();
        return 1;
    case 'S': { /* one sample of inputs */
        hd_input in;
        hd_real *f[HD_N_INPUTS] = {
            &in.gear, &in.clutch_ped, &in.U_em_ctrl, &in.T_em_req, &in.ice_ctrl, &in.T_b_ctrl,
            &in.alpha, &in.soc_ctrl, &in.m_f_r, &in.w_gb_sens, &in.w_e_sens, &in.w_em_sens,
            &in.I_b_sens, &in.I_em_sens, &in.U_em_sens, &in.T_em_sens, &in.U_b_sens_a, &in.U_b_sens_b,
        };
        int j;
        for (j = 0; j < HD_N_INPUTS; j++) {
            *f[j] = (hd_real)get_f32();
        }
        in.valid = get_u32();
        put_tag('s');
        step_all(&in);
        c->steps++;
        return 1;
    }
    case 'R': /* restart of the generators and CUSUMs (hd_reset), DTCs kept */
        for (s = 0; s < N_SYS; s++) {
            hd_reset(&sys_state[s]);
            hd_reset(&all_state[s]);
            if (s < N_CH4) {
                hd_reset(&ch4_state[s]);
            }
        }
        return 1;
    case 'C': /* DM11: clear the confirmed trouble codes */
        for (s = 0; s < N_SYS; s++) {
            hd_clear_dtc(&sys_state[s]);
            hd_clear_dtc(&all_state[s]);
            if (s < N_CH4) {
                hd_clear_dtc(&ch4_state[s]);
            }
        }
        return 1;
    case 'M': /* sampler configuration, on the default CAN matrix */
        smp_cfg.Ts = get_f64();
        smp_cfg.timeout = get_f64();
        smp_cfg.max_gap = get_f64();
        smp_cfg.close_early = (int32_t)get_u32();
        smp_cfg.n_in = (int32_t)get_u32();
        smp_cfg.n_slot = (int32_t)get_u32();
        put_tag('m');
        if (smp_cfg.max_gap / smp_cfg.Ts + 3.0 > (double)SMP_CAP || smp_cfg.n_slot > HD_SMP_MAX_SLOT) {
            put_i32(HD_ERR_ARG); /* this runner's output buffer is too small for it */
            smp_ready = 0;
        } else {
            int32_t rc = hd_smp_init(&smp, &smp_cfg, &hd_can_default);
            put_i32(rc);
            smp_ready = rc == HD_OK;
        }
        smp_out.n = 0;
        return 1;
    case 'F': { /* one received frame */
        hd_can_frame f;
        f.t = get_f64();
        f.id = get_u32();
        get_bytes(&f.ext, 1);
        get_bytes(&f.flags, 1);
        get_bytes(&f.dlc, 1);
        get_bytes(&f.channel, 1);
        get_bytes(f.data, 8);
        put_tag('f');
        put_samples(smp_ready ? measured_feed(&smp, &smp_cfg, &f, &smp_out) : HD_ERR_ARG);
        c->frames++;
        c->samples = (uint64_t)smp.stats.samples;
        return 1;
    }
    case 'E': /* end of the frame stream: flush, then the sampler's counters */
        put_tag('e');
        put_samples(smp_ready ? hd_smp_flush(&smp, &smp_cfg, &smp_out) : HD_ERR_ARG);
        put_stats(&smp.stats);
        c->samples = (uint64_t)smp.stats.samples;
        return 1;
    case 'Q':
    case EOF:
        return 0;
    default:
        return -1;
    }
}

static void print_budget(const char *what, int sys, const budget *b)
{
    printf("budget %s %d calls %lu ticks %lu ticks_max %lu stack_max %lu\n", what, sys, (unsigned long)b->calls,
           (unsigned long)b->ticks, (unsigned long)b->ticks_max, (unsigned long)b->stack_max);
}

/* Ticks of the measurement itself and instructions per tick (qemu -icount shift=0 runs
 * one instruction per ns; SysTick counts the 25 MHz processor clock). */
static void calibrate(void)
{
    uint32_t t0, t1, ticks = 0u;
    int i;
    const uint32_t n = 1000000u;
    t0 = pil_clock_now();
    pil_spin(n);
    t1 = pil_clock_now();
    printf("clock spin_insn %lu spin_ticks %lu\n", (unsigned long)(2u * n), (unsigned long)pil_clock_ticks(t0, t1));
    for (i = 0; i < 10000; i++) {
        t0 = pil_clock_now();
        t1 = pil_clock_now();
        ticks += pil_clock_ticks(t0, t1);
    }
    printf("clock empty_calls 10000 empty_ticks %lu\n", (unsigned long)ticks);
}

static int run(const char *vectors, const char *outputs)
{
    counts c = {0u, 0u, 0u, 0u};
    int s, r;
    uint32_t magic, version;
    fin = fopen(vectors, "rb");
    fout = fopen(outputs, "wb");
    if (fin == NULL || fout == NULL) {
        printf("pil: cannot open %s or %s\n", vectors, outputs);
        return 2;
    }
    setvbuf(fin, in_buf, _IOFBF, IO_BUF);
    setvbuf(fout, out_buf, _IOFBF, IO_BUF);
    magic = get_u32();
    version = get_u32();
    if (magic != PIL_MAGIC || version != PIL_VERSION) {
        printf("pil: %s is not a version %u vector file\n", vectors, (unsigned)PIL_VERSION);
        return 2;
    }
    put_u32(PIL_MAGIC);
    put_u32(PIL_VERSION);
    put_u32((uint32_t)N_SYS);
    put_u32((uint32_t)sizeof(hd_real));
    pil_clock_start();
    if (PIL_ON_TARGET) {
        calibrate();
    }
    while ((r = record(&c)) > 0 && !io_error) {
    }
    if (fclose(fout) != 0) {
        io_error = 1;
    }
    (void)fclose(fin);
    if (r < 0 || io_error) {
        printf("pil: %s at record %lu\n", r < 0 ? "unknown record" : "truncated input or I/O error",
               (unsigned long)c.records);
        return 3;
    }
    printf("pil records %lu steps %lu frames %lu samples %lu\n", (unsigned long)c.records, (unsigned long)c.steps,
           (unsigned long)c.frames, (unsigned long)c.samples);
    if (all_mismatch != 0u) {
        printf("pil: hd_step_all differs from hd_step in %lu outputs\n", all_mismatch);
        return 4;
    }
    if (PIL_ON_TARGET) {
        for (s = 0; s < N_SYS; s++) {
            print_budget("step", s + 1, &b_step[s]);
        }
        print_budget("all", 0, &b_all);
        print_budget("ch4", 0, &b_ch4);
        print_budget("feed", 0, &b_feed);
        printf("budget state_bytes %u smp_state_bytes %u\n", (unsigned)sizeof(hd_state),
               (unsigned)sizeof(hd_smp_state));
    }
    return 0;
}

#if PIL_ON_TARGET
int main(void) { return run("vectors.bin", "outputs.bin"); }
#else
int main(int argc, char **argv)
{
    if (argc != 3) {
        printf("usage: pil_runner VECTORS OUTPUTS\n");
        return 2;
    }
    return run(argv[1], argv[2]);
}
#endif
