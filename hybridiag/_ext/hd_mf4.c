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
        if (rs == 1) { /* a transposed block: one contiguous run (vectorised) */
            for (int64_t i = 0; i < m; i++) v[i] = (v[i] << 8) | p[i];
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
    uint64_t tv[TILE], idv[TILE], idev[TILE], chv[TILE], edlv[TILE], lenv[TILE], rtrv[TILE], dv[TILE];
    const ht_mf4_field rid = {0, g->rec_id_size, 0, 0};
    if (g->rec_id_size > 0) {
        for (int64_t i0 = 0; i0 < n; i0 += TILE) {
            const int64_t m = n - i0 < TILE ? n - i0 : TILE;
            field_tile(base, rs, cs, i0, m, &rid, tv);
            for (int64_t i = 0; i < m; i++)
                if (tv[i] != g->record_id) return -1;
        }
    }
    const int32_t width = g->data_size < 8 ? g->data_size : 8;
    const int64_t max_len = g->data_size < 255 ? g->data_size : 255;
    const ht_mf4_field *len_f = g->kind == KIND_REMOTE ? &g->dlc : &g->length;
    const int has_data = g->kind != KIND_REMOTE && g->length.size && g->data_size;
    const ht_mf4_field data_f = {g->data_pos, has_data ? width : 0, 0, 0}; /* its first bytes */
    int64_t w = 0;
    for (int64_t i0 = 0; i0 < n; i0 += TILE) {
        const int64_t m = n - i0 < TILE ? n - i0 : TILE;
        if (g->time.size) field_tile(base, rs, cs, i0, m, &g->time, tv);
        field_tile(base, rs, cs, i0, m, &g->id, idv);
        field_tile(base, rs, cs, i0, m, &g->ide, idev);
        field_tile(base, rs, cs, i0, m, &g->channel, chv);
        field_tile(base, rs, cs, i0, m, &g->edl, edlv);
        field_tile(base, rs, cs, i0, m, len_f, lenv);
        field_tile(base, rs, cs, i0, m, &g->rtr, rtrv);
        const uint8_t *inval = g->inval_byte >= 0 ? base + i0 * rs + (int64_t)g->inval_byte * cs : NULL;
        field_tile(base, rs, cs, i0, m, &data_f, dv);
        for (int64_t i = 0; i < m; i++) {
            if (inval != NULL && (inval[i * rs] & g->inval_mask)) continue;
            ht_frame *f = &out[w++];
            double t = g->time.size ? time_of(&g->time, tv[i]) : (double)(first + i0 + i);
            if (g->lin) {
                t = t * g->a;
                if (g->b != 0.0) t = t + g->b;
            }
            f->t = t + g->start;
            f->id = (uint32_t)(idv[i] & CAN_EFF_MASK);
            f->ext = g->ide.size ? (uint8_t)(idev[i] != 0) : 1u;
            int64_t c = as_i64(chv[i]);
            f->channel = (uint8_t)(c < 0 ? 0 : c > 255 ? 255 : c);
            uint32_t flags = edlv[i] ? FLAG_FD : 0u;
            f->dlc = 0;
            int64_t len = as_i64(lenv[i]);
            uint64_t word = 0; /* data byte k in bits 8k.. */
            if (g->kind == KIND_REMOTE) {
                put_data(f, 0);
                f->dlc = (uint8_t)(len > 255 ? 255 : len);
                f->flags = (uint8_t)(flags | FLAG_REMOTE);
                continue;
            }
            if (g->kind == KIND_ERROR) flags |= FLAG_ERROR | (rtrv[i] ? FLAG_REMOTE : 0u);
            f->flags = (uint8_t)flags;
            if (has_data) {
                if (len > max_len) len = max_len;
                f->dlc = (uint8_t)len;
                const int32_t keep = len < width ? (int32_t)len : width; /* at most 8 */
                word = keep >= 8 ? dv[i] : dv[i] & ((UINT64_C(1) << (8 * keep)) - 1u);
            }
            put_data(f, word);
        }
    }
    return w;
}
