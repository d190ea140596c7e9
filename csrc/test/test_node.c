/* Pure-C tests of hd_node on the generated default matrix and calibration: the real-time
 * path an ECU team lifts (frames in, verdict and DM1 frames out, overruns counted). */
#include "hd_test_frames.h"
#include <string.h>
#include "hd_check.h"
#include "hd_can_default.h"
#include "hd_calib_default.h"
#include "hd_node.h"

static hd_node nd;
static hd_can_frame tx[4096];
static hd_node_verdict vs[256];

/* one frame of message i at t, every signal at raw value r (plausible mid-range values) */
static hd_can_frame frame_of(int32_t i, double t, uint64_t r, uint32_t cnt)
{
    return frame_with(i, t, r, cnt, 1);
}

static int32_t find_msg(uint32_t pgn)
{
    int32_t i;
    for (i = 0; i < hd_can_default.n_msg; ++i) {
        if (hd_can_default.msg[i].pgn == pgn) return i;
    }
    return -1;
}

/* DS1's verdict messages: HD_DS1_A (tests 1-3) and HD_DS1_B (test 4), signals in the
 * order Tn, alarm, valid per test */
static void ds1_config(hd_node_config *cfg)
{
    int32_t i, j;
    memset(cfg, 0, sizeof *cfg);
    cfg->smp.Ts = 0.0125;
    cfg->smp.timeout = 5 * 0.0125;
    cfg->smp.max_gap = 0.5;
    cfg->smp.close_early = 1;
    cfg->smp.n_in = HD_CAN_DEFAULT_N_IN;
    cfg->smp.n_slot = HD_CAN_DEFAULT_N_SLOT;
    cfg->smp.grace = 0.0125 / 4;
    for (i = 0; i < HD_N_INPUTS; ++i) cfg->slot_of_input[i] = (int8_t)i;
    cfg->n_out = 2;
    for (j = 0; j < 2; ++j) {
        int32_t m = find_msg(0xFF40u + (uint32_t)j);
        cfg->out[j].msg = m;
        cfg->out[j].id = (6u << 26) | (hd_can_default.msg[m].pgn << 8) | 0x8Cu;
        for (i = 0; i < (int32_t)hd_can_default.msg[m].nsig; ++i) {
            cfg->out[j].role[i] = (uint8_t)(HD_NODE_SIG_TN + i % 3);
            cfg->out[j].test[i] = (uint8_t)(3 * j + i / 3);
        }
    }
    cfg->sa = 0x8Cu;
    cfg->delay = 0.2e-3;
    cfg->stagger = 0.3e-3;
    cfg->dm1_period = 1.0;
    cfg->bam_gap = 0.05;
    cfg->deadline = 0.0125;
    for (i = 0; i < HD_N_FAULTS; ++i) {
        cfg->spn[i] = 520192u + (uint32_t)i;
        cfg->fmi[i] = 31u;
    }
}

static int32_t burst(hd_can_frame *f, double t0, uint32_t cnt)
{
    int32_t i, n = 0;
    for (i = 0; i < hd_can_default.n_msg; ++i) {
        if (hd_can_default.msg[i].input >= 0) {
            f[n] = frame_of(i, t0 + 3e-4 * n, 1000u, cnt);
            n += 1;
        }
    }
    return n;
}

