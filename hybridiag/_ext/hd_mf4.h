/* ASAM MDF 4 bus-logging records to frames, for replay (hybridiag/formats/mf4.py).
 *
 * Host-side code of the Python package, not part of the ECU core (csrc/). The block
 * reader (hybridiag/formats/mf4_blocks.py) finds a CAN group's fixed-layout records and
 * inflates its data blocks; this turns the records of one block into frames in one
 * pass, by the rules of mf4._frames (python-can's MF4Reader fields), which it replaces
 * for the layouts it takes (see ht_mf4_frames). Byte j of record i is at
 * base[i * rs + j * cs]: rs = stride, cs = 1 for records stored one after the other,
 * rs = 1, cs = records for a transposed (column by column) block, read in place.
 */
#ifndef HD_MF4_H
#define HD_MF4_H

#include <stdint.h>

#include "hd_textlog.h"

/* A byte-aligned little-endian field: byte of the record (record id included) and size
 * 1, 2, 4 or 8; size 0 = the group has no such field. float_ = 1: IEEE binary64 (the
 * time channel only), else unsigned; signed = 1: a signed integer (time only). */
typedef struct {
    int32_t pos;
    int32_t size;
    int32_t float_;
    int32_t signed_;
} ht_mf4_field;

typedef struct {
    ht_mf4_field time;     /* size 0: a virtual master, t = record index */
    ht_mf4_field id, ide, dlc, length, channel, edl, rtr;
    int32_t data_pos;      /* DataBytes: first byte, bytes in the file (0: none) */
    int32_t data_size;
    int32_t kind;          /* 0 CAN_DataFrame, 1 CAN_RemoteFrame, 2 CAN_ErrorFrame */
    int32_t rec_id_size;   /* 0, 1, 2, 4, 8: the record id in front of each record */
    uint64_t record_id;
    int32_t inval_byte;    /* the structure's invalidation bit: byte, mask; -1 none */
    int32_t inval_mask;
    int32_t lin;           /* 1: t = t * a (+ b when b != 0), as asammdf converts */
    double a, b;
    double start;          /* the header's start time, added to every t */
} ht_mf4_group;

/* The frames of records 0 .. n-1 (first = index of record 0 in the group, the time of
 * a virtual master), written to out (n entries) in record order, the records whose
 * invalidation bit is set left out. Returns the number written, or -1 when a record's
 * id is not the group's (nothing is written then). The fields a frame takes:
 * t = time (+ conversion) + start; id = ID & 0x1FFFFFFF; ext = IDE != 0 (1 without
 * IDE); channel = BusChannel clipped to 0..255; flags: EDL -> FD, remote frames REMOTE,
 * error frames ERROR (and RTR -> REMOTE); dlc = DLC (remote, at most 255) or DataLength
 * at most the DataBytes' size and 255; data = the first DataBytes, zero from the dlc
 * on. The caller gives only fields of up to 4 bytes for DLC and DataLength (mf4.py
 * reads wider ones by numpy). */
int64_t ht_mf4_frames(const uint8_t *base, int64_t n, int64_t rs, int64_t cs,
                      const ht_mf4_group *g, int64_t first, ht_frame *out);

#endif
