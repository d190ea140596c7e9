/* hd_node.c - frames in, sampler, hd_step, frames out (hd_node.h). */
#include "hd_node.h"
#include <math.h>
#include <string.h>

#define PGN_DM1 65226u
#define PGN_DM11 65235u
#define PGN_TPCM 0xEC00u
#define PGN_TPDT 0xEB00u
#define PGN_REQUEST 0xEA00u
#define DA_GLOBAL 0xFFu
#define BAM_CONTROL 32u
#define EV_SAMPLE 0
#define EV_DM11 1
#define TIME_EPS 1e-9 /* s: the Python DM1 publisher's tolerance on its period */

int32_t hd_node_size(void) { return (int32_t)sizeof(hd_node); }

/* J1939-21 id of a PDU1 (to every node) or PDU2 PGN */
static uint32_t j1939_id(uint32_t priority, uint32_t pgn, uint32_t sa)
{
    uint32_t pf = (pgn >> 8) & 0xFFu;
    uint32_t ps = pf >= 240u ? (pgn & 0xFFu) : DA_GLOBAL;
    return (priority << 26) | (((pgn >> 16) & 0x3u) << 24) | (pf << 16) | (ps << 8) | sa;
}

int32_t hd_node_init(hd_node *nd, const hd_node_config *cfg, const hd_can_matrix *mx,
                     const hd_calib *cal, int32_t system)
{
    int32_t rc = HD_ERR_ARG, j, i;
    if (nd == NULL || cfg == NULL || mx == NULL || cal == NULL) {
        return HD_ERR_ARG;
    }
    if (cfg->n_out < 1 || cfg->n_out > HD_NODE_MAX_OUT || !(cfg->delay >= 0.0) ||
        !(cfg->stagger >= 0.0) || !(cfg->dm1_period > 0.0) || !(cfg->bam_gap > 0.0) ||
        !(cfg->smp.max_gap <= ((double)HD_NODE_SMP_CAP - 3.0) * cfg->smp.Ts)) {
        return HD_ERR_ARG;
    }
    for (i = 0; i < HD_N_INPUTS; ++i) {
        if (cfg->slot_of_input[i] >= cfg->smp.n_slot) {
            return HD_ERR_ARG;
        }
    }
    for (j = 0; j < cfg->n_out; ++j) {
        const hd_node_out_msg *o = &cfg->out[j];
        if (o->msg < 0 || o->msg >= mx->n_msg || (int32_t)mx->msg[o->msg].nsig > HD_NODE_MAX_OUT_SIG ||
            mx->msg[o->msg].input >= 0 || (uint32_t)mx->msg[o->msg].dlc != 8u) {
            return HD_ERR_ARG;
        }
        for (i = 0; i < HD_NODE_MAX_OUT_SIG; ++i) {
            int32_t lim = (int32_t)HD_MAX_TESTS;
            if (o->role[i] == (uint8_t)HD_NODE_SIG_SIZE) {
                lim = (int32_t)HD_N_FAULTS;
            }
            if ((int32_t)o->role[i] > HD_NODE_SIG_SIZE || (int32_t)o->test[i] >= lim) {
                return HD_ERR_ARG;
            }
        }
    }
    (void)memset(nd, 0, sizeof *nd);
    rc = hd_smp_init(&nd->smp, &cfg->smp, mx);
    if (rc == HD_OK) {
        rc = hd_init(&nd->diag, cal, system);
    }
    nd->cfg = cfg;
    nd->mx = mx;
    return rc;
}

/* ---- receive task ------------------------------------------------------------------ */

static bool is_dm11(const hd_can_frame *f, uint32_t sa)
{
    uint32_t pgn, ps;
    if ((uint32_t)f->ext != 1u ||
        ((uint32_t)f->flags & ((uint32_t)HD_CAN_FLAG_ERROR | (uint32_t)HD_CAN_FLAG_REMOTE)) != 0u) {
        return false;
    }
    pgn = hd_can_pgn(f->id);
    ps = (f->id >> 8) & 0xFFu;
    if (pgn == PGN_DM11) {
        return true;
    }
    return pgn == PGN_REQUEST && (ps == sa || ps == DA_GLOBAL) && f->dlc >= 3u &&
           ((uint32_t)f->data[0] | (uint32_t)f->data[1] << 8 | (uint32_t)f->data[2] << 16) == PGN_DM11;
}

static hd_node_event *push(hd_node *nd)
{
    hd_node_event *e;
    if (nd->q_len >= HD_NODE_QUEUE) {
        return NULL;
    }
    e = &nd->q[(nd->q_head + nd->q_len) % HD_NODE_QUEUE];
    nd->q_len += 1;
    if (nd->q_len > nd->stats.queue_max) {
        nd->stats.queue_max = nd->q_len;
    }
    (void)memset(e, 0, sizeof *e);
    return e;
}

