/* hd_node.h - the diagnosis ECU's real-time path: CAN frames in, CAN frames out.
 *
 * What an ECU team calls, all in C: the frames of the bus go through the sampler
 * (hd_sampler.h) into 80 Hz samples, each sample through hd_step (hd_runtime.h), and
 * each verdict comes back packed as CAN frames: per test Tn (4.12), alarm and valid in
 * the messages HD_<SYS>_A/B, the fault size estimates in HD_<SYS>_S1.., and the DM1 (J1939-73) of the confirmed faults, once a
 * second and on change, by BAM (J1939-21) when it holds more than one DTC.
 *
 * Integration (two tasks, one node state, caller-owned):
 *   hd_node nd;                                   sizeof(hd_node) = hd_node_size() bytes
 *   hd_node_init(&nd, &cfg, &hd_can_default, &hd_calib_default, HD_SYS_DS2);
 *   CAN receive task, per frame (or per block): hd_node_rx(&nd, &frame, 1);
 *   12.5 ms task:  n = hd_node_task(&nd, now, tx, cap, &n_tx, NULL, 0);  send tx[0 .. n_tx-1]
 * Frame times (hd_can_frame.t) and `now` are seconds on one clock: the receive
 * timestamps of the CAN driver. The sampler runs on frame times alone (DESIGN.md
 * "Time"), so the verdicts do not depend on when the task runs; `now` only tells the
 * node how late it is.
 *
 * Receive task -> task: closed samples wait in a queue of HD_NODE_QUEUE events (a DM11,
 * or a Request for it, is queued as an event too, so it clears the DTCs between the
 * samples it fell between). A node that falls behind knows it and says so:
 * - queue full: the sample is not computed and counted (stats.overruns); the next
 *   computed sample is preceded by one step with every input unavailable, so every
 *   test restarts (invalid, then its hold-off) instead of integrating across the gap;
 * - the sampler anchored its grid anew after a silence of all inputs (max_gap): the same
 *   invalid step (a replay with a longer max_gap fills the gap with stale samples,
 *   invalid as well);
 * - a verdict computed more than cfg.deadline after the frame that closed its sample:
 *   counted (stats.late_verdicts); it is still exact, as the samples depend on frame
 *   times only;
 * - the receiver stalled (frames late, then clumped faster than their DBC cycle, with
 *   cfg.smp.cycle set): their signals are invalid for cfg.smp.sched_hold, counted
 *   (nd.smp.stats.off_schedule_frames/_samples; hd_sampler.h "Schedule");
 * - frames lost, late for their window, stale, not available or malformed: counted by
 *   the sampler (nd.smp.stats); the tests that need their signals are invalid.
 * Timing never raises an alarm: it only ever makes tests invalid.
 *
 * Output frames are stamped on bus time: t_close + delay + j * stagger for message j
 * of a sample, its DM1 after them (a bus driver may stamp them anew when it sends).
 *
 * Not thread-safe per node: if the receive task pre-empts the 12.5 ms task, the caller
 * serialises hd_node_rx and hd_node_task (a lock or a frame FIFO between them).
 * Distinct nodes are independent. No function allocates; every call does bounded work:
 * hd_node_rx per frame one sampler step and at most HD_NODE_SMP_CAP samples queued;
 * hd_node_task per event one or two hd_step and at most HD_NODE_TX_MAX frames packed.
 */
#ifndef HD_NODE_H
#define HD_NODE_H
#include "hd_types.h"
#include "hd_can.h"
#include "hd_sampler.h"
#include "hd_runtime.h"

#define HD_NODE_MAX_OUT 6       /* verdict messages of one system: test and size frames */
#define HD_NODE_MAX_OUT_SIG 16  /* signals of one verdict message */
#define HD_NODE_QUEUE 64        /* events (samples, DM11) between rx and task */
#define HD_NODE_SMP_CAP 48      /* samples one frame may close: cfg.smp.max_gap <= 45 Ts */
#define HD_NODE_DM1_MAX 34      /* DM1 bytes: lamps, flash, 4 per DTC (HD_N_FAULTS) */
#define HD_NODE_TX_MAX 16       /* frames one event may put out: verdicts, BAM, DM1 */

