/* Bulk parsers of text CAN logs (candump -L, Vector ASC, PEAK TRC 2.x) for replay.
 *
 * Host-side code of the Python package, not part of the ECU core (csrc/): it reads
 * files, not buses. Each parser takes a block of whole lines and fills frame records
 * for the lines of the common, machine-written shape; every other non-blank line is
 * handed back by position so that Python can read it the way python-can does. A line
 * is only taken here when its frame is exactly what python-can would make of it.
 */
#ifndef HD_TEXTLOG_H
#define HD_TEXTLOG_H

#include <stdint.h>

/* One frame: hybridiag.can.frames.FRAME_DTYPE byte for byte (24 bytes, packed). */
typedef struct {
    double t;
    uint32_t id;
    uint8_t ext;
    uint8_t flags;
    uint8_t dlc;
    uint8_t channel;
    uint8_t data[8];
} ht_frame;

/* A line left to Python: (line index in the block, byte start, byte end, frames before it). */
typedef struct {
    int64_t line;
    int64_t start;
    int64_t end;
    int64_t at;
} ht_slow;

/* The TRC 2.x column positions (token index, -1 when absent). */
typedef struct {
    int32_t o, t, i, l, d, b;
    double start; /* python-can's start time, s */
} ht_trc_cols;

/* Each parser reads buf[0:n] (whole lines, n > 0 and buf[n-1] == '\n'), writes up to
 * one frame per line to out and up to one entry per line to slow (both sized by the
 * caller to the number of lines), sets *n_slow and returns the number of frames. */
/* Newlines in buf[0..n): the lines of a block (memchr: several times bytes.count). */
int64_t ht_count_lines(const uint8_t *buf, int64_t n);
int64_t ht_candump(const uint8_t *buf, int64_t n, ht_frame *out, ht_slow *slow, int64_t *n_slow);
int64_t ht_asc(const uint8_t *buf, int64_t n, ht_frame *out, ht_slow *slow, int64_t *n_slow);
int64_t ht_trc(const uint8_t *buf, int64_t n, const ht_trc_cols *cols, ht_frame *out,
               ht_slow *slow, int64_t *n_slow);

/* Vector BLF: the inner objects of one container's data (decompressed, with the tail of
 * the previous container in front). CAN_MESSAGE (1), CAN_MESSAGE2 (86) and
 * CAN_ERROR_EXT (73) with object header v1/v2 become frames (t = ticks / 1e5 or / 1e9
 * + start, python-can's float); every other whole object goes to other[] (line = its
 * type, start/end = its bytes, at = frames before it) for python-can's object parser.
 * Damage (no object where one should start, an impossible size) is noted in damage[]
 * (line = 1 no object / 2 bad size, start = offset, end = the size read, at = frames
 * before) up to max_damage entries and counted in *n_damage; the walk goes on at the
 * next plausible object header. out and other need n / 32 + 1 entries. *tail = offset
 * of the incomplete object that continues in the next container (n when none). */
int64_t ht_blf_objects(const uint8_t *data, int64_t n, double start, ht_frame *out,
                       ht_slow *other, int64_t *n_other, ht_slow *damage, int64_t max_damage,
                       int64_t *n_damage, int64_t *tail);

/* MCAP: the records of one decompressed chunk from *pos on. kinds[channel id]: 0 not
 * CAN frames, 1 the batch channel (FRAME records), 2 ROS 2 can_msgs/msg/Frame (CDR), 3
 * ROS 2 beside a batch channel (counted, not read). Stops at a Schema or Channel record
 * (counts[3] = its opcode; Python reads it and calls again after it), at the end
 * (counts[3] = 0) or at a record that overruns the chunk (counts[3] = -1); *pos is
 * where it stopped. counts[0] batch messages of a wrong size, counts[1] undecodable
 * ROS 2 messages, counts[2] ROS 2 messages beside the batch channel. out needs
 * n / 24 + 1 entries. Returns the number of frames. */
int64_t ht_mcap_chunk(const uint8_t *data, int64_t n, int64_t *pos, const uint8_t *kinds,
                      ht_frame *out, int64_t *counts);

#endif
