/* hd_sampler.c - frame-timestamp ZOH sampler (hd_sampler.h). */
#include "hd_sampler.h"
#include <math.h>
#include <string.h>

/* |window index| beyond this cannot be an int64: such a time is not used */
#define K_LIMIT 4.0e18

/* bit i of a 32-bit mask, i in 0 .. 31 */
static uint32_t bit_of(int32_t i) { return (uint32_t)1u << (uint32_t)i; }

static bool has_bit(uint32_t mask, int32_t i) { return (mask & bit_of(i)) != 0u; }

int32_t hd_smp_init(hd_smp_state *st, const hd_smp_config *cfg, const hd_can_matrix *mx)
{
    int32_t i;
    uint32_t n_in_seen = 0u, slots = 0u;
    if (st == NULL || cfg == NULL || hd_can_check(mx) != HD_OK) {
        return HD_ERR_ARG;
    }
    if (!(cfg->Ts > 1e-6 && cfg->Ts < 1e3) || !(cfg->timeout >= 0.0 && cfg->timeout < 1e6) ||
        !(cfg->max_gap >= cfg->Ts && cfg->max_gap <= cfg->Ts * HD_SMP_MAX_GAP_SAMPLES) || cfg->n_in < 1 ||
        cfg->n_in > HD_SMP_MAX_IN || cfg->n_slot < 0 || cfg->n_slot > HD_SMP_MAX_SLOT ||
        !(cfg->grace >= 0.0 && cfg->grace < cfg->Ts / 2.0) || (cfg->align != 0 && cfg->align != 1) ||
        !(cfg->align_tol >= 0.0 && cfg->align_tol <= cfg->Ts) ||
        !(cfg->align_lag >= 0.0 && cfg->align_lag <= cfg->timeout) ||
        (cfg->n_slot < HD_SMP_MAX_SLOT && (cfg->hold >> (uint32_t)cfg->n_slot) != 0u)) {
        return HD_ERR_ARG;
    }
    for (i = 0; i < cfg->n_in; ++i) {
        if (!(cfg->cycle[i] >= 0.0 && cfg->cycle[i] <= 1e3) ||
            (cfg->cycle[i] > 0.0 && !(cfg->sched_hold >= cfg->Ts && cfg->sched_hold <= 1e3))) {
            return HD_ERR_ARG;
        }
    }
    (void)memset(st, 0, sizeof *st);
    for (i = 0; i < mx->n_msg; ++i) {
        const hd_can_message *m = &mx->msg[i];
        uint32_t k;
        if (m->input < 0) {
            continue;
        }
        if (m->input >= cfg->n_in || has_bit(n_in_seen, m->input)) {
            return HD_ERR_ARG; /* out of range, or two messages share an input index */
        }
        n_in_seen |= bit_of(m->input);
        if (m->cnt_start != HD_CAN_NO_FIELD) {
            st->counted |= bit_of(m->input);
        }
        for (k = 0; k < m->nsig; ++k) {
            int32_t slot = mx->sig[m->sig0 + k].slot;
            if (slot < 0) {
                continue;
            }
            if (slot >= cfg->n_slot || has_bit(slots, slot)) {
                return HD_ERR_ARG;
            }
            slots |= bit_of(slot);
            st->slots_of[m->input] |= bit_of(slot);
        }
    }
    if (n_in_seen != bit_of(cfg->n_in) - 1u) {
        return HD_ERR_ARG; /* an input index without its message */
    }
    for (i = 0; i < mx->n_sig; ++i) {
        int32_t slot = mx->sig[i].slot;
        if (slot >= 0 && (slot >= HD_SMP_MAX_SLOT || !has_bit(slots, slot))) {
            return HD_ERR_ARG; /* a slot on a signal of a message that is not an input */
        }
    }
    return HD_OK;
}

/* The values of a sample taken at instant b, into v[0 .. n_slot-1] ("Alignment" in
 * hd_sampler.h): every message that is not stale at the common instant tau. */
