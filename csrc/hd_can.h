/* hd_can.h - CAN frame decoding by a table: the CAN matrix as data.
 *
 * A CAN matrix (hd_can_matrix) lists messages by J1939 PGN and their signals as
 * bit fields (unsigned, little-endian: what the project's DBC uses). It is
 * configuration, apart from state: hd_can_default.c holds the one generated from
 * dbc/hybridiag.dbc (tools/gen_can.py), and hybridiag.can.csampler builds the same
 * table at run time from any DBC.
 *
 * J1939 semantics (docs/can.md), as hybridiag.can.codec applies them:
 * - a message is found by PGN: priority and source address are ignored, and for PDU1
 *   PGNs (PF < 240) the destination byte too; only 29-bit ids are J1939;
 * - a frame whose DLC differs from the message's is not used (HD_CAN_BAD_DLC);
 * - proprietary messages carry a 4-bit counter and a 4-bit checksum: the sum of the
 *   payload's nibbles 0..14 and the PGN's three bytes, mod 16 (HD_CAN_BAD_CRC);
 * - a raw value above a signal's valid maximum (J1939 error 0xFE.., not available
 *   0xFF..) is unavailable: its valid bit is 0.
 *
 * Physical values are raw * scale + offset in double: the matrix has 28-bit signals,
 * and a 28-bit raw value does not fit float's 24-bit mantissa. Frame times are double
 * too (a log's epoch time needs it).
 */
#ifndef HD_CAN_H
#define HD_CAN_H
#include "hd_types.h"

#define HD_CAN_MAX_MSG 64   /* messages of a matrix */
#define HD_CAN_MAX_SIG 256  /* signals of a matrix, all messages together */
#define HD_CAN_NO_FIELD 255u /* counter/checksum start bit of a message without one */

/* frame flags, = hybridiag.can.frames.FLAG_x */
#define HD_CAN_FLAG_ERROR 1
#define HD_CAN_FLAG_REMOTE 2

/* decode status of a frame */
#define HD_CAN_OK 0
#define HD_CAN_UNKNOWN_ID 1
#define HD_CAN_ERROR_FRAME 2
#define HD_CAN_BAD_DLC 3
#define HD_CAN_BAD_CRC 4

/* One received frame; the layout of hybridiag.can.frames.FRAME_DTYPE (24 bytes). */
typedef struct {
    double t;          /* s, log time */
    uint32_t id;       /* arbitration id, no flag bits */
    uint8_t ext;       /* 1 = 29-bit id */
    uint8_t flags;     /* HD_CAN_FLAG_x */
    uint8_t dlc;       /* data length code as received */
    uint8_t channel;   /* logger channel */
    uint8_t data[8];
} hd_can_frame;

typedef struct {
    double scale;
    double offset;
    uint64_t raw_max;  /* largest valid raw value */
    uint8_t start;     /* bit position of the least significant bit, 0..63 */
    uint8_t length;    /* bits, 1..64 */
    int16_t slot;      /* where a sampler holds it (hd_sampler.h), -1 if it does not */
} hd_can_signal;

typedef struct {
    uint32_t pgn;
    uint8_t dlc;
    uint8_t cnt_start; /* 4-bit counter, HD_CAN_NO_FIELD if none */
    uint8_t crc_start; /* 4-bit checksum, HD_CAN_NO_FIELD if none */
    int8_t input;      /* the sampler's input message index, -1 if not an input */
    uint16_t sig0;     /* its signals are sig[sig0 .. sig0 + nsig - 1] */
    uint16_t nsig;
} hd_can_message;

/* The matrix: messages sorted by PGN, no PGN twice. */
typedef struct {
    int32_t n_msg;
    int32_t n_sig;
    hd_can_message msg[HD_CAN_MAX_MSG];
    hd_can_signal sig[HD_CAN_MAX_SIG];
} hd_can_matrix;

/* HD_OK, or HD_ERR_ARG when the matrix breaks its rules (sizes, PGN order, a signal
 * outside its message's 64 bits, a message's signals outside sig[]). */
int32_t hd_can_check(const hd_can_matrix *mx);

/* J1939 PGN of a 29-bit id. */
uint32_t hd_can_pgn(uint32_t id);

/* Index of the frame's message in mx->msg, or -1 (11-bit id, unknown PGN). */
int32_t hd_can_lookup(const hd_can_matrix *mx, const hd_can_frame *f);

/* The frame's 8 data bytes as a little-endian word, bytes past its DLC cleared. */
uint64_t hd_can_payload(const hd_can_frame *f);

/* Decode one frame: HD_CAN_x status; *msg = message index (-1 unless OK, BAD_DLC or
 * BAD_CRC); on OK, *counter = its counter (0 without one). Values are not touched. */
int32_t hd_can_classify(const hd_can_matrix *mx, const hd_can_frame *f, int32_t *msg,
                        uint64_t *payload, int32_t *counter);

/* Signal s of payload u: its physical value in *value and true, or false (and *value
 * untouched) when the raw value is above its valid maximum. */
bool hd_can_signal_value(const hd_can_signal *s, uint64_t u, double *value);

#endif