static void set_input(hd_input *in, int32_t i, hd_real v)
{
    switch (i) {
    case HD_IN_GEAR: in->gear = v; break;
    case HD_IN_CLUTCH_PED: in->clutch_ped = v; break;
    case HD_IN_U_EM_CTRL: in->U_em_ctrl = v; break;
    case HD_IN_T_EM_REQ: in->T_em_req = v; break;
    case HD_IN_ICE_CTRL: in->ice_ctrl = v; break;
    case HD_IN_T_B_CTRL: in->T_b_ctrl = v; break;
    case HD_IN_ALPHA: in->alpha = v; break;
    case HD_IN_SOC_CTRL: in->soc_ctrl = v; break;
    case HD_IN_M_F_R: in->m_f_r = v; break;
    case HD_IN_W_GB_SENS: in->w_gb_sens = v; break;
    case HD_IN_W_E_SENS: in->w_e_sens = v; break;
    case HD_IN_W_EM_SENS: in->w_em_sens = v; break;
    case HD_IN_I_B_SENS: in->I_b_sens = v; break;
    case HD_IN_I_EM_SENS: in->I_em_sens = v; break;
    case HD_IN_U_EM_SENS: in->U_em_sens = v; break;
    case HD_IN_T_EM_SENS: in->T_em_sens = v; break;
    case HD_IN_U_B_SENS_A: in->U_b_sens_a = v; break;
    case HD_IN_U_B_SENS_B: in->U_b_sens_b = v; break;
    default: break;
    }
}

/* Queue the samples the sampler has just emitted (s_*[0 .. n-1]). */
static void queue_samples(hd_node *nd, int32_t n)
{
    const hd_node_config *cfg = nd->cfg;
    int32_t s, i;
    if (nd->smp.stats.restarts != nd->restarts_seen) {
        nd->restarts_seen = nd->smp.stats.restarts;
        nd->gap = true;
    }
    for (s = 0; s < n; ++s) {
        hd_node_event *e = push(nd);
        const double *val = &nd->s_value[(size_t)s * (size_t)cfg->smp.n_slot];
        if (e == NULL) { /* the task has not kept up: this sample is not computed */
            nd->stats.overruns += 1;
            nd->gap = true;
            continue;
        }
        e->kind = EV_SAMPLE;
        e->after_gap = nd->gap;
        nd->gap = false;
        e->t = nd->s_t[s];
        e->t_close = nd->s_tc[s];
        e->stale = nd->s_stale[s];
        for (i = 0; i < HD_N_INPUTS; ++i) {
            int32_t slot = cfg->slot_of_input[i];
            if (slot >= 0 && ((nd->s_valid[s] >> (uint32_t)slot) & 1u) != 0u) {
                double x = val[slot];
                if (x > -1e30 && x < 1e30) { /* finite, and castable to float */
                    set_input(&e->in, i, (hd_real)x);
                    e->in.valid |= 1u << (uint32_t)i;
                }
            }
        }
    }
}

static int32_t sample_one(hd_node *nd, const hd_can_frame *f)
{
    hd_smp_out o;
    int32_t got;
    o.cap = HD_NODE_SMP_CAP;
    o.n = 0;
    o.k = nd->s_k;
    o.t = nd->s_t;
    o.t_close = nd->s_tc;
    o.value = nd->s_value;
    o.valid = nd->s_valid;
    o.stale = nd->s_stale;
    o.window = nd->s_window;
    got = f != NULL ? hd_smp_feed(&nd->smp, &nd->cfg->smp, nd->mx, f, 1, &o)
                    : hd_smp_flush(&nd->smp, &nd->cfg->smp, &o);
    queue_samples(nd, o.n);
    return got;
}

int32_t hd_node_rx(hd_node *nd, const hd_can_frame *f, int32_t n)
{
    int32_t c;
    if (nd == NULL || n < 0 || (f == NULL && n > 0)) {
        return HD_ERR_ARG;
    }
    for (c = 0; c < n; ++c) {
        if (is_dm11(&f[c], nd->cfg->sa)) {
            hd_node_event *e = push(nd);
            nd->stats.dm11_received += 1;
            if (e != NULL) {
                e->kind = EV_DM11;
                e->t = f[c].t;
            } else { /* cannot wait for the task: clear now */
                hd_clear_dtc(&nd->diag);
            }
            continue;
        }
        (void)sample_one(nd, &f[c]); /* at most max_gap / Ts + 2 < HD_NODE_SMP_CAP samples */
    }
    return n;
}