static void align(const hd_smp_state *st, const hd_smp_config *cfg, double b, uint32_t stale, double *v)
{
    int32_t j, s;
    double tau = 0.0;
    bool any = false;
    uint32_t burst = 0u;
    for (j = 0; j < cfg->n_in; ++j) {
        if (!has_bit(stale, j) && (!any || st->t_last[j] < tau)) {
            tau = st->t_last[j];
            any = true;
        }
    }
    if (!any) {
        return;
    }
    if (tau < b - cfg->align_lag) {
        tau = b - cfg->align_lag;
    }
    /* the burst at tau: messages whose last frames follow tau one after another at most
     * align_tol apart (at most n_in passes, each adding one message or ending) */
    {
        double edge = tau;
        int32_t pass;
        for (pass = 0; pass < cfg->n_in; ++pass) {
            bool grown = false;
            for (j = 0; j < cfg->n_in; ++j) {
                double tl = st->t_last[j];
                if (!has_bit(stale, j) && !has_bit(burst, j) && tl >= tau && tl - edge <= cfg->align_tol) {
                    burst |= bit_of(j);
                    edge = tl > edge ? tl : edge;
                    grown = true;
                }
            }
            if (!grown) {
                break;
            }
        }
    }
    for (j = 0; j < cfg->n_in; ++j) {
        double tp = st->t_prev[j], tl = st->t_last[j], w;
        if (has_bit(stale, j) || has_bit(burst, j) || !st->have_prev[j] || !(tl > tau) || !(tp < tl)) {
            continue; /* as it is: the latest values */
        }
        w = tau > tp ? (tau - tp) / (tl - tp) : 0.0; /* <= 1: tau < tl */
        if (!(w >= 0.0 && w <= 1.0)) {
            continue; /* times so far apart that the difference overflows */
        }
        for (s = 0; s < cfg->n_slot; ++s) {
            if (!has_bit(st->slots_of[j], s) || !has_bit(st->value_ok & st->prev_ok, s)) {
                continue;
            }
            if (has_bit(cfg->hold, s)) {
                v[s] = st->value_prev[s]; /* a state that steps: the value in effect at tau */
            } else {
                v[s] = st->value_prev[s] + w * (st->value[s] - st->value_prev[s]);
            }
        }
    }
}

/* Emit window ks as a sample. window: the input messages received in it; with count,
 * the messages without counter missing from a window that had frames are lost. */
static void emit(hd_smp_state *st, const hd_smp_config *cfg, hd_smp_out *out, int64_t ks,
                 double t_close, uint32_t window, bool count)
{
    int32_t i = out->n;
    int32_t j;
    double b = (st->anchor + cfg->Ts / 2.0) + (double)ks * cfg->Ts; /* end of the window */
    uint32_t stale = 0, valid = st->value_ok;
    bool off = false;
    if (t_close < b) {
        b = t_close;
    }
    for (j = 0; j < cfg->n_in; ++j) {
        uint32_t bit = bit_of(j);
        if (!st->have_msg[j] || (b - st->t_last[j]) > cfg->timeout + 1e-9) {
            stale |= bit;
            valid &= ~st->slots_of[j];
        } else if ((st->off_seen & bit) != 0u &&
                   (b <= st->off_until[j] || (ks == st->k_open && (st->off_open & bit) != 0u))) {
            valid &= ~st->slots_of[j]; /* its frames' times are not its values' ("Schedule") */
            off = true;
        } else {
            /* on its schedule */
        }
        if (count && window != 0u && !(window & bit) && !(st->counted & bit)) {
            st->stats.lost[j] += 1; /* a window with input frames, none of this one's */
            st->miss_k[j] = ks;
        }
    }
    out->n = i + 1;
    out->k[i] = ks;
    out->t[i] = (st->anchor - cfg->Ts / 2.0) + (double)ks * cfg->Ts;
    out->t_close[i] = t_close;
    if (cfg->n_slot > 0) {
        double *v = &out->value[(size_t)i * (size_t)cfg->n_slot];
        (void)memcpy(v, st->value, (size_t)cfg->n_slot * sizeof(double));
        if (cfg->align != 0) {
            align(st, cfg, b, stale, v);
        }
    }
    out->valid[i] = valid;
    out->stale[i] = stale;
    out->window[i] = window;
    st->stats.samples += 1;
    if (off) {
        st->stats.off_schedule_samples += 1;
    }
}

int32_t hd_smp_flush(hd_smp_state *st, const hd_smp_config *cfg, hd_smp_out *out)
{
    if (st == NULL || cfg == NULL || out == NULL) {
        return HD_ERR_ARG;
    }
    if (!st->anchored || st->seen == 0u) {
        return 0;
    }
    if (out->n >= out->cap) {
        return HD_SMP_ERR_FULL;
    }
    /* the last window of a stream (or before a restart) may be cut short: not a loss */
    emit(st, cfg, out, st->k_open, st->last_used_t, st->seen, false);
    st->k_open += 1;
    st->seen = 0;
    st->off_open = 0u;
    return 1;
}

