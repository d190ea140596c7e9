/* hd_sampler.h - the 80 Hz zero-order-hold sampler, clocked by frame timestamps alone.
 *
 * Frames in, samples out: what runs between the bus (or a log) and hd_step. The rules
 * are those of DESIGN.md "Time" and hybridiag/can/sampler.py, which drives this code:
 *
 * - A fixed grid of period Ts is anchored at the first usable input frame, at a: window
 *   k holds the frames received in [a + (k - 1/2) Ts, a + (k + 1/2) Ts) and is labelled
 *   with the plant's sample time t_k = a - Ts/2 + k Ts. A frame never goes to a window
 *   before the open one (it is then "late").
 * - A window closes when a frame of a later window arrives, or earlier, as soon as every
 *   input message has been received in it (close_early) unless it holds a frame off its
 *   schedule (below: a stall's clump closes once, so the grid keeps time); a frame of
 *   that window that comes after it belongs to the next one.
 * - Grace (grace > 0): a frame up to `grace` after the open window's end still belongs
 *   to it when its message has not been received in it yet (and another has): a burst
 *   spread by the bus, by the senders' jitter or by a logger's pacing stays one sample.
 *   grace < Ts / 2, so a window's frames never reach the middle of the next one.
 * - Closing emits one sample per window, empty windows included. Without alignment
 *   (align = 0) it holds the latest value of every input signal (ZOH).
 * - Alignment (align = 1): the ECUs of a truck send from their own clocks, so the
 *   latest frames of two messages may have been read up to a period apart, and a
 *   residual that compares them sees what the signal did in between. A sample is then
 *   taken at one instant for all messages, the common instant
 *       tau = max(min_j t_last[j], b - align_lag)
 *   over the messages j that are not stale, b the sample instant (below): the newest
 *   time every such message has passed, never more than align_lag before b (a lost
 *   frame or a sender that stops holds tau back at most that long). Message j is
 *   taken at tau from its last two frames (t_prev, v_prev), (t_last, v_last):
 *       w = (tau - t_prev) / (t_last - t_prev), clamped to [0, 1],
 *       v = v_prev + w (v_last - v_prev)                       (linear interpolation)
 *   or, for the slots of cfg.hold (states that step: gear, pedal), v = v_prev while
 *   tau < t_last, the value in effect at tau. v = v_last as without alignment for the
 *   burst at tau: the messages whose last frames follow tau one after another, each at
 *   most align_tol after the one before (frames the bus serialised back to back were
 *   read at one instant: one sender's messages, or a plant's whole burst); and when
 *   the message has no previous frame since the grid was anchored, when its last frame
 *   is older than tau (held back by align_lag), when the two frames are not in time
 *   order, or when either value is not available. So a log whose frames of one sample
 *   follow each other at most align_tol apart gives the samples it gave without
 *   alignment, bit for bit. A frame's time is when it was received, not when its
 *   sender read the sensors: release jitter and bus queueing shift it, so tau carries
 *   that error (a few ms), where the latest value carried up to a period.
 * - A signal is unavailable in a sample when its message's last frame is older than
 *   `timeout` when the sample is taken (the end of its window, or the frame that closed
 *   it if that came earlier), or when it carried not-available/error.
 * - A silence of the input messages longer than max_gap, or a jump back in time by as
 *   much, closes the open window and anchors the grid anew at the next input frame.
 * - Lost frames: for messages with a counter, from the counter step unwrapped by the
 *   window step between two frames; for the others, the closed windows that had input
 *   frames but none of that message, except a window that the message's next frame
 *   shows was only skipped: it comes two windows after the one before it but less than
 *   1.5 Ts after it in time (a sender whose clock drifts or jitters across a window
 *   boundary leaves one window without its frame and puts two in the next).
 *
 * - Schedule (cycle[j] = c > 0): a frame's receive time is the sample instant of its
 *   values only while the message arrives on its sender's schedule. A receiver that
 *   stalls (a loaded gateway, a guest VM, a receive task that falls behind) gets the
 *   frames of the stall late and then clumped, faster than any sender sends them, and
 *   a sample of those times mixes instants a stall apart. Per message, on each frame:
 *       dt = t - t_last, n = its counter step (1 without a counter),
 *       behind = max(0, behind + dt - n c - c/8)     (backlog; the c/8 leak forgets
 *                                                     jitter and clock drift)
 *   and the frame is off its schedule when it comes faster than its sender sends while
 *   the message is a whole cycle behind (dt < c/2 and behind >= c before this frame: a
 *   frame less than a cycle late lands at most one window off, as after a lost
 *   frame, and is left alone), or, with a
 *   counter, later than the counter allows (dt > (n + 1) c: delayed, not lost). Its
 *   message's signals are then invalid in every sample taken up to sched_hold after
 *   such a frame (the sample that holds the frame included: sched_hold >= Ts), and
 *   in the samples it closes (taken when it comes: a stall's windows, which hold the
 *   message's values from before the stall), as for a stale message, and counted
 *   (stats.off_schedule_*). Senders with jitter below a cycle
 *   and frame loss never trigger it alone (lost frames make the backlog no larger with a
 *   counter, one cycle without); an as-fast-as-possible feed (every frame faster
 *   than its cycle, never behind) neither, except for the frames that catch up a
 *   stall in it.
 *
 * Both closing rules look at the frame sequence only, so the same frames give the same
 * samples whether they come in one call, in chunks, or frame by frame. Work per frame
 * is bounded: one lookup, one decode, and at most max_gap / Ts + 2 samples emitted,
 * each n_in + n_slot steps (alignment: two passes over the messages, one
 * interpolation per slot: + - * / only).
 */
