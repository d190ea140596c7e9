/* Bulk parsers of text CAN logs; see hd_textlog.h. C99, no allocation. */
#include "hd_textlog.h"

#include <string.h>

#define MAX_TOKENS 40
#define FLAG_ERROR 1u
#define CAN_ERR_FLAG 0x20000000u
#define CAN_ERR_BUSERROR 0x00000080u
#define CAN_EFF_MASK 0x1FFFFFFFu

/* 10^k, exact in binary64 up to k = 22 */
static const double POW10[23] = {
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11,
    1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

/* Hex digit values, -1 for every other byte: a table look-up where the comparisons
 * were a call per digit (the TRC parser's data bytes, two digits each) */
#define NO_ -1
static const int8_t HEX[256] = {
    NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_,
    NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_,
    NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_,
    0, 1, 2, 3, 4, 5, 6, 7, 8, 9, NO_, NO_, NO_, NO_, NO_, NO_,
    NO_, 10, 11, 12, 13, 14, 15, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_,
    NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_,
    NO_, 10, 11, 12, 13, 14, 15, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_,
    NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_,
    NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_,
    NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_,
    NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_,
    NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_,
    NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_,
    NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_,
    NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_,
    NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_, NO_};
#undef NO_

static int hexval(uint8_t c)
{
    return HEX[c];
}

/* What tokens() makes of a byte: 0 space or tab (a separator), 1 a token's (printable
 * ASCII), 2 any other (the line goes to the Python path) */
static uint8_t byte_class(uint8_t c)
{
    return c == ' ' || c == '\t' ? 0u : (c >= 0x20 && c < 0x7f) ? 1u : 2u;
}

/* Unsigned decimal 'ddd[.ddd]' as mantissa / 10^k: for a mantissa below 2^53 and
 * k <= 22 both are exact and the one division is correctly rounded, so this is the
 * float Python's float() gives. need_dot: ASC's stamp must have one. 0 = not taken. */
static int decimal(const uint8_t *p, const uint8_t *e, int need_dot, double *v)
{
    uint64_t m = 0;
    int nd = 0, nf = -1;
    for (; p < e; p++) {
        uint8_t c = *p;
        if (c >= '0' && c <= '9') {
            if (nd >= 19) return 0;
            m = m * 10u + (uint64_t)(c - '0');
            nd++;
            if (nf >= 0) nf++;
        } else if (c == '.' && nf < 0) {
            nf = 0;
        } else {
            return 0;
        }
    }
    if (nd == 0 || m >= ((uint64_t)1 << 53) || nf > 22) return 0;
    if (need_dot && (nf <= 0 || nd == nf)) return 0; /* '\d+\.\d+' */
    *v = (double)m / POW10[nf < 0 ? 0 : nf];
    return 1;
}

static int hex_u32(const uint8_t *p, const uint8_t *e, uint32_t *v)
{
    uint32_t x = 0;
    if (e - p < 1 || e - p > 8) return 0;
    for (; p < e; p++) {
        int h = hexval(*p);
        if (h < 0) return 0;
        x = (x << 4) | (uint32_t)h;
    }
    *v = x;
    return 1;
}

static int digits_u32(const uint8_t *p, const uint8_t *e, uint32_t max, uint32_t *v)
{
    uint32_t x = 0;
    if (p >= e || e - p > 9) return 0;
    for (; p < e; p++) {
        if (*p < '0' || *p > '9') return 0;
        x = x * 10u + (uint32_t)(*p - '0');
    }
    if (x > max) return 0;
    *v = x;
    return 1;
}

/* Channel index from a name's trailing digits ('can1' -> 1, 'x' -> 0), at most 255. */
static uint8_t trailing_index(const uint8_t *p, const uint8_t *e)
{
    const uint8_t *q = e;
    uint32_t x = 0;
    while (q > p && q[-1] >= '0' && q[-1] <= '9') q--;
    for (; q < e; q++) {
        x = x * 10u + (uint32_t)(*q - '0');
        if (x > 255u) x = 256u; /* saturate: min(int(digits), 255) */
    }
    return (uint8_t)(x > 255u ? 255u : x);
}

/* Tokens of one line (spaces and tabs apart; a trailing '\r' dropped). -1 when the
 * line has any other control or non-ASCII byte (Python's split() treats some of
 * them as white space: such lines go to the Python path). */
static int tokens(const uint8_t *p, const uint8_t *e, const uint8_t **ts, const uint8_t **te)
{
    int n = 0;
    if (e > p && e[-1] == '\r') e--;
    while (p < e) {
        uint8_t k = 0;
        while (p < e && (k = byte_class(*p)) == 0u) p++;
        if (p == e) break;
        if (k == 2u) return -1;
        if (n == MAX_TOKENS) return -1;
        ts[n] = p;
        while (p < e && (k = byte_class(*p)) == 1u) p++;
        if (p < e && k == 2u) return -1;
        te[n++] = p;
    }
    return n;
}

static void clear(ht_frame *f)
{
    memset(f, 0, sizeof *f);
}

/* The usual candump -L line in one pass: '(digits.digits) name ID#HEX[ R|T]' with single
 * spaces, nothing else. 1 = a data frame, 0 = let the general path decide. */
static int candump_quick(const uint8_t *p, const uint8_t *e, ht_frame *f)
{
    uint64_t m = 0;
    int nd = 0, nf = -1, j, nb;
    const uint8_t *c0, *c1, *id0, *h;
    uint32_t raw = 0;
    if (e > p && e[-1] == '\r') e--;
    if (e - p < 8 || *p != '(') return 0;
    for (p++; p < e && *p != ')'; p++) {
        if (*p >= '0' && *p <= '9') {
            if (++nd > 17) return 0;
            m = m * 10u + (uint64_t)(*p - '0');
            if (nf >= 0) nf++;
        } else if (*p == '.' && nf < 0) {
            nf = 0;
        } else {
            return 0;
        }
    }
    if (p + 2 >= e || p[1] != ' ' || nd == 0 || m >= ((uint64_t)1 << 53)) return 0;
    c0 = p + 2;
    for (p = c0; p < e && *p > ' ' && *p < 0x7f; p++) {}
    c1 = p;
    if (c1 == c0 || p >= e || *p != ' ') return 0;
    id0 = ++p;
    for (; p < e && *p != '#'; p++) {
        int hv = hexval(*p);
        if (hv < 0) return 0;
        raw = (raw << 4) | (uint32_t)hv;
    }
    h = p;
    if (h == e || h == id0 || h - id0 > 8) return 0;
    clear(f);
    for (p = h + 1, nb = 0; p + 1 < e && p[0] != ' '; p += 2, nb++) {
        int hi = hexval(p[0]), lo = hexval(p[1]);
        if (hi < 0 || lo < 0 || nb == 8) return 0;
        f->data[nb] = (uint8_t)(hi << 4 | lo);
    }
    if (p < e) { /* ' R' / ' T' and the end, or not this path */
        uint8_t d = (uint8_t)(p[1 < e - p ? 1 : 0] | 0x20);
        if (e - p != 2 || p[0] != ' ' || (d != 'r' && d != 't')) return 0;
    }
    if ((raw & CAN_ERR_FLAG) && (raw & CAN_ERR_BUSERROR)) return 0;
    f->t = (double)m / POW10[nf < 0 ? 0 : nf];
    f->id = raw & CAN_EFF_MASK;
    f->ext = (uint8_t)(h - id0 > 3);
    f->dlc = (uint8_t)nb;
    f->channel = trailing_index(c0, c1);
    (void)j;
    return 1;
}

/* '(T) CH ID#DATA [R|T]' -> 1 frame, 0 not taken here, -1 blank. */
static int candump_line(const uint8_t *p, const uint8_t *e, ht_frame *f)
{
    const uint8_t *ts[MAX_TOKENS], *te[MAX_TOKENS];
    const uint8_t *h, *d;
    uint32_t raw;
    int n = tokens(p, e, ts, te), nb, j;
    if (n == 0) return -1;
    if (n == 4) { /* a direction: ' R' / ' T' exactly (python-can tests temp[-2:]) */
        uint8_t c = (uint8_t)(*ts[3] | 0x20);
        if (te[3] - ts[3] != 1 || (c != 'r' && c != 't') || ts[3][-1] != ' ') return 0;
    } else if (n != 3) {
        return 0;
    }
    if (te[0] - ts[0] < 3 || *ts[0] != '(' || te[0][-1] != ')') return 0;
    clear(f);
    if (!decimal(ts[0] + 1, te[0] - 1, 0, &f->t)) return 0;
    h = memchr(ts[2], '#', (size_t)(te[2] - ts[2]));
    if (h == NULL || !hex_u32(ts[2], h, &raw)) return 0;
    d = h + 1;
    nb = (int)(te[2] - d);
    if (nb % 2 || nb > 16) return 0; /* also '##' (FD) and 'R' (remote): not hex */
    for (j = 0; j < nb / 2; j++) {
        int hi = hexval(d[2 * j]), lo = hexval(d[2 * j + 1]);
        if (hi < 0 || lo < 0) return 0;
        f->data[j] = (uint8_t)(hi << 4 | lo);
    }
    if ((raw & CAN_ERR_FLAG) && (raw & CAN_ERR_BUSERROR)) {
        /* as python-can reads them: the error class bits are not a frame's id or data */
        memset(f->data, 0, sizeof f->data);
        f->ext = 1;
        f->flags = FLAG_ERROR;
        return 1;
    }
    f->id = raw & CAN_EFF_MASK;
    f->ext = (uint8_t)(h - ts[2] > 3);
    f->dlc = (uint8_t)(nb / 2);
    f->channel = trailing_index(ts[1], te[1]);
    return 1;
}

/* '<stamp> <ch> <id>[x] Rx|Tx d <dlc> <bytes>...' (hex base) -> 1, else 0 / -1 blank. */
static int asc_line(const uint8_t *p, const uint8_t *e, ht_frame *f)
{
    const uint8_t *ts[MAX_TOKENS], *te[MAX_TOKENS];
    const uint8_t *id_e;
    uint32_t ch, id, dlc;
    int n = tokens(p, e, ts, te), j;
    if (n == 0) return -1;
    if (n < 6) return 0;
    clear(f);
    if (!decimal(ts[0], te[0], 1, &f->t)) return 0;
    f->t += 0.0; /* python-can: float(stamp) + start_time (0.0, relative) */
    if (!digits_u32(ts[1], te[1], 256u, &ch) || ch < 1) return 0;
    id_e = te[2];
    if ((id_e[-1] | 0x20) == 'x') {
        f->ext = 1;
        id_e--;
    }
    if (!hex_u32(ts[2], id_e, &id)) return 0;
    if (te[3] - ts[3] != 2 || !((ts[3][0] == 'R' || ts[3][0] == 'T') && ts[3][1] == 'x')) return 0;
    if (te[4] - ts[4] != 1 || ts[4][0] != 'd') return 0;
    if (te[5] - ts[5] != 1 || hexval(ts[5][0]) < 0) return 0;
    dlc = (uint32_t)hexval(ts[5][0]);
    if (dlc > 8 || n < 6 + (int)dlc) return 0;
    for (j = 0; j < (int)dlc; j++) {
        const uint8_t *b = ts[6 + j];
        long len = te[6 + j] - b;
        int hi, lo;
        if (len == 1) {
            hi = 0;
            lo = hexval(b[0]);
        } else if (len == 2) {
            hi = hexval(b[0]);
            lo = hexval(b[1]);
        } else {
            return 0;
        }
        if (hi < 0 || lo < 0) return 0;
        f->data[j] = (uint8_t)(hi << 4 | lo);
    }
    f->id = id;
    f->dlc = (uint8_t)dlc;
    f->channel = (uint8_t)(ch - 1u);
    return 1;
}

/* A TRC 2.x data line (type DT, data the last column, 2 hex digits a byte). */
static int trc_line(const uint8_t *p, const uint8_t *e, const ht_trc_cols *c, ht_frame *f)
{
    const uint8_t *ts[MAX_TOKENS], *te[MAX_TOKENS];
    uint32_t id, dlc, bus = 1;
    double off;
    int n = tokens(p, e, ts, te), j;
    if (n == 0) return -1;
    if (n < 0) return 0;
    if (*ts[0] == ';') return -1; /* a comment */
    if (n <= c->o || n <= c->t || n <= c->i || n <= c->l || n < c->d || (c->b >= 0 && n <= c->b))
        return 0;
    clear(f);
    if (!decimal(ts[c->o], te[c->o], 0, &off)) return 0;
    if (te[c->t] - ts[c->t] != 2 || ts[c->t][0] != 'D' || ts[c->t][1] != 'T') return 0;
    if (!hex_u32(ts[c->i], te[c->i], &id)) return 0;
    if (!digits_u32(ts[c->l], te[c->l], 8u, &dlc)) return 0;
    if (c->b >= 0 && !digits_u32(ts[c->b], te[c->b], 255u, &bus)) return 0;
    if (n != c->d + (int)dlc) return 0;
    for (j = 0; j < (int)dlc; j++) {
        const uint8_t *b = ts[c->d + j];
        int hi, lo;
        if (te[c->d + j] - b != 2) return 0;
        hi = hexval(b[0]);
        lo = hexval(b[1]);
        if (hi < 0 || lo < 0) return 0;
        f->data[j] = (uint8_t)(hi << 4 | lo);
    }
    f->t = off / 1000.0 + c->start; /* python-can: float(O) / 1000 + start */
    f->id = id;
    f->ext = (uint8_t)(te[c->i] - ts[c->i] > 4);
    f->dlc = (uint8_t)dlc;
    f->channel = (uint8_t)bus;
    return 1;
}

typedef int (*line_fn)(const uint8_t *, const uint8_t *, const ht_trc_cols *, ht_frame *);

static int candump_fn(const uint8_t *p, const uint8_t *e, const ht_trc_cols *c, ht_frame *f)
{
    (void)c;
    return candump_quick(p, e, f) ? 1 : candump_line(p, e, f);
}

static int asc_fn(const uint8_t *p, const uint8_t *e, const ht_trc_cols *c, ht_frame *f)
{
    (void)c;
    return asc_line(p, e, f);
}

/* The usual TRC data line in one pass, each token parsed as it is found (trc_line
 * first splits the line into tokens, then reads them again): 1 = the frame trc_line
 * makes of it, 0 = let trc_line decide (any doubt: another layout, a comment, a byte
 * it does not take). Only for the layouts whose data column comes after all others. */
static int trc_quick(const uint8_t *p, const uint8_t *e, const ht_trc_cols *c, ht_frame *f)
{
    uint8_t data[8];
    uint32_t id = 0, dlc = 0, bus = 1;
    double off = 0.0;
    int j = 0, ext = 0;
    if (c->o >= c->d || c->t >= c->d || c->i >= c->d || c->l >= c->d || c->b >= c->d) return 0;
    if (e > p && e[-1] == '\r') e--;
    for (;;) {
        const uint8_t *s;
        uint8_t k = 0;
        while (p < e && (k = byte_class(*p)) == 0u) p++;
        if (p == e) break;
        if (k == 2u || j == MAX_TOKENS) return 0;
        s = p;
        while (p < e && (k = byte_class(*p)) == 1u) p++;
        if (p < e && k == 2u) return 0;
        if (j == c->d && dlc > 0 && e - s == 3 * (int64_t)dlc - 1) {
            /* the data bytes as writers write them, 'HH HH .. HH' to the end of the
             * line: read in one go (any other spacing goes the token way below) */
            int nb;
            for (nb = 0; nb < (int)dlc; nb++) {
                const uint8_t *b = s + 3 * nb;
                const int hi = hexval(b[0]), lo = hexval(b[1]);
                if (hi < 0 || lo < 0 || (nb + 1 < (int)dlc && b[2] != ' ')) break;
                data[nb] = (uint8_t)(hi << 4 | lo);
            }
            if (nb == (int)dlc) {
                j += nb;
                break;
            }
        }
        if (j >= c->d) { /* a data byte: two hex digits */
            const int nb = j - c->d, hi = hexval(s[0]), lo = p - s == 2 ? hexval(s[1]) : -1;
            if (nb >= (int)dlc || hi < 0 || lo < 0) return 0;
            data[nb] = (uint8_t)(hi << 4 | lo);
        } else if (j == c->o) {
            if (*s == ';' || !decimal(s, p, 0, &off)) return 0;
        } else if (j == c->t) {
            if (p - s != 2 || s[0] != 'D' || s[1] != 'T') return 0;
        } else if (j == c->i) {
            if (!hex_u32(s, p, &id)) return 0;
            ext = p - s > 4;
        } else if (j == c->l) {
            if (!digits_u32(s, p, 8u, &dlc)) return 0;
        } else if (j == c->b) {
            if (!digits_u32(s, p, 255u, &bus)) return 0;
        } else if (j == 0 && *s == ';') {
            return 0; /* a comment */
        }
        j++;
    }
    if (j != c->d + (int)dlc || j <= c->l) return 0;
    clear(f);
    memcpy(f->data, data, dlc);
    f->t = off / 1000.0 + c->start; /* python-can: float(O) / 1000 + start */
    f->id = id;
    f->ext = (uint8_t)ext;
    f->dlc = (uint8_t)dlc;
    f->channel = (uint8_t)bus;
    return 1;
}

static int trc_fn(const uint8_t *p, const uint8_t *e, const ht_trc_cols *c, ht_frame *f)
{
    return trc_quick(p, e, c, f) ? 1 : trc_line(p, e, c, f);
}

static int64_t run(const uint8_t *buf, int64_t n, line_fn fn, const ht_trc_cols *c,
                   ht_frame *out, ht_slow *slow, int64_t *n_slow)
{
    int64_t pos = 0, line = 0, nf = 0, ns = 0;
    while (pos < n) {
        const uint8_t *nl = memchr(buf + pos, '\n', (size_t)(n - pos));
        int64_t end = nl ? (int64_t)(nl - buf) : n;
        int got = fn(buf + pos, buf + end, c, &out[nf]);
        if (got > 0) {
            nf++;
        } else if (got == 0) {
            slow[ns].line = line;
            slow[ns].start = pos;
            slow[ns].end = end;
            slow[ns].at = nf;
            ns++;
        }
        pos = end + 1;
        line++;
    }
    *n_slow = ns;
    return nf;
}

int64_t ht_candump(const uint8_t *buf, int64_t n, ht_frame *out, ht_slow *slow, int64_t *n_slow)
{
    return run(buf, n, candump_fn, NULL, out, slow, n_slow);
}

int64_t ht_asc(const uint8_t *buf, int64_t n, ht_frame *out, ht_slow *slow, int64_t *n_slow)
{
    return run(buf, n, asc_fn, NULL, out, slow, n_slow);
}

int64_t ht_trc(const uint8_t *buf, int64_t n, const ht_trc_cols *cols, ht_frame *out,
               ht_slow *slow, int64_t *n_slow)
{
    return run(buf, n, trc_fn, cols, out, slow, n_slow);
}

/* ---- Vector BLF ---------------------------------------------------------------- */

#define BLF_MAX_OBJECT (1 << 20) /* no real inner object is larger (see blf.py) */
#define BLF_CAN_MESSAGE 1u
#define BLF_CAN_MESSAGE2 86u
#define BLF_CAN_ERROR_EXT 73u
#define BLF_REMOTE 0x80u
#define BLF_EXT 0x80000000u
#define FLAG_REMOTE 2u

static uint16_t u16(const uint8_t *p) { return (uint16_t)(p[0] | p[1] << 8); }

static uint32_t u32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static uint64_t u64(const uint8_t *p) { return (uint64_t)u32(p) | (uint64_t)u32(p + 4) << 32; }

static int is_lobj(const uint8_t *p) { return p[0] == 'L' && p[1] == 'O' && p[2] == 'B' && p[3] == 'J'; }

static int plausible(const uint8_t *p)
{
    uint32_t hsize = u16(p + 4), size = u32(p + 8);
    return (hsize == 32 || hsize == 40) && size >= hsize && size <= BLF_MAX_OBJECT;
}

/* a frame from the object at p (size bytes); 0 when it is not one decoded here */
static int blf_frame(const uint8_t *p, uint32_t size, double start, ht_frame *f)
{
    uint32_t hsize = u16(p + 4), hver = u16(p + 6), type = u32(p + 12);
    uint32_t ch_at, dlc_at, id_at, data_at, id, k;
    const uint8_t *q = p + hsize;
    uint64_t ticks;
    if (hver != 1 && hver != 2) return 0;
    if (type == BLF_CAN_MESSAGE || type == BLF_CAN_MESSAGE2) {
        ch_at = 0, dlc_at = 3, id_at = 4, data_at = 8;
    } else if (type == BLF_CAN_ERROR_EXT) {
        ch_at = 0, dlc_at = 10, id_at = 16, data_at = 24;
    } else {
        return 0;
    }
    if (hsize + data_at + 8u > size) return 0;
    clear(f);
    ticks = u64(p + 24);
    f->t = (u32(p + 16) == 1u ? (double)ticks / 1e5 : (double)ticks / 1e9) + start;
    id = u32(q + id_at);
    f->id = id & CAN_EFF_MASK;
    f->ext = (uint8_t)((id & BLF_EXT) != 0);
    f->dlc = q[dlc_at];
    k = u16(q + ch_at);
    f->channel = (uint8_t)(k == 0u ? 0u : (k - 1u > 255u ? 255u : k - 1u));
    for (k = 0; k < 8u && k < f->dlc; k++) f->data[k] = q[data_at + k];
    if (type == BLF_CAN_ERROR_EXT)
        f->flags = FLAG_ERROR;
    else
        f->flags = (uint8_t)((q[2] & BLF_REMOTE) ? FLAG_REMOTE : 0u);
    return 1;
}

static int64_t lobj_in(const uint8_t *data, int64_t from, int64_t to, int64_t n)
{
    int64_t i;
    for (i = from; i < to && i + 4 <= n; i++)
        if (is_lobj(data + i)) return i;
    return -1;
}

/* the next plausible object header at or after from: its offset, or n */
static int64_t blf_resync(const uint8_t *data, int64_t n, int64_t from)
{
    int64_t i = from < 0 ? 0 : from;
    for (;;) {
        const uint8_t *hit = i + 4 <= n ? memchr(data + i, 'L', (size_t)(n - i)) : NULL;
        if (hit == NULL) return n;
        i = (int64_t)(hit - data);
        if (i + 4 > n) return n;
        if (is_lobj(data + i)) {
            if (i + 16 > n) return i; /* a header cut by the container's end: the tail */
            if (plausible(data + i)) return i;
        }
        i++;
    }
}

int64_t ht_blf_objects(const uint8_t *data, int64_t n, double start, ht_frame *out,
                       ht_slow *other, int64_t *n_other, ht_slow *damage, int64_t max_damage,
                       int64_t *n_damage, int64_t *tail)
{
    int64_t pos = 0, last = -4, nf = 0, no = 0, nd = 0;
    for (;;) {
        int64_t found = lobj_in(data, pos, pos + 8, n);
        uint32_t size;
        int kind = 0;
        if (found < 0) {
            if (pos + 8 > n) break; /* padding or a partial signature: the tail */
            kind = 1;
            found = pos;
        } else if (found + 16 > n) {
            pos = found;
            break;
        } else if (!plausible(data + found)) {
            kind = 2;
        }
        if (kind) {
            if (nd < max_damage) {
                damage[nd].line = kind;
                damage[nd].start = found;
                damage[nd].end = kind == 2 ? (int64_t)u32(data + found + 8) : 0;
                damage[nd].at = nf;
            }
            nd++;
            pos = blf_resync(data, n, kind == 1 ? last + 4 : found + 4);
            if (pos >= n) break;
            continue;
        }
        size = u32(data + found + 8);
        if (found + (int64_t)size > n) {
            pos = found;
            break;
        }
        if (blf_frame(data + found, size, start, &out[nf])) {
            nf++;
        } else {
            other[no].line = (int64_t)u32(data + found + 12);
            other[no].start = found;
            other[no].end = found + (int64_t)size;
            other[no].at = nf;
            no++;
        }
        last = found;
        pos = found + (int64_t)size;
    }
    *tail = pos < n ? pos : n;
    *n_other = no;
    *n_damage = nd;
    return nf;
}

/* ---- MCAP chunks ---------------------------------------------------------------- */

#define MCAP_SCHEMA 0x03
#define MCAP_CHANNEL 0x04
#define MCAP_MESSAGE 0x05

/* can_msgs/msg/Frame in little-endian CDR: encapsulation 00 01 00 00, header.stamp
 * (int32 sec, uint32 nanosec), header.frame_id (uint32 length with the NUL, chars),
 * padding to 4 (counted after the encapsulation), uint32 id, bool is_rtr,
 * is_extended, is_error, uint8 dlc, uint8[8] data. */
static int ros2_frame(const uint8_t *d, uint64_t len, ht_frame *f)
{
    uint64_t p;
    int32_t sec;
    if (len < 32 || d[0] != 0 || d[1] != 1) return 0;
    p = 16u + (uint64_t)u32(d + 12);
    p += (4u - ((p - 4u) & 3u)) & 3u;
    if (p + 16u != len) return 0;
    sec = (int32_t)u32(d + 4);
    f->t = (double)sec + (double)u32(d + 8) / 1e9;
    f->id = u32(d + p);
    f->flags = (uint8_t)((d[p + 4] ? FLAG_REMOTE : 0u) | (d[p + 6] ? FLAG_ERROR : 0u));
    f->ext = (uint8_t)(d[p + 5] != 0);
    f->dlc = d[p + 7];
    f->channel = 0;
    memcpy(f->data, d + p + 8, 8);
    return 1;
}

int64_t ht_mcap_chunk(const uint8_t *data, int64_t n, int64_t *pos, const uint8_t *kinds,
                      ht_frame *out, int64_t *counts)
{
    int64_t at = *pos, nf = 0;
    counts[3] = 0;
    while (at < n) {
        uint8_t op;
        uint64_t len;
        const uint8_t *c;
        if (n - at < 9) {
            counts[3] = -1;
            break;
        }
        op = data[at];
        len = u64(data + at + 1);
        if (len > (uint64_t)(n - at - 9)) {
            counts[3] = -1;
            break;
        }
        if (op == MCAP_SCHEMA || op == MCAP_CHANNEL) {
            counts[3] = op;
            break;
        }
        c = data + at + 9;
        if (op == MCAP_MESSAGE && len >= 22u) {
            uint8_t kind = kinds[u16(c)];
            const uint8_t *d = c + 22;
            uint64_t dl = len - 22u;
            if (kind == 1) {
                if (dl % sizeof(ht_frame)) {
                    counts[0]++;
                } else {
                    memcpy(&out[nf], d, (size_t)dl);
                    nf += (int64_t)(dl / sizeof(ht_frame));
                }
            } else if (kind == 2) {
                if (ros2_frame(d, dl, &out[nf]))
                    nf++;
                else
                    counts[1]++;
            } else if (kind == 3) {
                counts[2]++;
            }
        }
        at += 9 + (int64_t)len;
    }
    *pos = at;
    return nf;
}

int64_t ht_count_lines(const uint8_t *buf, int64_t n)
{
    int64_t count = 0;
    const uint8_t *p = buf, *end = buf + n;
    while (p < end) {
        const uint8_t *q = memchr(p, '\n', (size_t)(end - p));
        if (q == NULL) {
            break;
        }
        ++count;
        p = q + 1;
    }
    return count;
}