static void restart(hd_smp_state *st)
{
    st->stats.restarts += 1;
    st->anchored = false;
    st->k_open = 0;
    st->seen = 0;
    (void)memset(st->have_msg, 0, sizeof st->have_msg);
    (void)memset(st->have_prev, 0, sizeof st->have_prev);
    (void)memset(st->miss_k, 0, sizeof st->miss_k);
    (void)memset(st->behind, 0, sizeof st->behind);
    st->off_seen = 0u;
    st->off_open = 0u;
}

/* "Schedule" in hd_sampler.h: message j's frame at t, n counter steps after the one
 * before (1 without a counter); true when it is off its sender's schedule. */
static bool off_schedule(hd_smp_state *st, const hd_smp_config *cfg, int32_t j, double t, int64_t n)
{
    const double c = cfg->cycle[j];
    double dt, nc, b0, b;
    if (!(c > 0.0) || !st->have_msg[j]) {
        return false;
    }
    dt = t - st->t_last[j];
    nc = (double)n * c;
    b0 = st->behind[j];
    b = b0 + dt - nc - c / 8.0;
    st->behind[j] = b > 0.0 ? (b < 1e6 ? b : 1e6) : 0.0;
    if ((dt < c / 2.0 && b0 >= c) || (has_bit(st->counted, j) && dt > nc + c)) {
        st->off_until[j] = t + cfg->sched_hold;
        st->off_seen |= bit_of(j);
        st->stats.off_schedule_frames += 1;
        return true;
    }
    return false;
}

/* x / 16 rounded half to even, for integers (numpy's round of the unwrapping step) */
static int64_t div16_round_even(int64_t x)
{
    int64_t q = x >= 0 ? x / 16 : -((-x + 15) / 16); /* floor */
    int64_t r = x - 16 * q;                          /* 0 .. 15 */
    if (r > 8 || (r == 8 && (q & 1) != 0)) {
        q += 1;
    }
    return q;
}

