/* budget_main.c - the smallest program that keeps every part of the core an ECU links:
 * each entry point called once, so that --gc-sections keeps exactly the code and the
 * constants an integration needs and the map file can be read as a flash budget.
 * Built twice: the diagnosis systems alone, and with -DBUDGET_NODE the CAN path too
 * (sampler and the default CAN table). Never run; port/pil/pil.py reads its map.
 */
#include "hd_runtime.h"
#include "hd_calib_default.h"
#ifdef BUDGET_NODE
#include "hd_sampler.h"
#include "hd_can_default.h"
#endif

static hd_state st[HD_N_SYSTEMS];
static hd_input in;
static hd_output out;
#ifdef BUDGET_NODE
static hd_smp_state smp;
static hd_smp_config cfg;
static hd_can_frame frame;
static hd_smp_out samples;
#endif

int main(void);
int main(void)
{
    int32_t s;
    int32_t rc = 0;
    for (s = 0; s < HD_N_SYSTEMS; s++) {
        rc += hd_init(&st[s], &hd_calib_default, s + 1);
        hd_step(&st[s], &in, &out);
        hd_reset(&st[s]);
        hd_clear_dtc(&st[s]);
    }
#ifdef BUDGET_NODE
    rc += hd_smp_init(&smp, &cfg, &hd_can_default);
    rc += hd_smp_feed(&smp, &cfg, &hd_can_default, &frame, 1, &samples);
    rc += hd_smp_flush(&smp, &cfg, &samples);
#endif
    return (int)rc + (int)out.dtc;
}

/* no C library start-up: the budget image is linked with -nostartfiles and never run */
void _start(void);
void _start(void) { (void)main(); }
