/* Diagnosis system 2, 4.6.2 and Appendix B.1: the residual generators of the tests of
 * Table 4.6. The test table is generated from hybridiag/data/systems/ds2.toml
 * (tools/gen_systems.py, hd_registry.c). */
#include "hd_registry.h"
#include "hd_gen.h"

/* Test 1: r = U_em - U_em,sens with U_em = U_em,ctrl (4.6.2; the sign of the text). */
bool hd_ds2_t1(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    (void)cal;
    (void)ts;
    (void)first;
    *r = c->x[HD_IN_U_EM_CTRL] - c->x[HD_IN_U_EM_SENS];
    return true;
}

/* Test 2: r = I_b,sens - I_b, I_b = I_em U~_em / (n U_oc - n R_b I_b) with the I_b of the
 * denominator = I_b,sens as the thesis lists it, U~_em = I_em R_em + w_em k_i,
 * I_em = I_em,sens, SoC' = -I_b,sens/Q_b from soc_ctrl (4.6.2). */
bool hd_ds2_t2(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    const hd_real I_b_s = c->x[HD_IN_I_B_SENS];
    const hd_real soc = hd_gen_soc(c, ts, first);
    const hd_real U_b = hd_truck_U_b(cal, soc, I_b_s); /* (2.8) */
    hd_real I_b;
    /* U~_em = I_em R_em + w_em k_i (2.25): c->U_em_I */
    if (!hd_div(c->x[HD_IN_I_EM_SENS] * c->U_em_I, U_b, HD_EPS, &I_b)) {
        return false;
    }
    *r = I_b_s - I_b;
    hd_gen_soc_advance(cal, ts, I_b_s);
    return true;
}

/* Test 3: (4.6) filtered by (4.7): T_e from ice_ctrl at w_e = w_e,sens, T_gb,l at w_e,
 * T_em = (U~_em k_a - w_em k_a k_i)/R_em with U~_em from U_em,ctrl, w_gb = w_gb,sens,
 * m_f,r from m_f_r integrated with mdot_f(ice_ctrl, w_e) (4.6.2). */
bool hd_ds2_t3(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    if (!c->Uf_ctrl_ok || !c->w_lp_ok) {
        return false;
    }
    *r = hd_gen_dyn_test(cal, c, ts, first, c->x[HD_IN_W_GB_SENS], c->x[HD_IN_W_E_SENS], c->T_em_ctrl,
                         c->w_gb_lp);
    return true;
}

/* Test 4: (4.6)-(4.7) with B.1: T_em = I_em k_a, I_em = I_b U_b / U~_em (4.9) with
 * U~_em from U_em,sens (invalid while |U~_em| < U_em_min), I_b = I_b,sens,
 * U_b = n U_oc(SoC) - n R_b I_b, SoC from soc_ctrl, w_e = w_e,sens. */
bool hd_ds2_t4(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    hd_real I_em;
    const hd_real w_e = c->x[HD_IN_W_E_SENS];
    const hd_real w_gb = c->x[HD_IN_W_GB_SENS];
    const hd_real I_b = c->x[HD_IN_I_B_SENS];
    hd_real soc, U_b;
    if (!c->Uf_sens_ok || !c->w_lp_ok || !(hd_fabs(c->Uf_sens) >= cal->U_em_min)) {
        return false;
    }
    soc = hd_gen_soc(c, ts, first);
    U_b = hd_truck_U_b(cal, soc, I_b); /* (2.8) */
    if (!hd_div(I_b * U_b, c->Uf_sens, cal->U_em_min, &I_em)) { /* (4.9) */
        return false;
    }
    *r = hd_gen_dyn_test(cal, c, ts, first, w_gb, w_e, I_em * cal->k_a, c->w_gb_lp);
    hd_gen_soc_advance(cal, ts, I_b);
    return true;
}

/* Fault size regressors (hd_system.h, docs/sizes.md). */

/* f_em_R from Test 2: the plant's U~_em = I_em (1 + f) R_em + w_em k_i (4.3b), so
 * I_b,sens = I_em U~_em/U_b + I_em^2 R_em f/U_b: r = (I_em^2 R_em/U_b) f, with
 * I_em U~_em/U_b = I_b,sens - r (the model part of the residual). */
bool hd_ds2_s_em_R(const hd_calib *cal, const hd_ctx *c, const hd_test_state *ts, hd_real *r, hd_real *s)
{
    (void)ts;
    const hd_real I_em = c->x[HD_IN_I_EM_SENS];
    if (!(hd_fabs(c->U_em_I) >= cal->U_em_min)) {
        return false;
    }
    *s = I_em * cal->R_em * (c->x[HD_IN_I_B_SENS] - *r) / c->U_em_I;
    return true;
}

/* f_pe from Test 1: U_em = (1 + f) U_em,ctrl (4.3c), so r = -U_em,ctrl f. */
bool hd_ds2_s_pe(const hd_calib *cal, const hd_ctx *c, const hd_test_state *ts, hd_real *r, hd_real *s)
{
    (void)ts;
    (void)cal;
    (void)r;
    *s = -c->x[HD_IN_U_EM_CTRL];
    return true;
}

/* f_b_sc from Test 2: U_b,true = (1 + f) U_b (4.3d), so I_b,sens = I_b/(1 + f) with the
 * model's I_b = I_b,sens - r: r = I_b (1/(1 + f) - 1). */
bool hd_ds2_s_b_sc(const hd_calib *cal, const hd_ctx *c, const hd_test_state *ts, hd_real *r, hd_real *s)
{
    (void)ts;
    (void)cal;
    *s = c->x[HD_IN_I_B_SENS] - *r;
    return true;
}