int32_t hd_node_flush(hd_node *nd)
{
    if (nd == NULL) {
        return HD_ERR_ARG;
    }
    return sample_one(nd, NULL);
}

int32_t hd_node_pending(const hd_node *nd) { return nd != NULL ? nd->q_len : 0; }

/* ---- 12.5 ms task ------------------------------------------------------------------ */

static void put_frame(hd_can_frame *tx, int32_t *n, double t, uint32_t id, const uint8_t *data)
{
    hd_can_frame *f = &tx[*n];
    *n += 1;
    (void)memset(f, 0, sizeof *f);
    f->t = t;
    f->id = id;
    f->ext = 1u;
    f->dlc = 8u;
    (void)memcpy(f->data, data, 8);
}

/* x rounded half to even, for |x| < 2^52 (numpy's round, which the Python packer uses) */
static double round_even(double x)
{
    double r = floor(x + 0.5);
    if (r - x == 0.5 && r - 2.0 * floor(r / 2.0) != 0.0) {
        r -= 1.0; /* a tie: x + 0.5 hit an odd integer */
    }
    return r;
}

/* raw value of a physical value on signal s: rounded, saturated at its ends, all ones
 * if not finite (as hybridiag.can.codec.Codec.pack) */
static uint64_t raw_of(const hd_can_signal *s, double x)
{
    double r = (x - s->offset) / s->scale;
    uint64_t na = s->length >= 64u ? ~(uint64_t)0 : (((uint64_t)1 << s->length) - 1u);
    if (!(r == r) || !(r - r == 0.0)) {
        return na;
    }
    r = round_even(fmin(fmax(r, 0.0), 9.0e15));
    return (uint64_t)r > s->raw_max ? s->raw_max : (uint64_t)r;
}

static uint64_t field_mask(uint32_t length)
{
    return length >= 64u ? ~(uint64_t)0 : (((uint64_t)1 << length) - 1u);
}

/* 4-bit checksum: nibbles 0..14 of the payload and the PGN's three bytes, mod 16 */
static uint64_t verdict_checksum(uint64_t u, uint32_t pgn)
{
    uint32_t s = (pgn & 0xFFu) + ((pgn >> 8) & 0xFFu) + ((pgn >> 16) & 0xFFu);
    uint32_t i;
    uint64_t r;
    for (i = 0u; i < 15u; ++i) {
        const uint32_t sh = 4u * i;
        const uint64_t nib = (u >> sh) & (uint64_t)0xFu;
        s += (uint32_t)nib;
    }
    r = (uint64_t)s & (uint64_t)0xFu;
    return r;
}

static void pack_verdict(const hd_node *nd, const hd_node_out_msg *o, const hd_output *out,
                         uint32_t counter, uint8_t data[8])
{
    const hd_can_message *m = &nd->mx->msg[o->msg];
    uint64_t used = 0u, u;
    uint32_t i, b;
    for (i = 0; i < m->nsig; ++i) {
        const hd_can_signal *s = &nd->mx->sig[m->sig0 + i];
        used |= field_mask(s->length) << s->start;
    }
    if (m->cnt_start != HD_CAN_NO_FIELD) {
        used |= (uint64_t)0xF << m->cnt_start;
    }
    if (m->crc_start != HD_CAN_NO_FIELD) {
        used |= (uint64_t)0xF << m->crc_start;
    }
    u = ~used; /* bits no signal uses stay 1 */
    for (i = 0; i < m->nsig; ++i) {
        const hd_can_signal *s = &nd->mx->sig[m->sig0 + i];
        uint32_t t = o->test[i];
        uint64_t raw;
        switch (o->role[i]) {
        case HD_NODE_SIG_TN: raw = raw_of(s, (double)out->Tn[t]); break;
        case HD_NODE_SIG_ALARM: raw = raw_of(s, ((out->alarm >> t) & 1u) != 0u ? 1.0 : 0.0); break;
        case HD_NODE_SIG_VALID: raw = raw_of(s, ((out->valid >> t) & 1u) != 0u ? 1.0 : 0.0); break;
        case HD_NODE_SIG_SIZE:
            raw = ((out->size_ok >> t) & 1u) != 0u ? raw_of(s, (double)out->size[t]) : field_mask(s->length);
            break;
        default: raw = field_mask(s->length); break;
        }
        u |= (raw & field_mask(s->length)) << s->start;
    }
    if (m->cnt_start != HD_CAN_NO_FIELD) {
        const uint64_t c4 = (uint64_t)counter & (uint64_t)0xFu;
        u |= c4 << m->cnt_start;
    }
    if (m->crc_start != HD_CAN_NO_FIELD) {
        u &= ~((uint64_t)0xF << m->crc_start);
        u |= verdict_checksum(u, m->pgn) << m->crc_start;
    }
    for (b = 0u; b < 8u; ++b) {
        const uint32_t sh = 8u * b;
        const uint64_t byte = (u >> sh) & (uint64_t)0xFFu;
        data[b] = (uint8_t)byte;
    }
}

