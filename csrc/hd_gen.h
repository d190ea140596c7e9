/* hd_gen.h - private: the pieces the residual generators of hd_ds*.c share.
 *
 * Integrators inside a generator start from, and are re-initialised to, what the bus
 * says when the test becomes valid (DESIGN.md): SoC from soc_ctrl, fuel used from
 * m_f_r. They integrate by forward Euler over Ts, as the plant does (docs/model.md).
 */
#ifndef HD_GEN_H
#define HD_GEN_H
#include "hd_system.h"
#include "hd_truck.h"
#include "hd_math.h"
#include "hd_filter_inline.h"

/* Numerical guard for divisions by physical quantities (V, A, ratios): below it the
 * quotient is meaningless and the test is invalid at that sample. */
#define HD_EPS ((hd_real)1e-3)

/* SoC of the generator at this sample (re-initialised to soc_ctrl when first). */
static inline hd_real hd_gen_soc(const hd_ctx *c, hd_test_state *ts, bool first)
{
    if (first) {
        ts->soc = c->x[HD_IN_SOC_CTRL];
    }
    return ts->soc;
}

/* SoC' = -I_b / Q_b (2.9), forward Euler; kept in 0..1. */
static inline void hd_gen_soc_advance(const hd_calib *cal, hd_test_state *ts, hd_real I_b)
{
    ts->soc = hd_clamp(ts->soc - cal->Ts * I_b / cal->Q_b, (hd_real)0, (hd_real)1);
}

/* m_v = m_v0 - m_f,r with m_f,r of the generator (re-initialised to m_f_r when first).
 * m_f,r is kept in 0..m_v0/2 (a guard: a truck carries far less fuel than half its mass). */
static inline hd_real hd_gen_m_v(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first)
{
    if (first) {
        ts->m_f = hd_clamp(c->x[HD_IN_M_F_R], (hd_real)0, (hd_real)0.5 * cal->m_v0);
    }
    return cal->m_v0 - ts->m_f;
}

/* m_f,r += Ts mdot_f(ice_ctrl, w_e) (2.29)-(2.30); kept in 0..m_v0/2 so m_v stays > 0. */
static inline void hd_gen_fuel_advance(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, hd_real w_e)
{
    ts->m_f = hd_clamp(ts->m_f + cal->Ts * hd_truck_fuel_rate(cal, c->x[HD_IN_ICE_CTRL], w_e),
                       (hd_real)0, (hd_real)0.5 * cal->m_v0);
}

/* sin(alpha) of this sample (2.54), computed once per sample. */
static inline hd_real hd_gen_sin_alpha(const hd_ctx *c)
{
    hd_memo *m = c->memo;
    if (!m->sin_ok) {
        m->sin_alpha = hd_truck_sin(c->x[HD_IN_ALPHA]);
        m->sin_ok = true;
    }
    return m->sin_alpha;
}

/* T_e from ice_ctrl at engine speed w_e (A.3.2), once per sample and speed: the tests
 * of a system mostly share w_e (DS2: w_e,sens; DS3: w_mj). */
static inline hd_real hd_gen_T_e(const hd_calib *cal, const hd_ctx *c, hd_real w_e)
{
    hd_memo *m = c->memo;
    if (!m->T_e_ok || !(m->T_e_w == w_e)) {
        m->T_e = hd_truck_T_e(cal, c->x[HD_IN_ICE_CTRL], w_e);
        m->T_e_w = w_e;
        m->T_e_ok = true;
    }
    return m->T_e;
}

/* The known part of (4.6)'s inputs, shared by every dynamic test: gear ratio, vehicle
 * mass from the fuel integrator, w_gb, the engine torque from ice_ctrl at engine speed
 * w_e (DS2: w_e,sens; DS3: w_mj = u_gb w_gb, B.2-B.5), T_b = T_b,ctrl and alpha. The
 * caller sets T_em, the part that differs between the tests. */
static inline void hd_gen_dyn_in(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first,
                                 hd_real w_gb, hd_real w_e, hd_truck_dyn_in *d)
{
    d->u_gb = c->u_gb;
    d->m_v = hd_gen_m_v(cal, c, ts, first);
    d->w_gb = w_gb;
    d->w_in = w_e;
    d->T_e = hd_gen_T_e(cal, c, w_e);
    d->T_em = (hd_real)0;
    d->T_b = c->x[HD_IN_T_B_CTRL];
    d->sin_alpha = hd_gen_sin_alpha(c);
}

