/* Diagnosis system 3, 4.6.3 and Appendix B.2-B.5: the residual generators of the tests
 * of Table 4.8. The test table is generated from hybridiag/data/systems/ds3.toml
 * (tools/gen_systems.py, hd_registry.c). In every test the engine speed is the joint speed,
 * w_e = w_mj = u_gb w_gb (the clutch is engaged whenever the tests are valid). */
#include "hd_registry.h"
#include "hd_gen.h"

/* Test 1: r = U_b,sens,a - U_b,sens,b (4.6.3). */
bool hd_ds3_t1(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    (void)cal;
    (void)ts;
    (void)first;
    *r = c->x[HD_IN_U_B_SENS_A] - c->x[HD_IN_U_B_SENS_B];
    return true;
}

/* Test 2: r = U_b,sens,b - U_b, U_b = n U_oc(SoC) - n R_b I_b, I_b = I_em U~_em/U_b,sens,b,
 * I_em = (U~_em - w_em k_i)/R_em ((2.25) sign), U~_em from U_em,ctrl,
 * SoC' = -I_b/Q_b from soc_ctrl (4.6.3). */
bool hd_ds3_t2(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    const hd_real U_bs = c->x[HD_IN_U_B_SENS_B];
    hd_real I_em, I_b, soc;
    if (!c->Uf_ctrl_ok) {
        return false;
    }
    I_em = (c->Uf_ctrl - c->w_em * cal->k_i) / cal->R_em; /* (2.25) */
    if (!hd_div(I_em * c->Uf_ctrl, U_bs, HD_EPS, &I_b)) {
        return false;
    }
    soc = hd_gen_soc(c, ts, first);
    *r = U_bs - hd_truck_U_b(cal, soc, I_b); /* (2.8) */
    hd_gen_soc_advance(cal, ts, I_b);
    return true;
}

/* Test 3 (B.2): T_em = (U~_em k_a - w_em k_a k_i)/R_em, U~_em from U_em,ctrl. */
bool hd_ds3_t3(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    if (!c->Uf_ctrl_ok || !c->w_lp_ok) {
        return false;
    }
    *r = hd_gen_dyn_test(cal, c, ts, first, c->x[HD_IN_W_GB_SENS], c->w_mj, c->T_em_ctrl, /* w_e = w_mj */
                         c->w_gb_lp);
    return true;
}

/* Test 4 (B.3): U_b = U_b,sens,a, I_b = (U_oc - U_b/n)/R_b, SoC from soc_ctrl; I_em from
 * (B.2)-(B.3), i.e. both roots of (4.11)
 *   I_em = -w_em k_i/(2 R_em) +- sqrt((w_em k_i/(2 R_em))^2 + I_b U_b/R_em),
 * T_em = k_a I_em. Each root's residual is filtered by its own (4.7) state; the one of
 * smaller |r| is the test's residual (4.6.3). A slightly negative discriminant (noise;
 * it is a square, (w_em k_i + 2 R_em I_em)^2, for a consistent model) is taken as 0. */
bool hd_ds3_t4(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    hd_truck_dyn_in d;
    hd_real a, b0, b1, r0, r1, soc, U_oc, I_b, P, h, disc, sq;
    const hd_real w_gb = c->x[HD_IN_W_GB_SENS];
    const hd_real U_b = c->x[HD_IN_U_B_SENS_A];
    if (!c->w_lp_ok) {
        return false;
    }
    soc = hd_gen_soc(c, ts, first);
    U_oc = hd_truck_U_oc(cal, soc);
    I_b = (U_oc - U_b / cal->n_cells) / cal->R_b;
    P = I_b * U_b;
    h = c->w_em * cal->k_i / ((hd_real)2 * cal->R_em);
    disc = hd_fmax(h * h + P / cal->R_em, (hd_real)0); /* (4.11) */
    sq = hd_sqrt(disc);
    hd_gen_dyn_in(cal, c, ts, first, w_gb, c->w_mj, &d); /* w_e = w_mj */
    d.T_em = cal->k_a * (-h + sq);
    hd_truck_ab(cal, &d, &a, &b0);
    d.T_em = cal->k_a * (-h - sq);
    hd_truck_ab(cal, &d, &a, &b1);
    r0 = hd_gen_dyn(cal, &ts->vt[0], first, c->w_gb_lp, a, w_gb, b0);
    r1 = hd_gen_dyn(cal, &ts->vt[1], first, c->w_gb_lp, a, w_gb, b1);
    *r = hd_fabs(r0) <= hd_fabs(r1) ? r0 : r1;
    hd_gen_fuel_advance(cal, c, ts, d.w_in);
    hd_gen_soc_advance(cal, ts, I_b);
    return true;
}