#ifndef HD_SAMPLER_H
#define HD_SAMPLER_H
#include "hd_types.h"
#include "hd_can.h"

#define HD_SMP_MAX_IN 16    /* input messages */
#define HD_SMP_MAX_SLOT 32  /* input signals held */
#define HD_SMP_MAX_GAP_SAMPLES 65536 /* max_gap / Ts at most: bounds the samples one frame emits */

#define HD_SMP_ERR_FULL (-3) /* the output cannot take the samples of one frame */

typedef struct {
    double Ts;          /* s, sample period */
    double timeout;     /* s, age at which a held value goes stale */
    double max_gap;     /* s, silence (or jump back) that anchors the grid anew; Ts .. Ts * HD_SMP_MAX_GAP_SAMPLES */
    int32_t close_early; /* 1: close a window as soon as every input message is in it */
    int32_t n_in;       /* input messages: those with mx.msg[].input = 0 .. n_in - 1 */
    int32_t n_slot;     /* input signals: mx.sig[].slot = 0 .. n_slot - 1 */
    double grace;       /* s, 0 .. Ts / 2 (exclusive): see "Grace" above; 0 = none */
    int32_t align;      /* 1: take every sample at the common instant (see "Alignment"); 0: latest values */
    double align_tol;   /* s, 0 .. Ts: frames at most this far apart are back to back (one burst): see "Alignment" */
    double align_lag;   /* s, 0 .. timeout: tau is never earlier than the sample instant minus this */
    uint32_t hold;      /* bit per slot: a state that steps, held (not interpolated) at tau */
    double cycle[HD_SMP_MAX_IN]; /* s, each input message's cycle time (DBC GenMsgCycleTime): see "Schedule"; 0 = not checked */
    double sched_hold;  /* s, 0 .. timeout: a message off its schedule stays invalid this long after its last such frame */
} hd_smp_config;