/* DM1 data of the faults in `set` (J1939-73): lamps, flash, 4 bytes per DTC; n bytes */
static int32_t dm1_payload(const hd_node *nd, uint32_t set, uint8_t *p)
{
    const hd_node_config *cfg = nd->cfg;
    int32_t n = 2, i, ndtc = 0;
    p[1] = 0xFFu;
    for (i = 0; i < HD_N_FAULTS; ++i) {
        if (((set >> (uint32_t)i) & 1u) != 0u) {
            uint32_t spn = cfg->spn[i];
            p[n] = (uint8_t)(spn & 0xFFu);
            p[n + 1] = (uint8_t)((spn >> 8) & 0xFFu);
            p[n + 2] = (uint8_t)((((spn >> 16) & 0x7u) << 5) | (cfg->fmi[i] & 0x1Fu));
            p[n + 3] = (uint8_t)(nd->dm1.occ[i] & 0x7Fu); /* conversion method 0 */
            n += 4;
            ndtc += 1;
        }
    }
    p[0] = ndtc > 0 ? (uint8_t)(1u << 2) : 0u; /* amber warning lamp while a DTC is active */
    if (ndtc == 0) {
        (void)memset(&p[2], 0, 4);
        n = 6;
    }
    return n;
}

static int32_t popcount(uint32_t bits)
{
    uint32_t x = bits;
    int32_t n = 0;
    while (x != 0u) {
        x &= x - 1u;
        n += 1;
    }
    return n;
}

/* BAM packets due by bus time t (J1939-21), each at its own time */
static void bam_poll(hd_node *nd, double t, hd_can_frame *tx, int32_t *n)
{
    hd_node_dm1 *d = &nd->dm1;
    while (d->bam_packets > 0 && t >= d->bam_t - TIME_EPS) {
        uint8_t data[8];
        int32_t seq = d->bam_next + 1;
        data[0] = (uint8_t)seq;
        (void)memcpy(&data[1], &d->bam[7 * d->bam_next], 7);
        put_frame(tx, n, d->bam_t, j1939_id(7u, PGN_TPDT, nd->cfg->sa), data);
        d->bam_t += nd->cfg->bam_gap;
        d->bam_next += 1;
        if (d->bam_next >= d->bam_packets) {
            d->bam_packets = 0;
            d->bam_next = 0;
        }
    }
}

/* DM1 of the confirmed set at bus time t: on change, once a period, BAM when > 1 DTC */
static void dm1_update(hd_node *nd, uint32_t set, double t, hd_can_frame *tx, int32_t *n)
{
    hd_node_dm1 *d = &nd->dm1;
    int32_t i;
    bam_poll(nd, t, tx, n);
    if (!d->have_last || set != d->last) {
        for (i = 0; i < HD_N_FAULTS; ++i) {
            uint32_t bit = (uint32_t)1u << (uint32_t)i;
            if ((set & bit) != 0u && (!d->have_last || (d->last & bit) == 0u) && d->occ[i] < 127u) {
                d->occ[i] += 1u;
            }
        }
        d->pending = true;
        d->pending_set = set;
        d->have_last = true;
        d->last = set;
    } else if (!d->have_sent || t - d->last_t >= nd->cfg->dm1_period - TIME_EPS) {
        d->pending = true;
        d->pending_set = set;
    } else {
        /* unchanged and not due: nothing new to send */
    }
    if (d->pending && d->bam_packets == 0) {
        uint8_t p[HD_NODE_DM1_MAX + 7];
        int32_t len;
        (void)memset(p, 0xFF, sizeof p);
        len = dm1_payload(nd, d->pending_set, p);
        if (popcount(d->pending_set) <= 1) {
            put_frame(tx, n, t, j1939_id(6u, PGN_DM1, nd->cfg->sa), p);
        } else {
            uint8_t cm[8];
            const uint32_t ulen = (uint32_t)len;
            const uint32_t pgn = PGN_DM1;
            int32_t packets = (len + 6) / 7;
            cm[0] = BAM_CONTROL;
            cm[1] = (uint8_t)(ulen & 0xFFu);
            cm[2] = (uint8_t)((ulen >> 8) & 0xFFu);
            cm[3] = (uint8_t)packets;
            cm[4] = 0xFFu;
            cm[5] = (uint8_t)(pgn & 0xFFu);
            cm[6] = (uint8_t)((pgn >> 8) & 0xFFu);
            cm[7] = (uint8_t)((pgn >> 16) & 0xFFu);
            put_frame(tx, n, t, j1939_id(7u, PGN_TPCM, nd->cfg->sa), cm);
            (void)memcpy(d->bam, p, sizeof d->bam); /* padded with 0xFF past len */
            d->bam_packets = packets;
            d->bam_next = 0;
            d->bam_t = t + nd->cfg->bam_gap;
        }
        d->pending = false;
        d->have_sent = true;
        d->last_t = t;
        nd->stats.dm1_sent += 1;
    }
}