/* Test 5 (B.4): U_b = U_b,sens,b, I_b = (n U_oc - U_b)/(n R_b), SoC from soc_ctrl,
 * I_em = I_b U_b / U~_em with U~_em from U_em,ctrl (invalid while |U~_em| < U_em_min),
 * T_em = k_a I_em. */
bool hd_ds3_t5(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    hd_real soc, I_b, I_em;
    const hd_real w_gb = c->x[HD_IN_W_GB_SENS];
    const hd_real U_b = c->x[HD_IN_U_B_SENS_B];
    if (!c->Uf_ctrl_ok || !c->w_lp_ok || !(hd_fabs(c->Uf_ctrl) >= cal->U_em_min)) {
        return false;
    }
    soc = hd_gen_soc(c, ts, first);
    I_b = (cal->n_cells * hd_truck_U_oc(cal, soc) - U_b) / (cal->n_cells * cal->R_b);
    if (!hd_div(I_b * U_b, c->Uf_ctrl, cal->U_em_min, &I_em)) {
        return false;
    }
    *r = hd_gen_dyn_test(cal, c, ts, first, w_gb, c->w_mj, cal->k_a * I_em, /* w_e = w_mj */
                         c->w_gb_lp);
    hd_gen_soc_advance(cal, ts, I_b);
    return true;
}

/* Test 6 (B.5): the speed comes from the EM instead of the speed sensor:
 * I_b = (n U_oc - U_b)/(n R_b) with U_b = U_b,sens,b, I_em = U_b I_b / U~_em (U~_em from
 * U_em,ctrl, invalid while |U~_em| < U_em_min), w_em = (U~_em - I_em R_em)/k_i,
 * w_gb = w_em/(u_em u_gb), T_em = k_a I_em. */
static bool t6_speed(const hd_calib *cal, const hd_ctx *c, hd_real soc, hd_real *w_gb, hd_real *I_b,
                     hd_real *I_em)
{
    const hd_real U_b = c->x[HD_IN_U_B_SENS_B];
    *I_b = (cal->n_cells * hd_truck_U_oc(cal, soc) - U_b) / (cal->n_cells * cal->R_b);
    *w_gb = (hd_real)0;
    if (!c->Uf_ctrl_ok || c->gear < 1 || !(hd_fabs(c->Uf_ctrl) >= cal->U_em_min) ||
        !hd_div(U_b * *I_b, c->Uf_ctrl, cal->U_em_min, I_em)) {
        return false;
    }
    *w_gb = (c->Uf_ctrl - *I_em * cal->R_em) / (cal->k_i * cal->u_em * c->u_gb);
    return hd_isfinite(*w_gb);
}

/* The re-initialisation lag (4.8) of T6 runs on its computed w_gb whenever that exists
 * (with SoC = soc_ctrl), as the lag of w_gb,sens runs for the other tests. */
void hd_ds3_t6_track(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts)
{
    hd_memo *m = c->memo; /* the same w_gb for T6 and T7: once per sample */
    if (!m->w6_ok) {
        hd_real I_b, I_em;
        const uint32_t need = HD_BIT(HD_IN_U_B_SENS_B) | HD_BIT(HD_IN_SOC_CTRL);
        m->w6_has = (c->avail & need) == need && t6_speed(cal, c, c->x[HD_IN_SOC_CTRL], &m->w6, &I_b, &I_em);
        m->w6_ok = true;
    }
    if (m->w6_has) {
        hd_lag_update_i(&ts->w_lp, cal->a_reinit, m->w6);
    } else {
        hd_lag_gap_i(&ts->w_lp, cal->lag_settle_n); /* held; used again once settled */
    }
}

bool hd_ds3_t6(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    hd_real soc, w_gb, I_b, I_em;
    /* ts->w_lp is the lag before this sample's value (the runtime tracks after the
     * residual), the same order as the lag of w_gb,sens */
    if (!ts->w_lp.ready) {
        return false;
    }
    soc = hd_gen_soc(c, ts, first);
    if (!t6_speed(cal, c, soc, &w_gb, &I_b, &I_em)) {
        return false;
    }
    *r = hd_gen_dyn_test(cal, c, ts, first, w_gb, c->u_gb * w_gb, cal->k_a * I_em, /* w_e = w_mj */
                         ts->w_lp.y);
    hd_gen_soc_advance(cal, ts, I_b);
    return true;
}

