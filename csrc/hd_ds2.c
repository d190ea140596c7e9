/* Diagnosis system 2, 4.6.2 and Appendix B.1: the residual generators and the test
 * table (Table 4.6). */
#include "hd_ds2.h"
#include "hd_gen.h"

/* Test 1: r = U_em - U_em,sens with U_em = U_em,ctrl (4.6.2; the sign of the text). */
static bool t1(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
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
static bool t2(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    const hd_real I_b_s = c->x[HD_IN_I_B_SENS];
    const hd_real I_em = c->x[HD_IN_I_EM_SENS];
    const hd_real w_em = cal->u_em * c->u_gb * c->x[HD_IN_W_GB_SENS];
    const hd_real Uf = I_em * cal->R_em + w_em * cal->k_i;
    const hd_real soc = hd_gen_soc(c, ts, first);
    const hd_real U_b = cal->n_cells * hd_truck_U_oc(cal, soc) - cal->n_cells * cal->R_b * I_b_s;
    hd_real I_b;
    if (!hd_div(I_em * Uf, U_b, HD_EPS, &I_b)) {
        return false;
    }
    *r = I_b_s - I_b;
    hd_gen_soc_advance(cal, ts, I_b_s);
    return true;
}

/* Test 3: (4.6) filtered by (4.7): T_e from ice_ctrl at w_e = w_e,sens, T_gb,l at w_e,
 * T_em = (U~_em k_a - w_em k_a k_i)/R_em with U~_em from U_em,ctrl, w_gb = w_gb,sens,
 * m_f,r from m_f_r integrated with mdot_f(ice_ctrl, w_e) (4.6.2). */
static bool t3(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    const hd_real w_e = c->x[HD_IN_W_E_SENS];
    const hd_real w_gb = c->x[HD_IN_W_GB_SENS];
    const hd_real w_em = cal->u_em * c->u_gb * w_gb;
    if (!c->Uf_ctrl_ok || !c->w_lp_ok) {
        return false;
    }
    *r = hd_gen_dyn_test(cal, c, ts, first, w_gb, w_e,
                         (c->Uf_ctrl * cal->k_a - w_em * cal->k_a * cal->k_i) / cal->R_em, c->w_gb_lp);
    return true;
}

/* Test 4: (4.6)-(4.7) with B.1: T_em = I_em k_a, I_em = I_b U_b / U~_em (4.9) with
 * U~_em from U_em,sens (invalid while |U~_em| < U_em_min), I_b = I_b,sens,
 * U_b = n U_oc(SoC) - n R_b I_b, SoC from soc_ctrl, w_e = w_e,sens. */
static bool t4(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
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
    U_b = cal->n_cells * hd_truck_U_oc(cal, soc) - cal->n_cells * cal->R_b * I_b;
    if (!hd_div(I_b * U_b, c->Uf_sens, cal->U_em_min, &I_em)) { /* (4.9) */
        return false;
    }
    *r = hd_gen_dyn_test(cal, c, ts, first, w_gb, w_e, I_em * cal->k_a, c->w_gb_lp);
    hd_gen_soc_advance(cal, ts, I_b);
    return true;
}

#define B HD_BIT
#define DYN_IN (B(HD_IN_W_E_SENS) | B(HD_IN_W_GB_SENS) | B(HD_IN_ICE_CTRL) | B(HD_IN_T_B_CTRL) | \
                B(HD_IN_ALPHA) | B(HD_IN_M_F_R) | B(HD_IN_GEAR) | B(HD_IN_CLUTCH_PED))
static const hd_test_def ds2_tests[HD_DS2_N_TESTS] = {
    {t1, NULL, B(HD_IN_U_EM_SENS) | B(HD_IN_U_EM_CTRL), 0u, B(HD_F_PE) | B(HD_F_EM_U_SENS)},
    {t2, NULL, B(HD_IN_I_B_SENS) | B(HD_IN_I_EM_SENS) | B(HD_IN_W_GB_SENS) | B(HD_IN_GEAR) | B(HD_IN_SOC_CTRL),
     HD_TF_GEAR, B(HD_F_EM_R) | B(HD_F_B_SC)},
    {t3, NULL, DYN_IN | B(HD_IN_U_EM_CTRL), HD_TF_CLUTCH | HD_TF_DYNAMIC,
     B(HD_F_EM_KA) | B(HD_F_EM_R) | B(HD_F_PE)},
    {t4, NULL, DYN_IN | B(HD_IN_U_EM_SENS) | B(HD_IN_I_B_SENS) | B(HD_IN_SOC_CTRL),
     HD_TF_CLUTCH | HD_TF_DYNAMIC, /* THESIS_MAP: invalid while the clutch is *dis*engaged */
     B(HD_F_EM_KA) | B(HD_F_B_SC) | B(HD_F_EM_U_SENS)},
};
#undef DYN_IN
#undef B

const hd_system hd_ds2_system = {
    HD_DS2_N_TESTS,
    HD_BIT(HD_F_EM_KA) | HD_BIT(HD_F_EM_R) | HD_BIT(HD_F_PE) | HD_BIT(HD_F_B_SC) | HD_BIT(HD_F_EM_U_SENS),
    ds2_tests,
};
