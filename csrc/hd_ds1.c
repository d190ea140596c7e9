/* Diagnosis system 1, 4.6.1: the residual generators of the tests of Table 4.4. The
 * test table (needs, flags, signature) is generated from hybridiag/data/systems/ds1.toml
 * (tools/gen_systems.py, hd_registry.c). */
#include "hd_registry.h"
#include "hd_gen.h"

/* Test 1: r = U_em,sens - U_em with U_em = U_em,ctrl (4.6.1). */
bool hd_ds1_t1(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    (void)cal;
    (void)ts;
    (void)first;
    *r = c->x[HD_IN_U_EM_SENS] - c->x[HD_IN_U_EM_CTRL];
    return true;
}

/* Test 2: r = T_em,sens - T_em, T_em = (U~_em k_a - w_em k_a k_i)/R_em (2.25)-(2.26),
 * U~_em = U_em,ctrl through tau_em, w_em = u_em u_gb w_gb,sens (4.6.1). */
bool hd_ds1_t2(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    (void)cal;
    (void)ts;
    (void)first;
    if (!c->Uf_ctrl_ok) {
        return false;
    }
    *r = c->x[HD_IN_T_EM_SENS] - c->T_em_ctrl; /* T_em of (2.25)-(2.26), hd_truck_T_em */
    return true;
}

/* Test 3: r = I_b - I_b,sens with U~_em = I_em R_em + w_em k_i, I_em = I_em,sens and
 * I_b U_b = I_em U~_em, U_b = n U_oc(SoC) - n R_b I_b solved for I_b (the plant's root);
 * SoC' = -I_b/Q_b from soc_ctrl (4.6.1). */
bool hd_ds1_t3(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    const hd_real soc = hd_gen_soc(c, ts, first);
    hd_real I_b;
    /* P = I_em U~_em with U~_em = I_em R_em + w_em k_i (2.25), c->U_em_I */
    if (!hd_truck_I_b_from_power(cal, hd_truck_U_oc(cal, soc), c->x[HD_IN_I_EM_SENS] * c->U_em_I, &I_b)) {
        return false;
    }
    *r = I_b - c->x[HD_IN_I_B_SENS];
    hd_gen_soc_advance(cal, ts, I_b);
    return true;
}

/* Test 4: r = T_em U~_em - I_b U_b k_a with T_em = T_em,sens, U~_em = U_em,sens through
 * tau_em, I_b = I_b,sens, U_b = n U_oc(SoC) - n R_b I_b, SoC from soc_ctrl (4.6.1). */
bool hd_ds1_t4(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    const hd_real I_b = c->x[HD_IN_I_B_SENS];
    const hd_real soc = hd_gen_soc(c, ts, first);
    const hd_real U_b = hd_truck_U_b(cal, soc, I_b); /* (2.8) */
    if (!c->Uf_sens_ok) {
        return false;
    }
    *r = c->x[HD_IN_T_EM_SENS] * c->Uf_sens - I_b * U_b * cal->k_a;
    hd_gen_soc_advance(cal, ts, I_b);
    return true;
}

/* Fault size regressors (hd_system.h, docs/sizes.md): r = s f, or r = s (1/(1 + f) - 1),
 * for a fault of size f in the plant (4.3) and the model of the test. */

/* f_em_ka from Test 2: T_em = (1 + f) k_a I_em (4.3a), so r = T_em f. */
bool hd_ds1_s_em_ka(const hd_calib *cal, const hd_ctx *c, const hd_test_state *ts, hd_real *r, hd_real *s)
{
    (void)ts;
    (void)cal;
    (void)r;
    *s = c->T_em_ctrl;
    return c->Uf_ctrl_ok;
}

/* f_em_R from Test 2: I_em = (U~_em - k_i w_em)/((1 + f) R_em) (4.3b), so
 * r = T_em (1/(1 + f) - 1). */
bool hd_ds1_s_em_R(const hd_calib *cal, const hd_ctx *c, const hd_test_state *ts, hd_real *r, hd_real *s)
{
    return hd_ds1_s_em_ka(cal, c, ts, r, s);
}

/* f_pe from Test 1: U_em = (1 + f) U_em,ctrl (4.3c), so r = U_em,ctrl f. */
bool hd_ds1_s_pe(const hd_calib *cal, const hd_ctx *c, const hd_test_state *ts, hd_real *r, hd_real *s)
{
    (void)ts;
    (void)cal;
    (void)r;
    *s = c->x[HD_IN_U_EM_CTRL];
    return true;
}

/* f_b_sc from Test 4: U_b = (1 + f) n (U_oc - R_b I_b) (4.3d), and T_em U~_em = k_a I_b
 * U_b,true, so r = k_a I_b U_b f, where k_a I_b U_b = T_em,sens U~_em - r (the model
 * part of the residual). */
bool hd_ds1_s_b_sc(const hd_calib *cal, const hd_ctx *c, const hd_test_state *ts, hd_real *r, hd_real *s)
{
    (void)ts;
    (void)cal;
    *s = c->x[HD_IN_T_EM_SENS] * c->Uf_sens - *r;
    return c->Uf_sens_ok;
}