/* Test 7 (beyond the thesis): the MSO of Test 6 (B.5: U_b,sens,b, no speed sensor) with
 * (2.8) as its residual equation instead of (5.10), a generator in integral causality that
 * the structural sweep finds (docs/structure.md, "DS3 Test 7"). The driveline is
 * integrated from the control signals: w_gb = u_f w_w from (5.10), w_gb' = -b/a of (4.6)
 * with every speed-dependent torque at the integrated speed (the engine's at
 * w_e = w_mj = u_gb w_gb, (B.2)-(B.5)); the EM at that speed gives
 * I_em = (U~_em - w_em k_i)/R_em (4.10a), T_em = k_a I_em (B.1), U~_em from U_em,ctrl,
 * and I_b = I_em U~_em/U_b,sens,b (4.10b); the residual is
 *   r = U_b,sens,b - (n U_oc(SoC) - n R_b I_b)   (2.8), V,
 * with SoC integrated by (2.9). Nothing is divided by R_b or differentiated: the voltage
 * sensor's noise reaches r once, where T6 amplifies it by 1/(n R_b) and alpha a. A torque
 * constant off by f_em_ka makes the integrated speed, so the EM current, so U_b differ
 * from the plant's, always with the sign of the EM's work.
 * The integrator starts from T6's EM-side speed (through tau_reinit; the only speed this
 * MSO has, (5.14)) and is pulled towards that speed, w_gb' += L (w_gb,EM - w_gb): at
 * L = 3/holdoff while the CUSUM waits (the start error is forgotten to e^-3, and no lag
 * error: the model carries the acceleration), at L_t7 after. The pull uses the same
 * MSO's equations (em_I, em_P, bat_U from U_b,sens,b), so the signature is unchanged.
 * r passes a lag a_t7 that runs only after the wait and holds while the test is
 * invalid: the fault's part has one sign, the noise's and the start errors' have none. */
void hd_ds3_t7_track(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts)
{
    hd_ds3_t6_track(cal, c, ts);
}

bool hd_ds3_t7(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    hd_truck_dyn_in d;
    hd_real a, b, w, w_em, I_em, I_b, soc, rr, w6, I_b6, I_em6, L;
    int32_t n_hold;
    const hd_real U_bs = c->x[HD_IN_U_B_SENS_B];
    const bool waiting = first || ts->cusum.holdoff > 0; /* the CUSUM's hold-off (4.6.2) */
    if (!ts->w_lp.ready || !c->Uf_ctrl_ok || c->gear < 1) {
        return false;
    }
    if (first) {
        ts->w_int = ts->w_lp.y; /* (5.14) from the EM-side speed of B.5 */
    }
    w = ts->w_int;
    w_em = hd_truck_w_em(cal, c->u_gb, w);
    I_em = (c->Uf_ctrl - w_em * cal->k_i) / cal->R_em; /* (4.10a) */
    if (!hd_div(I_em * c->Uf_ctrl, U_bs, HD_EPS, &I_b)) { /* (4.10b) */
        return false;
    }
    soc = hd_gen_soc(c, ts, first);
    rr = U_bs - hd_truck_U_b(cal, soc, I_b); /* (2.8) */
    if (!waiting) {
        ts->vt[0].rf = cal->a_t7 * ts->vt[0].rf + ((hd_real)1 - cal->a_t7) * rr;
    }
    *r = ts->vt[0].rf;
    hd_gen_dyn_in(cal, c, ts, first, w, c->u_gb * w, &d); /* w_e = w_mj */
    d.T_em = cal->k_a * I_em;                             /* (B.1) */
    hd_truck_ab(cal, &d, &a, &b);
    ts->w_int = w - cal->Ts * b / a; /* (5.10), (5.13): a > 0 always (inertias, mass) */
    n_hold = (cal->holdoff_n > 0) ? cal->holdoff_n : 1;
    L = waiting ? ((hd_real)3 / (cal->Ts * (hd_real)n_hold)) : cal->L_t7;
    if (t6_speed(cal, c, soc, &w6, &I_b6, &I_em6)) {
        ts->w_int += cal->Ts * hd_fmin(L, (hd_real)1 / cal->Ts) * (w6 - w);
    }
    hd_gen_fuel_advance(cal, c, ts, c->u_gb * w);
    hd_gen_soc_advance(cal, ts, I_b);
    return true;
}