/* what a verdict signal carries (hd_node_out_msg.role) */
#define HD_NODE_SIG_NA 0        /* not available (all ones) */
#define HD_NODE_SIG_TN 1        /* Tn of test `test`, >= 0 */
#define HD_NODE_SIG_ALARM 2     /* alarm bit of test `test`, 0/1 */
#define HD_NODE_SIG_VALID 3     /* valid bit of test `test`, 0/1 */
#define HD_NODE_SIG_SIZE 4      /* size of fault bit `test` (hd_output.size); NA while none */

/* One verdict message: its place in the matrix and what each of its signals carries. */
typedef struct {
    int32_t msg;                        /* index in mx->msg (counter and checksum from there) */
    uint32_t id;                        /* 29-bit id; its source address byte is replaced by sa */
    uint8_t role[HD_NODE_MAX_OUT_SIG];  /* HD_NODE_SIG_x of signal mx->sig[sig0 + i] */
    uint8_t test[HD_NODE_MAX_OUT_SIG];  /* its test, 0 .. HD_MAX_TESTS - 1 (a size: its fault, 0 .. HD_N_FAULTS - 1) */
} hd_node_out_msg;

/* Configuration, const, may live in flash; hybridiag.can.node builds it from a DBC. */
typedef struct {
    hd_smp_config smp;                  /* the sampler's (max_gap <= (HD_NODE_SMP_CAP - 3) Ts) */
    int8_t slot_of_input[HD_N_INPUTS];  /* sampler slot of hd_input field i (HD_IN_x), -1: not on the bus */
    int32_t n_out;                      /* verdict messages, 1 .. HD_NODE_MAX_OUT */
    hd_node_out_msg out[HD_NODE_MAX_OUT];
    uint8_t sa;                         /* the node's source address */
    double delay;                       /* s, closing frame -> first verdict frame, >= 0 */
    double stagger;                     /* s between the frames of one sample, >= 0 */
    double dm1_period;                  /* s, DM1 repetition (J1939-73: 1 s), > 0 */
    double bam_gap;                     /* s between BAM packets (J1939-21: 0.05 .. 0.2), > 0 */
    double deadline;                    /* s, a verdict later than this is counted late; <= 0: never */
    uint32_t spn[HD_N_FAULTS];          /* DTC of fault bit i: SPN (19 bits) */
    uint8_t fmi[HD_N_FAULTS];           /* and FMI (5 bits) */
} hd_node_config;

/* Counts since hd_node_init; read-only for the caller. */
typedef struct {
    int64_t samples;        /* samples stepped and published */
    int64_t overruns;       /* samples not computed: the queue was full */
    int64_t gap_steps;      /* invalid steps put in after an overrun or a sampler restart */
    int64_t late_verdicts;  /* computed later than cfg.deadline after their closing frame */
    int64_t frames_tx;      /* frames put out, all kinds */
    int64_t verdict_frames[HD_NODE_MAX_OUT];
    int64_t dm1_sent;       /* DM1 transmissions (single frame or BAM) */
    int64_t dm11_received;
    int32_t queue_max;      /* most events waiting at once */
} hd_node_stats;

/* One event of the queue; read-only for the caller. */
typedef struct {
    int32_t kind;           /* 0 sample, 1 DM11 */
    bool after_gap;         /* step once with every input unavailable first */
    double t;               /* sample time t_k (DM11: its frame time) */
    double t_close;         /* the frame that closed the sample */
    uint32_t stale;         /* the sampler's stale bits */
    hd_input in;
} hd_node_event;

/* DM1 publisher with its BAM sender; read-only for the caller. */
typedef struct {
    bool have_last;         /* a DM1 set has been seen */
    uint32_t last;          /* the confirmed set last seen */
    bool pending;
    uint32_t pending_set;
    bool have_sent;
    double last_t;          /* s, last DM1 transmission */
    uint8_t occ[HD_N_FAULTS]; /* occurrence counts, saturating at 127 */
    uint8_t bam[HD_NODE_DM1_MAX + 7];
    int32_t bam_packets;    /* packets of the running BAM, 0 when idle */
    int32_t bam_next;       /* next packet, 0-based */
    double bam_t;           /* s, when the next packet is due */
} hd_node_dm1;