/* Dynamic residual of r~ = a w' + b through (4.7), re-initialised by (4.8) from w_lp
 * when first. Returns r at this sample and moves Gamma to the next one.
 *
 * Departure from the thesis: r then passes a first-order lag a_r = exp(-Ts/tau_r),
 * rf[k] = a_r rf[k-1] + (1 - a_r) r[k], restarted at rf = r when first. (4.7d) adds
 * alpha a w_gb,sens to Gamma, so the speed sensor's white noise reaches r with gain
 * alpha a (~70 Nm rms on this truck); the fault's part of r is already slowed to
 * 1/alpha = 10 s by (4.7a), so a lag of tau_r << 1/alpha keeps it and removes most
 * of the noise: the CUSUM offsets can drop ~7x (docs/tuning.md). a_r = 0 is (4.7d). */
static inline hd_real hd_gen_dyn(const hd_calib *cal, hd_vt *vt, bool first, hd_real w_lp,
                                 hd_real a, hd_real w, hd_real b)
{
    hd_real r;
    if (first) {
        hd_vt_reinit_i(vt, cal->alpha_f, a, w_lp); /* (4.8) */
    }
    r = hd_vt_residual_i(vt, cal->alpha_f, a, w);         /* (4.7d) */
    hd_vt_update_i(vt, cal->alpha_f, a, w, b, cal->Ts);   /* (4.7c) */
    vt->rf = first ? r : cal->a_r * vt->rf + ((hd_real)1 - cal->a_r) * r;
    return vt->rf;
}

/* A single-root dynamic test (4.6)-(4.8) (DS2 T3/T4, DS3 T3/T5/T6): the residual of
 * the truck model with the test's T_em, engine speed w_e and re-initialisation speed
 * w_lp, through vt[0]; the fuel integrator moves on (the SoC one is the caller's). */
static inline hd_real hd_gen_dyn_test(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts,
                                      bool first, hd_real w_gb, hd_real w_e, hd_real T_em,
                                      hd_real w_lp)
{
    hd_truck_dyn_in d;
    hd_real a, b, r;
    hd_gen_dyn_in(cal, c, ts, first, w_gb, w_e, &d);
    d.T_em = T_em;
    hd_truck_ab(cal, &d, &a, &b);
    r = hd_gen_dyn(cal, &ts->vt[0], first, w_lp, a, w_gb, b);
    hd_gen_fuel_advance(cal, c, ts, w_e);
    return r;
}

/* An integral-causality test (ICDS, 5.4.1): the same MSO as a dynamic test of (4.6), with
 * (5.11) w_gb = w_gb,sens as the residual equation instead of (5.10). The wheel speed is
 * integrated from (5.10), w_w' = T_net/(J_tot u_f^2 + m_v r_w^2), i.e. w_gb' = -b/a with a
 * and b of (4.6), every speed-dependent term (drag, rolling, the EM's back-EMF) taken at
 * the integrated speed; r = w_gb,sens - w_gb (5.11). Re-initialised by (5.14) from the
 * lagged sensor, w_gb = w_lp, when first. The EM torque is affine in the speed,
 * T_em = T_em0 + dT_em * w_gb (dT_em = 0 when T_em comes from sensors). No derivative of a
 * measured signal is taken; a constant model or sensor error makes w_gb drift until
 * the speed-dependent torques balance it (docs/structure.md). Forward Euler over Ts. */
static inline hd_real hd_gen_icds_test(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts,
                                       bool first, hd_real w_gb_sens, hd_real w_e, hd_real T_em0,
                                       hd_real dT_em, hd_real w_lp)
{
    hd_truck_dyn_in d;
    hd_real a, b, w, r;
    if (first) {
        ts->w_int = w_lp; /* (5.14) */
    }
    w = ts->w_int;
    r = w_gb_sens - w; /* (5.11) */
    hd_gen_dyn_in(cal, c, ts, first, w, w_e, &d);
    d.T_em = T_em0 + dT_em * w;
    hd_truck_ab(cal, &d, &a, &b);
    ts->w_int = w - cal->Ts * b / a; /* (5.10), (5.13): a > 0 always (inertias, mass) */
    hd_gen_fuel_advance(cal, c, ts, w_e);
    return r;
}

#endif