int32_t hd_smp_feed(hd_smp_state *st, const hd_smp_config *cfg, const hd_can_matrix *mx,
                    const hd_can_frame *f, int32_t n, hd_smp_out *out)
{
    int32_t c;
    uint32_t full;
    if (st == NULL || cfg == NULL || mx == NULL || out == NULL || (f == NULL && n > 0) ||
        n < 0 || out->n < 0 || out->n > out->cap) {
        return HD_ERR_ARG;
    }
    full = bit_of(cfg->n_in) - 1u;
    for (c = 0; c < n; ++c) {
        const hd_can_frame *fr = &f[c];
        const hd_can_message *m;
        double t = fr->t, x;
        int32_t msg, cnt, status, j;
        uint32_t k_sig;
        uint64_t u;
        bool again, off;
        int64_t kn, k, need, nsched;
        if (!(t == t) || !(t - t == 0.0)) { /* NaN or +-inf */
            st->stats.bad_time += 1;
            continue;
        }
        status = hd_can_classify(mx, fr, &msg, &u, &cnt);
        if (status != HD_CAN_OK) {
            st->stats.frames_in += 1;
            if (status == HD_CAN_UNKNOWN_ID) {
                st->stats.unknown_ids += 1;
            } else if (status == HD_CAN_ERROR_FRAME) {
                st->stats.error_frames += 1;
            } else if (status == HD_CAN_BAD_DLC) {
                st->stats.bad_dlc += 1;
            } else {
                st->stats.bad_checksum += 1;
            }
            continue;
        }
        m = &mx->msg[msg];
        j = m->input;
        if (j < 0) {
            double v;
            st->stats.frames_in += 1;
            st->stats.frames_other += 1;
            for (k_sig = 0; k_sig < m->nsig; ++k_sig) {
                if (!hd_can_signal_value(&mx->sig[m->sig0 + k_sig], u, &v)) {
                    st->stats.invalid_values[m->sig0 + k_sig] += 1;
                }
            }
            continue;
        }
        /* where the frame goes, before anything changes: the output may be too full */
        again = st->have_used && fabs(t - st->last_used_t) > cfg->max_gap;
        if (again || !st->anchored) {
            kn = 0;
            k = 0;
            need = 1;
            if (again && st->anchored && st->seen != 0u) {
                need = 2;
            }
        } else {
            x = (t - st->anchor) / cfg->Ts + 0.5;
            if (!(fabs(x) < K_LIMIT)) {
                st->stats.bad_time += 1; /* a time no window index can hold */
                continue;
            }
            kn = (int64_t)floor(x);
            if (kn == st->k_open + 1 && st->seen != 0u && ((st->seen >> (uint32_t)j) & 1u) == 0u &&
                t < (st->anchor + cfg->Ts / 2.0) + (double)st->k_open * cfg->Ts + cfg->grace) {
                kn = st->k_open; /* within the grace after the open window: still its frame */
            }
            k = kn > st->k_open ? kn : st->k_open;
            need = (k - st->k_open) + 1;
        }
        if (need > (int64_t)(out->cap - out->n)) {
            return out->n == 0 ? HD_SMP_ERR_FULL : c;
        }
        if (again) {
            (void)hd_smp_flush(st, cfg, out);
            restart(st);
        }
        if (!st->anchored) {
            st->anchored = true;
            st->anchor = t;
            st->k_open = 0;
            st->seen = 0;
            st->off_open = 0u;
        }
        st->stats.frames_in += 1;
        st->stats.frames_used += 1;
        st->stats.received[j] += 1;
        if (k > kn) {
            st->stats.late_frames += 1;
        }
        nsched = 1;
        if (has_bit(st->counted, j) && st->have_msg[j]) {
            int64_t d = (int64_t)(((cnt - st->last_cnt[j]) % 16 + 16) % 16);
            int64_t nstep = d + 16 * div16_round_even((k - st->last_k[j]) - d);
            nsched = nstep > 1 ? nstep : 1;
        }
        /* before the windows it closes: those samples are taken when it comes, so a
         * frame off its schedule makes its message invalid in them too (a stall's
         * windows, which hold its message's values from before the stall) */
        off = off_schedule(st, cfg, j, t, nsched);
        if (k > st->k_open) { /* a frame of a later window closes the open one */
            int64_t ks;
            for (ks = st->k_open; ks < k; ++ks) {
                emit(st, cfg, out, ks, t, ks == st->k_open ? st->seen : 0u, true);
            }
            st->k_open = k;
            st->seen = 0;
            st->off_open = 0u;
        }
        if (off) {
            st->off_open |= bit_of(j);
        }
        if (has_bit(st->counted, j)) {
            if (st->have_msg[j] && nsched > 1) {
                st->stats.lost[j] += nsched - 1;
            }
            st->last_cnt[j] = cnt;
        } else if (st->have_msg[j] && k - st->last_k[j] == 2 && st->miss_k[j] == k - 1 &&
                   t - st->t_last[j] < 1.5 * cfg->Ts) {
            st->stats.lost[j] -= 1; /* the window it skipped held no lost frame */
        } else {
            /* no counter, and no window skipped: nothing to take back */
        }
        st->have_prev[j] = st->have_msg[j];
        st->t_prev[j] = st->t_last[j];
        st->have_msg[j] = true;
        st->last_k[j] = k;
        st->t_last[j] = t;
        for (k_sig = 0; k_sig < m->nsig; ++k_sig) {
            const hd_can_signal *s = &mx->sig[m->sig0 + k_sig];
            double v = 0.0;
            bool ok = hd_can_signal_value(s, u, &v);
            if (!ok) {
                st->stats.invalid_values[m->sig0 + k_sig] += 1;
            }
            if (s->slot >= 0) {
                uint32_t bit = bit_of(s->slot);
                st->value_prev[s->slot] = st->value[s->slot];
                st->prev_ok = (st->prev_ok & ~bit) | (st->value_ok & bit);
                if (ok) {
                    st->value[s->slot] = v;
                    st->value_ok |= bit;
                } else {
                    st->value_ok &= ~bit;
                }
            }
        }
        st->seen |= bit_of(j);
        st->have_used = true;
        st->last_used_t = t;
        if (cfg->close_early && st->seen == full && st->off_open == 0u) {
            /* every input is in: close now; not while the window holds frames off their
             * schedule (a stall's clump: one sample per clumped burst would run the grid
             * ahead of time) */
            emit(st, cfg, out, st->k_open, t, st->seen, true);
            st->k_open += 1;
            st->seen = 0;
            st->off_open = 0u;
        }
    }
    return n;
}
