/* hd_test_frames.h - CAN frames of the default matrix for the C tests: one frame of a
 * message with every signal at one raw value, counter and checksum filled in. */
#ifndef HD_TEST_FRAMES_H
#define HD_TEST_FRAMES_H
#include <stdint.h>
#include <string.h>
#include "hd_can.h"
#include "hd_can_default.h"

static inline uint32_t nibble_sum(uint64_t u, uint32_t pgn)
{
    uint32_t s = 0;
    int i;
    for (i = 0; i < 15; ++i) s += (uint32_t)((u >> (4 * i)) & 0xFu);
    return (s + (pgn & 0xFFu) + ((pgn >> 8) & 0xFFu) + ((pgn >> 16) & 0xFFu)) & 0xFu;
}

/* one frame of message i (index in hd_can_default.msg) at t, every signal at raw value r;
 * mid_range: a signal whose raw maximum r exceeds gets raw_max / 2 instead (a plausible
 * value), else r is masked to the signal's length as it is */
static inline hd_can_frame frame_with(int32_t i, double t, uint64_t r, uint32_t cnt, int mid_range)
{
    const hd_can_message *m = &hd_can_default.msg[i];
    hd_can_frame f;
    uint64_t u = ~(uint64_t)0;
    uint32_t k;
    int b;
    memset(&f, 0, sizeof f);
    for (k = 0; k < m->nsig; ++k) {
        const hd_can_signal *s = &hd_can_default.sig[m->sig0 + k];
        uint64_t mask = s->length >= 64u ? ~(uint64_t)0 : (((uint64_t)1 << s->length) - 1u);
        uint64_t v = mid_range && r > s->raw_max ? s->raw_max / 2u : r;
        u &= ~(mask << s->start);
        u |= (v & mask) << s->start;
    }
    if (m->cnt_start != HD_CAN_NO_FIELD) {
        u &= ~((uint64_t)0xF << m->cnt_start);
        u |= (uint64_t)(cnt & 0xFu) << m->cnt_start;
        u &= ~((uint64_t)0xF << m->crc_start);
        u |= (uint64_t)nibble_sum(u, m->pgn) << m->crc_start;
    }
    f.t = t;
    f.id = (0x18u << 24) | (m->pgn << 8) | 0x90u; /* inputs are PDU2: PS is part of the PGN */
    f.ext = 1;
    f.dlc = m->dlc;
    for (b = 0; b < 8; ++b) f.data[b] = (uint8_t)(u >> (8 * b));
    return f;
}

#endif