/* Counts since hd_smp_init; read-only for the caller. */
typedef struct {
    int64_t frames_in;      /* frames with a finite time */
    int64_t frames_used;    /* decoded input frames */
    int64_t frames_other;   /* decoded, known, not inputs */
    int64_t unknown_ids;
    int64_t bad_dlc;
    int64_t bad_checksum;
    int64_t bad_time;       /* NaN/inf time: not used */
    int64_t error_frames;   /* error and remote frames */
    int64_t late_frames;    /* put in a later window than their time says */
    int64_t restarts;       /* grid anchored anew after a gap */
    int64_t samples;
    int64_t off_schedule_frames;  /* input frames received off their message's schedule ("Schedule") */
    int64_t off_schedule_samples; /* samples with a message invalid for it */
    int64_t received[HD_SMP_MAX_IN];
    int64_t lost[HD_SMP_MAX_IN];
    int64_t invalid_values[HD_CAN_MAX_SIG]; /* decoded not-available/error raw values */
} hd_smp_stats;

typedef struct {
    bool anchored;
    double anchor;          /* s, time of the frame that anchored the grid */
    int64_t k_open;         /* the open window */
    uint32_t seen;          /* input messages received in the open window */
    bool have_used;
    double last_used_t;     /* time of the last input frame */
    double value[HD_SMP_MAX_SLOT]; /* held values */
    uint32_t value_ok;      /* bit per slot: the held value is available */
    double value_prev[HD_SMP_MAX_SLOT]; /* values of the frame before (alignment) */
    uint32_t prev_ok;       /* bit per slot: value_prev is available */
    double t_last[HD_SMP_MAX_IN];  /* time of each input message's last frame */
    double t_prev[HD_SMP_MAX_IN];  /* time of the frame before it */
    bool have_msg[HD_SMP_MAX_IN];  /* since the last restart */
    bool have_prev[HD_SMP_MAX_IN]; /* two frames since the last restart */
    int64_t last_k[HD_SMP_MAX_IN]; /* window of its last frame */
    int64_t miss_k[HD_SMP_MAX_IN]; /* the last window counted without its frame (no counter) */
    int32_t last_cnt[HD_SMP_MAX_IN];
    uint32_t slots_of[HD_SMP_MAX_IN]; /* from the matrix at init: slots of each input message */
    uint32_t counted;       /* from the matrix at init: input messages with a counter */
    double behind[HD_SMP_MAX_IN];    /* s, how far each message's frames run behind its schedule */
    double off_until[HD_SMP_MAX_IN]; /* s, its signals are invalid in samples taken up to this instant */
    uint32_t off_seen;      /* input messages off their schedule since the grid was anchored */
    uint32_t off_open;      /* input messages with a frame off its schedule in the open window */
    hd_smp_stats stats;
} hd_smp_state;

/* Where samples go: caller-owned arrays of cap entries (value: cap * n_slot). */
typedef struct {
    int32_t cap;
    int32_t n;            /* filled */
    int64_t *k;           /* window index since the anchor */
    double *t;            /* sample time t_k, log time */
    double *t_close;      /* when it was closed: the frame that closed it */
    double *value;        /* [i * n_slot + slot]: value at the sample (meaningless where not valid) */
    uint32_t *valid;      /* bit per slot: available */
    uint32_t *stale;      /* bit per input message: its last frame too old */
    uint32_t *window;     /* bit per input message: received in this window */
} hd_smp_out;

/* HD_OK, or HD_ERR_ARG for NULL, an invalid matrix (hd_can_check) or configuration. */
int32_t hd_smp_init(hd_smp_state *st, const hd_smp_config *cfg, const hd_can_matrix *mx);

/* Take frames f[0 .. n-1] in order; emit completed samples into out (appending at
 * out->n). Returns the number of frames consumed: all n, or fewer when out filled up
 * (call again with the rest and an emptied out); HD_SMP_ERR_FULL if an empty out cannot
 * take one frame's samples (cap < max_gap / Ts + 3), HD_ERR_ARG for bad arguments. */
int32_t hd_smp_feed(hd_smp_state *st, const hd_smp_config *cfg, const hd_can_matrix *mx,
                    const hd_can_frame *f, int32_t n, hd_smp_out *out);

/* End of stream (or restart): close the open window if it holds a frame. Returns the
 * samples emitted (0 or 1), or HD_SMP_ERR_FULL when out is full. */
int32_t hd_smp_flush(hd_smp_state *st, const hd_smp_config *cfg, hd_smp_out *out);

#endif