/* Output of one stepped sample, for callers that keep the verdicts (a table, a log). */
typedef struct {
    double t;               /* s, sample time t_k */
    double t_close;         /* s, the frame that closed it */
    uint32_t stale;         /* bit per input message: its last frame was too old */
    hd_output out;
} hd_node_verdict;

/* The node. Caller-owned; read-only for the caller. */
typedef struct {
    const hd_node_config *cfg;  /* not owned, must outlive the node */
    const hd_can_matrix *mx;    /* not owned */
    hd_state diag;
    hd_smp_state smp;
    hd_node_dm1 dm1;
    hd_node_event q[HD_NODE_QUEUE];
    int32_t q_head;             /* oldest event */
    int32_t q_len;
    bool gap;                   /* the next queued sample follows a gap */
    int64_t restarts_seen;      /* sampler restarts already marked as gaps */
    uint32_t counter;           /* verdict message counter, 4 bits used */
    hd_node_stats stats;
    /* the sampler's output for one frame */
    int64_t s_k[HD_NODE_SMP_CAP];
    double s_t[HD_NODE_SMP_CAP];
    double s_tc[HD_NODE_SMP_CAP];
    double s_value[HD_NODE_SMP_CAP * HD_SMP_MAX_SLOT];
    uint32_t s_valid[HD_NODE_SMP_CAP];
    uint32_t s_stale[HD_NODE_SMP_CAP];
    uint32_t s_window[HD_NODE_SMP_CAP];
} hd_node;

/* sizeof(hd_node), bytes. Cannot fail. */
int32_t hd_node_size(void);

/* Initialise nd: the sampler on matrix mx, the diagnosis of `system` with calibration
 * cal (both kept by pointer, like cfg). Returns HD_OK, HD_ERR_ARG (NULL, a matrix or a
 * configuration outside its rules, a verdict message that is not in mx) or HD_ERR_CALIB. */
int32_t hd_node_init(hd_node *nd, const hd_node_config *cfg, const hd_can_matrix *mx,
                     const hd_calib *cal, int32_t system);

/* Receive task: frames f[0 .. n-1] in bus order. Returns n, or HD_ERR_ARG (NULL, n < 0).
 * Never waits: what the queue cannot take is counted (stats.overruns). */
int32_t hd_node_rx(hd_node *nd, const hd_can_frame *f, int32_t n);

/* End of stream: queue the open window's sample if it holds a frame (hd_smp_flush).
 * Returns the samples queued (0 or 1), or HD_ERR_ARG. */
int32_t hd_node_flush(hd_node *nd);

/* The 12.5 ms task: step the queued events in order and pack their frames into
 * tx[0 .. cap-1] (*n_tx of them; order: BAM packets due, verdicts, DM1; stamped on bus
 * time). With v != NULL, the output of each stepped sample goes to v[0 .. v_cap-1].
 * Stops early, leaving events queued, when tx has less than HD_NODE_TX_MAX free entries
 * or v is full. now: s on the frames' clock (a NaN never counts late). Returns the
 * samples stepped (>= 0), or HD_ERR_ARG. */
int32_t hd_node_task(hd_node *nd, double now, hd_can_frame *tx, int32_t cap, int32_t *n_tx,
                     hd_node_verdict *v, int32_t v_cap);

/* Both tasks in one call, for a log or a batch read from a bus socket: each frame of
 * f[0 .. n-1] goes through hd_node_rx and the events it queued through hd_node_task, so
 * the queue never overflows. Stops before a frame when tx has less than
 * HD_NODE_TX_MAX * HD_NODE_SMP_CAP free entries or v (if not NULL) less than
 * HD_NODE_SMP_CAP. Returns the frames consumed (call again with the rest and emptied
 * buffers), or HD_ERR_ARG; *n_tx frames and *n_v verdicts were written. */
int32_t hd_node_run(hd_node *nd, const hd_can_frame *f, int32_t n, double now,
                    hd_can_frame *tx, int32_t cap, int32_t *n_tx,
                    hd_node_verdict *v, int32_t v_cap, int32_t *n_v);

/* Events waiting for hd_node_task. Cannot fail. */
int32_t hd_node_pending(const hd_node *nd);

#endif
