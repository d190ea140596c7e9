/* Guards: NaN, +-Inf, zero and absurd inputs keep every output finite, T >= 0, the
 * state finite, and make the tests that need the input invalid. */
#include "hd_runtime.h"
#include "hd_registry.h"
#include "hd_calib_default.h"
#include "hd_check.h"
#include "scenario.h"
#include <string.h>

static hd_real *field(hd_input *in, int i)
{
    return hd_input_field(in, (int32_t)i); /* the generated input order (hd_registry.h) */
}

static int finite_output(const hd_output *o)
{
    int i;
    for (i = 0; i < HD_MAX_TESTS; i++) {
        if (!isfinite(o->r[i]) || !isfinite(o->T[i]) || !isfinite(o->Tn[i]) || o->T[i] < 0 || o->Tn[i] < 0) {
            return 0;
        }
    }
    return o->diag_status >= HD_DIAG_NONE && o->diag_status <= HD_DIAG_UNEXPLAINED;
}

static int sane_state(const hd_state *st)
{
    int i;
    if (!isfinite(st->Uf_ctrl.y) || !isfinite(st->Uf_sens.y) || !isfinite(st->w_gb_lp.y)) {
        return 0;
    }
    for (i = 0; i < HD_MAX_TESTS; i++) {
        const hd_test_state *t = &st->test[i];
        if (!isfinite(t->vt[0].gamma) || !isfinite(t->vt[1].gamma) || !isfinite(t->vt[0].rf) ||
            !isfinite(t->vt[1].rf) || !isfinite(t->soc) || !isfinite(t->m_f) ||
            !isfinite(t->w_lp.y) || !isfinite(t->cusum.T) || t->cusum.T < 0 || t->cusum.holdoff < 0 ||
            t->soc < 0 || t->soc > 1) {
            return 0;
        }
    }
    return 1;
}

int main(void)
{
    const hd_real bad[] = {(hd_real)NAN, (hd_real)INFINITY, -(hd_real)INFINITY, (hd_real)0, (hd_real)3e38,
                           (hd_real)-3e38, (hd_real)1e6, (hd_real)-1e6, (hd_real)1e-30, (hd_real)13.5};
    const int n_bad = (int)(sizeof bad / sizeof bad[0]);
    int32_t sys, k, i;
    hd_state st, ref;
    hd_input in, clean;
    hd_output out, out_ref;
    unsigned int seed, rnd = 99u;
    for (sys = 1; sys <= HD_N_SYSTEMS; sys++) {
        CHECK(hd_init(&st, &hd_calib_default, sys) == HD_OK);
        CHECK(hd_init(&ref, &hd_calib_default, sys) == HD_OK);
        seed = 7u;
        for (k = 0; k < 80 * 600; k++) {
            scenario(k, &seed, &clean);
            in = clean;
            /* from 60 s on: every 7th sample, one to three inputs get a bad value */
            if (k > 80 * 60 && k % 7 == 0) {
                int m;
                for (m = 0; m < 1 + k % 3; m++) {
                    rnd = rnd * 1103515245u + 12345u;
                    *field(&in, (int)((rnd >> 8) % HD_N_INPUTS)) = bad[(rnd >> 4) % (unsigned int)n_bad];
                }
            }
            /* and some samples with every input bad at once, or every valid bit cleared */
            if (k > 80 * 300 && k % 997 == 0) {
                for (i = 0; i < HD_N_INPUTS; i++) {
                    *field(&in, i) = bad[(k / 997 + i) % n_bad];
                }
            }
            if (k > 80 * 400 && k % 1009 == 0) {
                in.valid = 0u;
            }
            hd_step(&st, &in, &out);
            hd_step(&ref, &clean, &out_ref);
            CHECK(finite_output(&out));
            CHECK(finite_output(&out_ref));
            CHECK(sane_state(&st));
            CHECK((out.valid & ~((1u << HD_MAX_TESTS) - 1u)) == 0u);
            if (k < 80 * 60) { /* before the bad values: bit-identical to the reference */
                CHECK(memcmp(&out, &out_ref, sizeof out) == 0);
            }
            if (hd_failures > 20) {
                DONE("test_guards");
            }
        }
    }

    /* a NaN in an input a test needs makes that test invalid (DS1 T1 needs U_em_sens) */
    CHECK(hd_init(&st, &hd_calib_default, HD_SYS_DS1) == HD_OK);
    seed = 1u;
    scenario(0, &seed, &in);
    hd_step(&st, &in, &out);
    CHECK(out.valid & 1u);
    in.U_em_sens = (hd_real)NAN;
    hd_step(&st, &in, &out);
    CHECK(!(out.valid & 1u) && out.r[0] == 0);
    in.U_em_sens = (hd_real)200;
    in.valid &= ~(1u << HD_IN_U_EM_SENS); /* a cleared valid bit too */
    hd_step(&st, &in, &out);
    CHECK(!(out.valid & 1u));
    /* a gear that is no integer, or out of range, is unavailable: DS1 T2/T3 invalid */
    in.valid = HD_IN_ALL_VALID;
    in.gear = (hd_real)6.5;
    hd_step(&st, &in, &out);
    CHECK(!(out.valid & 0x6u));
    in.gear = (hd_real)13;
    hd_step(&st, &in, &out);
    CHECK(!(out.valid & 0x6u));
    /* soc_ctrl outside 0..1 is implausible: DS1 T3 and T4 invalid */
    in.gear = (hd_real)8;
    in.soc_ctrl = (hd_real)1.5;
    hd_step(&st, &in, &out);
    CHECK(!(out.valid & 0xCu));
    DONE("test_guards");
}