int32_t hd_node_task(hd_node *nd, double now, hd_can_frame *tx, int32_t cap, int32_t *n_tx,
                     hd_node_verdict *v, int32_t v_cap)
{
    const hd_node_config *cfg;
    int32_t steps = 0, n = 0;
    if (nd == NULL || tx == NULL || n_tx == NULL || cap < 0 || (v == NULL && v_cap > 0)) {
        return HD_ERR_ARG;
    }
    cfg = nd->cfg;
    while (nd->q_len > 0 && cap - n >= HD_NODE_TX_MAX) {
        hd_node_event *e = &nd->q[nd->q_head];
        if (e->kind == EV_DM11) {
            hd_clear_dtc(&nd->diag);
            dm1_update(nd, 0u, e->t + cfg->delay, tx, &n);
        } else {
            hd_output out;
            double t0 = e->t_close + cfg->delay;
            int32_t j;
            if (v != NULL && steps >= v_cap) {
                break;
            }
            if (e->after_gap) {
                hd_input none;
                (void)memset(&none, 0, sizeof none); /* valid = 0: every test invalid */
                hd_step(&nd->diag, &none, &out);
                nd->stats.gap_steps += 1;
            }
            hd_step(&nd->diag, &e->in, &out);
            bam_poll(nd, t0 + (double)cfg->n_out * cfg->stagger, tx, &n);
            for (j = 0; j < cfg->n_out; ++j) {
                uint8_t data[8];
                pack_verdict(nd, &cfg->out[j], &out, nd->counter, data);
                put_frame(tx, &n, t0 + (double)j * cfg->stagger,
                          (cfg->out[j].id & ~0xFFu) | cfg->sa, data);
                nd->stats.verdict_frames[j] += 1;
            }
            nd->counter = (nd->counter + 1u) & 0xFu;
            dm1_update(nd, out.dtc, t0 + (double)cfg->n_out * cfg->stagger, tx, &n);
            if (cfg->deadline > 0.0 && now - e->t_close > cfg->deadline) {
                nd->stats.late_verdicts += 1;
            }
            if (v != NULL) {
                v[steps].t = e->t;
                v[steps].t_close = e->t_close;
                v[steps].stale = e->stale;
                v[steps].out = out;
            }
            nd->stats.samples += 1;
            steps += 1;
        }
        nd->q_head = (nd->q_head + 1) % HD_NODE_QUEUE;
        nd->q_len -= 1;
    }
    nd->stats.frames_tx += n;
    *n_tx = n;
    return steps;
}

int32_t hd_node_run(hd_node *nd, const hd_can_frame *f, int32_t n, double now,
                    hd_can_frame *tx, int32_t cap, int32_t *n_tx,
                    hd_node_verdict *v, int32_t v_cap, int32_t *n_v)
{
    int32_t c, nt = 0, nv = 0;
    if (nd == NULL || n < 0 || (f == NULL && n > 0) || tx == NULL || cap < 0 || n_tx == NULL ||
        n_v == NULL || (v == NULL && v_cap > 0)) {
        return HD_ERR_ARG;
    }
    for (c = 0; c < n; ++c) {
        int32_t got, m = 0;
        if (cap - nt < HD_NODE_TX_MAX * HD_NODE_SMP_CAP || (v != NULL && v_cap - nv < HD_NODE_SMP_CAP)) {
            break;
        }
        (void)hd_node_rx(nd, &f[c], 1);
        got = hd_node_task(nd, now, &tx[nt], cap - nt, &m, v != NULL ? &v[nv] : NULL,
                           v != NULL ? v_cap - nv : 0);
        nt += m;
        nv += v != NULL ? got : 0;
    }
    *n_tx = nt;
    *n_v = nv;
    return c;
}
