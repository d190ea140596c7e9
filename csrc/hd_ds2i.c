/* Integral-causality diagnosis system (ICDS), 5.3-5.4: Diagnosis system 2 with Tests 3
 * and 4 rebuilt on the consistency relation (5.11) w_gb = w_gb,sens, w_w integrated from
 * (5.10) and re-initialised by (5.14) (hd_gen_icds_test). Tests 1 and 2 fulfil the ICDS
 * constraints as they are (5.4.1) and are DS2's. The test table is generated from
 * hybridiag/data/systems/ds2i.toml (tools/gen_systems.py, hd_registry.c); the structural
 * analysis that picks (5.11) is hybridiag/structure (docs/structure.md). */
#include "hd_registry.h"
#include "hd_gen.h"

/* Test 1 = DS2 Test 1: r = U_em - U_em,sens, U_em = U_em,ctrl. */
bool hd_ds2i_t1(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    return hd_ds2_t1(cal, c, ts, first, r);
}

/* Test 2 = DS2 Test 2: r = I_b,sens - I_em U~_em/(n U_oc - n R_b I_b,sens). */
bool hd_ds2i_t2(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    return hd_ds2_t2(cal, c, ts, first, r);
}

/* Test 3, ICDS: the MSO of DS2 Test 3 with (5.11) as residual equation. T_em =
 * (U~_em k_a - w_em k_a k_i)/R_em with U~_em from U_em,ctrl and w_em = u_em u_gb w_gb at
 * the integrated w_gb; T_e and T_gb,l at w_e = w_e,sens; r = w_gb,sens - w_gb, rad/s. */
bool hd_ds2i_t3(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    if (!c->Uf_ctrl_ok || !c->w_lp_ok) {
        return false;
    }
    *r = hd_gen_icds_test(cal, c, ts, first, c->x[HD_IN_W_GB_SENS], c->x[HD_IN_W_E_SENS],
                          c->Uf_ctrl * cal->k_a / cal->R_em,
                          -cal->u_em * c->u_gb * cal->k_a * cal->k_i / cal->R_em, c->w_gb_lp);
    return true;
}

/* Test 4, ICDS: the MSO of DS2 Test 4 (B.1) with (5.11) as residual equation. T_em =
 * k_a I_b U_b/U~_em (4.9) with U~_em from U_em,sens (invalid while |U~_em| < U_em_min),
 * I_b = I_b,sens, U_b = n U_oc(SoC) - n R_b I_b, SoC from soc_ctrl; w_e = w_e,sens;
 * r = w_gb,sens - w_gb, rad/s. */
bool hd_ds2i_t4(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    hd_real I_em, soc, U_b;
    const hd_real I_b = c->x[HD_IN_I_B_SENS];
    if (!c->Uf_sens_ok || !c->w_lp_ok || !(hd_fabs(c->Uf_sens) >= cal->U_em_min)) {
        return false;
    }
    soc = hd_gen_soc(c, ts, first);
    U_b = cal->n_cells * hd_truck_U_oc(cal, soc) - cal->n_cells * cal->R_b * I_b;
    if (!hd_div(I_b * U_b, c->Uf_sens, cal->U_em_min, &I_em)) { /* (4.9) */
        return false;
    }
    *r = hd_gen_icds_test(cal, c, ts, first, c->x[HD_IN_W_GB_SENS], c->x[HD_IN_W_E_SENS],
                          I_em * cal->k_a, (hd_real)0, c->w_gb_lp);
    hd_gen_soc_advance(cal, ts, I_b);
    return true;
}

/* Fault size regressors: Tests 1 and 2 are DS2's, and so are their regressors; the
 * declaration's [sizes] names DS2's (hd_ds2_s_<fault>), so none is defined here. */