/* Fault size regressors of Tests 1 and 2 (hd_system.h, docs/sizes.md). Test 2 is
 * r = U_b,sens,b - n (U_oc(SoC) - R_b I_b) with the model's I_b = I_em U~_em/U_b,sens,b:
 * a fault that moves the true I_b by dI_b gives r = -n R_b dI_b; one that scales the
 * pack gives r = f U_b. The generator integrates its SoC from the model's I_b, so such
 * a fault also drifts that SoC, and U_oc with it (a slow part of r that grows with the
 * drive, not with s): the regressors take n (U_oc(SoC) - U_oc(soc_ctrl)) out of r, the
 * battery controller's SoC standing for the true one. */

/* I_b of Test 2's model (2.25); false as Test 2 is. r loses its SoC part. Computed once
 * per sample for the four regressors of Test 2 (hd_memo sz_*). */
static bool t2_model(const hd_calib *cal, const hd_ctx *c, const hd_test_state *ts, hd_real *r, hd_real *I_b)
{
    hd_memo *m = c->memo;
    if (m->sz_ts != ts) {
        const hd_real I_em = (c->Uf_ctrl - c->w_em * cal->k_i) / cal->R_em;
        m->sz_ts = ts;
        m->sz_dr = cal->n_cells * (hd_truck_U_oc(cal, ts->soc) - hd_truck_U_oc(cal, c->x[HD_IN_SOC_CTRL]));
        m->sz_ok = c->Uf_ctrl_ok && hd_div(I_em * c->Uf_ctrl, c->x[HD_IN_U_B_SENS_B], HD_EPS, &m->sz_v);
    }
    *r += m->sz_dr;
    *I_b = m->sz_v;
    return m->sz_ok;
}

/* f_em_R: the true I_em = I_em/(1 + f) (4.3b), so dI_b = I_b (1/(1 + f) - 1). */
bool hd_ds3_s_em_R(const hd_calib *cal, const hd_ctx *c, const hd_test_state *ts, hd_real *r, hd_real *s)
{
    hd_real I_b;
    if (!t2_model(cal, c, ts, r, &I_b)) {
        return false;
    }
    *s = -cal->n_cells * cal->R_b * I_b;
    return true;
}

/* f_pe: U~_em,true = (1 + f) U~ (4.3c), so dP = f (2 U~^2 - w_em k_i U~)/R_em + f^2
 * U~^2/R_em: r = s f + s2 f^2. */
bool hd_ds3_s_pe(const hd_calib *cal, const hd_ctx *c, const hd_test_state *ts, hd_real *r, hd_real *s)
{
    const hd_real U = c->Uf_ctrl;
    hd_real I_b, q;
    if (!t2_model(cal, c, ts, r, &I_b) ||
        !hd_div(-cal->n_cells * cal->R_b, cal->R_em * c->x[HD_IN_U_B_SENS_B], HD_EPS, &q)) {
        return false;
    }
    s[0] = q * ((hd_real)2 * U * U - c->w_em * cal->k_i * U);
    s[1] = q * U * U;
    return true;
}

/* f_b_sc: U_b,true = (1 + f) U_b (4.3d), r = U_b f, U_b = U_b,sens,b - r. */
bool hd_ds3_s_b_sc(const hd_calib *cal, const hd_ctx *c, const hd_test_state *ts, hd_real *r, hd_real *s)
{
    hd_real I_b;
    (void)t2_model(cal, c, ts, r, &I_b);
    *s = c->x[HD_IN_U_B_SENS_B] - *r;
    return true;
}

/* f_gb_w_sens from Test 2: w_em is too high by u_em u_gb f, the model's I_em too low by
 * u_em u_gb f k_i/R_em, its I_b by that times U~/U_b,sens,b. */
bool hd_ds3_s_gb_w_sens(const hd_calib *cal, const hd_ctx *c, const hd_test_state *ts, hd_real *r, hd_real *s)
{
    hd_real I_b, dI;
    if (!t2_model(cal, c, ts, r, &I_b) ||
        !hd_div(cal->u_em * c->u_gb * cal->k_i * c->Uf_ctrl, cal->R_em * c->x[HD_IN_U_B_SENS_B], HD_EPS, &dI)) {
        return false;
    }
    *s = -cal->n_cells * cal->R_b * dI;
    return true;
}
