/* What the libFuzzer targets share: a reader over the fuzzer's bytes and a way to fail
 * that the fuzzer records as a crash (with the input that caused it). */
#ifndef HD_FUZZ_COMMON_H
#define HD_FUZZ_COMMON_H
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    const uint8_t *p;
    size_t n;
} fz_bytes;

/* next n bytes into dst (zeros once the input is used up) */
static inline void fz_take(fz_bytes *b, void *dst, size_t n)
{
    size_t k = n < b->n ? n : b->n;
    memset(dst, 0, n);
    memcpy(dst, b->p, k);
    b->p += k;
    b->n -= k;
}

static inline uint8_t fz_u8(fz_bytes *b)
{
    uint8_t v;
    fz_take(b, &v, 1);
    return v;
}

static inline uint32_t fz_u32(fz_bytes *b)
{
    uint32_t v;
    fz_take(b, &v, 4);
    return v;
}

#define FZ_REQUIRE(cond)                                                          \
    do {                                                                          \
        if (!(cond)) {                                                            \
            fprintf(stderr, "%s:%d: property failed: %s\n", __FILE__, __LINE__, #cond); \
            abort();                                                              \
        }                                                                         \
    } while (0)

#endif
