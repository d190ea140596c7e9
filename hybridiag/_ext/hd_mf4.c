/* MDF 4 bus-logging records to frames; see hd_mf4.h. C99, no allocation. */
#include "hd_mf4.h"

#include <string.h>

#define FLAG_ERROR 1u
#define FLAG_REMOTE 2u
#define FLAG_FD 4u
#define CAN_EFF_MASK 0x1FFFFFFFu
#define KIND_REMOTE 1
#define KIND_ERROR 2

#define TILE 256 /* records per pass over each field's bytes (their rows stay in cache) */

/* The little-endian unsigned field f of records i0 .. i0+m-1 into v: byte by byte, each
 * a pass over one row of a transposed block (contiguous there). */
static void field_tile(const uint8_t *base, int64_t rs, int64_t cs, int64_t i0, int64_t m,
                       const ht_mf4_field *f, uint64_t *v)
{
    for (int64_t i = 0; i < m; i++) v[i] = 0;
    for (int32_t k = f->size - 1; k >= 0; k--) {
        const uint8_t *p = base + i0 * rs + (int64_t)(f->pos + k) * cs;
        if (rs == 1 && m == TILE) { /* a transposed block: one contiguous run of a fixed
                                     * count, which the compiler vectorises at -O3 */
            for (int64_t i = 0; i < TILE; i++) v[i] = (v[i] << 8) | p[i];
        } else {
            for (int64_t i = 0; i < m; i++) v[i] = (v[i] << 8) | p[i * rs];
        }
    }
}

static void put_data(ht_frame *f, uint64_t word)
{
    for (int k = 0; k < 8; k++) f->data[k] = (uint8_t)(word >> (8 * k));
}

/* A field's value as numpy's astype(int64) gives it (wraps above 2^63 - 1). */
static int64_t as_i64(uint64_t u)
{
    int64_t v;
    memcpy(&v, &u, sizeof v);
    return v;
}

static double time_of(const ht_mf4_field *f, uint64_t u)
{
    if (f->float_) {
        double d;
        memcpy(&d, &u, sizeof d);
        return d;
    }
    if (f->signed_ && f->size < 8 && (u >> (8 * f->size - 1)) & 1u)
        u |= ~(uint64_t)0 << (8 * f->size); /* sign extension */
    return f->signed_ ? (double)as_i64(u) : (double)u;
}

int64_t ht_mf4_frames(const uint8_t *base, int64_t n, int64_t rs, int64_t cs,
                      const ht_mf4_group *g, int64_t first, ht_frame *out)
{
    uint64_t v[TILE], len[TILE];
    const ht_mf4_field rid = {0, g->rec_id_size, 0, 0};
    if (g->rec_id_size > 0) {
        for (int64_t i0 = 0; i0 < n; i0 += TILE) {
            const int64_t m = n - i0 < TILE ? n - i0 : TILE;
            field_tile(base, rs, cs, i0, m, &rid, v);
            for (int64_t i = 0; i < m; i++)
                if (v[i] != g->record_id) return -1;
        }
    }
    const int32_t width = g->data_size < 8 ? g->data_size : 8;
    const int64_t max_len = g->data_size < 255 ? g->data_size : 255;
    const int remote = g->kind == KIND_REMOTE;
    const int has_data = !remote && g->length.size && g->data_size;
    const ht_mf4_field data_f = {g->data_pos, has_data ? width : 0, 0, 0}; /* its first bytes */
    const uint8_t flags0 = (uint8_t)(remote ? FLAG_REMOTE : g->kind == KIND_ERROR ? FLAG_ERROR : 0u);
    int64_t w = 0;
    /* field by field over a tile of records: each loop simple (no per-record branching
     * on the layout), the tile's frames written in place, then compacted when records
     * are marked invalid */
    for (int64_t i0 = 0; i0 < n; i0 += TILE) {
        const int64_t m = n - i0 < TILE ? n - i0 : TILE;
        ht_frame *o = out + w;
        if (g->time.size) {
            field_tile(base, rs, cs, i0, m, &g->time, v);
            if (g->time.float_) {
                for (int64_t i = 0; i < m; i++) memcpy(&o[i].t, &v[i], sizeof o[i].t);
            } else {
                for (int64_t i = 0; i < m; i++) o[i].t = time_of(&g->time, v[i]);
            }
        } else {
            for (int64_t i = 0; i < m; i++) o[i].t = (double)(first + i0 + i);
        }
        if (g->lin) {
            for (int64_t i = 0; i < m; i++) o[i].t = o[i].t * g->a;
            if (g->b != 0.0)
                for (int64_t i = 0; i < m; i++) o[i].t = o[i].t + g->b;
        }
        for (int64_t i = 0; i < m; i++) o[i].t = o[i].t + g->start;
        field_tile(base, rs, cs, i0, m, &g->id, v);
        for (int64_t i = 0; i < m; i++) o[i].id = (uint32_t)(v[i] & CAN_EFF_MASK);
        field_tile(base, rs, cs, i0, m, &g->ide, v);
        for (int64_t i = 0; i < m; i++) o[i].ext = g->ide.size ? (uint8_t)(v[i] != 0) : 1u;
        field_tile(base, rs, cs, i0, m, &g->channel, v);
        for (int64_t i = 0; i < m; i++) {
            const int64_t c = as_i64(v[i]);
            o[i].channel = (uint8_t)(c < 0 ? 0 : c > 255 ? 255 : c);
        }
        field_tile(base, rs, cs, i0, m, &g->edl, v);
        for (int64_t i = 0; i < m; i++) o[i].flags = (uint8_t)(flags0 | (v[i] ? FLAG_FD : 0u));
        if (g->kind == KIND_ERROR && g->rtr.size) {
            field_tile(base, rs, cs, i0, m, &g->rtr, v);
            for (int64_t i = 0; i < m; i++) o[i].flags = (uint8_t)(o[i].flags | (v[i] ? FLAG_REMOTE : 0u));
        }
        field_tile(base, rs, cs, i0, m, remote ? &g->dlc : &g->length, len);
        field_tile(base, rs, cs, i0, m, &data_f, v);
        for (int64_t i = 0; i < m; i++) {
            int64_t d = as_i64(len[i]);
            uint64_t word = 0; /* data byte k in bits 8k.. */
            if (remote) {
                d = d > 255 ? 255 : d;
            } else if (has_data) {
                d = d > max_len ? max_len : d;
                const int64_t keep = d < width ? d : width; /* at most 8 */
                word = keep >= 8 ? v[i] : v[i] & ((UINT64_C(1) << (8 * keep)) - 1u);
            } else {
                d = 0;
            }
            o[i].dlc = (uint8_t)d;
            put_data(&o[i], word);
        }
        if (g->inval_byte >= 0) { /* leave out the records marked invalid */
            const uint8_t *inval = base + i0 * rs + (int64_t)g->inval_byte * cs;
            int64_t k = 0;
            for (int64_t i = 0; i < m; i++) {
                if (inval[i * rs] & g->inval_mask) continue;
                if (k != i) o[k] = o[i];
                k++;
            }
            w += k;
        } else {
            w += m;
        }
    }
    return w;
}