int main(void)
{
    hd_node_config cfg, bad;
    hd_can_frame f[HD_CAN_DEFAULT_N_IN];
    int32_t k, n, ntx = 0, got, msg, cnt, dm1 = 0, a_frames = 0;
    uint64_t u;

    ds1_config(&cfg);
    CHECK(hd_node_size() == (int32_t)sizeof(hd_node));
    CHECK(hd_node_init(&nd, &cfg, &hd_can_default, &hd_calib_default, HD_SYS_DS1) == HD_OK);
    CHECK(hd_node_init(NULL, &cfg, &hd_can_default, &hd_calib_default, HD_SYS_DS1) == HD_ERR_ARG);
    bad = cfg;
    bad.smp.max_gap = 60.0; /* more samples per frame than the node holds */
    CHECK(hd_node_init(&nd, &bad, &hd_can_default, &hd_calib_default, HD_SYS_DS1) == HD_ERR_ARG);
    bad = cfg;
    bad.out[0].msg = find_msg(0xFF10u); /* an input message cannot be a verdict */
    CHECK(hd_node_init(&nd, &bad, &hd_can_default, &hd_calib_default, HD_SYS_DS1) == HD_ERR_ARG);
    CHECK(hd_node_init(&nd, &cfg, &hd_can_default, &hd_calib_default, HD_SYS_DS1) == HD_OK);

    /* 100 bursts, each task run right after its frames: one verdict set per sample */
    for (k = 0; k < 100; ++k) {
        int32_t m = 0, i;
        n = burst(f, 0.00625 + 0.0125 * k, (uint32_t)k);
        CHECK(hd_node_rx(&nd, f, n) == n);
        got = hd_node_task(&nd, f[n - 1].t, tx, 4096, &m, vs, 256);
        CHECK(got == 1);
        for (i = 0; i < m; ++i) {
            int32_t st = hd_can_classify(&hd_can_default, &tx[i], &msg, &u, &cnt);
            CHECK(st == HD_CAN_OK); /* DLC and checksum as a receiver checks them */
            if (hd_can_default.msg[msg].pgn == 0xFF40u) {
                CHECK(cnt == (k & 15));
                CHECK(tx[i].t == f[n - 1].t + 0.2e-3);
                a_frames += 1;
            }
            if (hd_can_default.msg[msg].pgn == 65226u) dm1 += 1;
        }
        ntx += m;
    }
    CHECK(nd.stats.samples == 100 && a_frames == 100);
    CHECK(dm1 == 2);                        /* at the start and one second later */
    CHECK(nd.stats.overruns == 0 && nd.stats.late_verdicts == 0);

    /* the receive task runs 1 s ahead of the 12.5 ms task: the queue overflows */
    for (k = 100; k < 180; ++k) {
        n = burst(f, 0.00625 + 0.0125 * k, (uint32_t)k);
        CHECK(hd_node_rx(&nd, f, n) == n);
    }
    CHECK(hd_node_pending(&nd) == HD_NODE_QUEUE);
    CHECK(nd.stats.overruns == 80 - HD_NODE_QUEUE);
    got = hd_node_task(&nd, 0.00625 + 0.0125 * 180, tx, 4096, &ntx, vs, 256);
    CHECK(got == HD_NODE_QUEUE && hd_node_pending(&nd) == 0);
    CHECK(nd.stats.late_verdicts > 0);       /* computed long after their frames */
    n = burst(f, 0.00625 + 0.0125 * 180, 180u);
    (void)hd_node_rx(&nd, f, n);
    got = hd_node_task(&nd, f[n - 1].t, tx, 4096, &ntx, vs, 256);
    CHECK(got == 1 && nd.stats.gap_steps == 1); /* the gap is stepped as invalid once */

    /* a DM11 Request to everyone clears and answers with an empty DM1 */
    memset(&f[0], 0, sizeof f[0]);
    f[0].t = 2.3;
    f[0].id = (6u << 26) | (0xEAu << 16) | (0xFFu << 8) | 0xF9u;
    f[0].ext = 1;
    f[0].dlc = 3;
    f[0].data[0] = 0xD3;
    f[0].data[1] = 0xFE;
    (void)hd_node_rx(&nd, f, 1);
    got = hd_node_task(&nd, 2.3, tx, 4096, &ntx, NULL, 0);
    CHECK(got == 0 && nd.stats.dm11_received == 1);

    /* two confirmed faults: DM1 by BAM, announce then 2 packets 50 ms apart */
    nd.diag.dtc = 0x3u;
    {
        int32_t cm = 0, dt = 0, i, m = 0;
        for (k = 181; k < 200; ++k) {
            n = burst(f, 0.00625 + 0.0125 * k, (uint32_t)k);
            got = hd_node_run(&nd, f, n, f[n - 1].t, tx, 4096, &m, vs, 256, &ntx);
            CHECK(got == n);
            for (i = 0; i < m; ++i) {
                uint32_t pf = (tx[i].id >> 16) & 0xFFu;
                if (pf == 0xECu) {
                    cm += 1;
                    CHECK(tx[i].data[0] == 32u && tx[i].data[1] == 10u && tx[i].data[3] == 2u);
                }
                if (pf == 0xEBu) {
                    dt += 1;
                    CHECK(tx[i].data[0] == (uint8_t)dt);
                }
            }
        }
        CHECK(cm == 1 && dt == 2);
    }
    DONE("test_node");
}
