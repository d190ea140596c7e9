/* hd_truck.h - the truck-model equations shared by the residual generators.
 *
 * The same discrete forms as the plant (docs/model.md), from the same parameters
 * (hd_calib). Everything is a pure function of its arguments: bounded work, never
 * allocates, cannot fail unless it returns bool (false = the value does not exist at
 * this sample, e.g. a division by ~0; the caller's test is then invalid).
 */
#ifndef HD_TRUCK_H
#define HD_TRUCK_H
#include "hd_types.h"
#include "hd_calib.h"

/* Selected gear from the gear signal (a number 0..12): the gear, or -1 if the value is
 * not an integer in 0..12. */
int32_t hd_truck_gear(hd_real gear);

/* u_gb of gear g in 1..12 (A.3.8); 0 for any other g. */
hd_real hd_truck_u_gb(const hd_calib *cal, int32_t g);

/* Gearbox idle loss T_gb,l = T_gbl0 + T_gbl1 w_in, Nm (2.44). */
hd_real hd_truck_T_gbl(const hd_calib *cal, hd_real w_in);

/* eta_gb = eta_pos if T_mj > T_gb,l else eta_neg (4.6). */
hd_real hd_truck_eta(const hd_calib *cal, hd_real T_mj, hd_real T_gbl);

/* ETH friction mean effective pressure p_me0,f(w_e) = k1 (k2 + k3 S^2 w^2) Pi sqrt(k4/B), Pa (2.37). */
hd_real hd_truck_p_me0f(const hd_calib *cal, hd_real w_e);

/* Engine torque from the control signal (A.3.2, (4.6)):
 * T_e = (ice_ctrl 4 eta_ei / (N_cyl pi S B^2) - p_me0,f(w_e) - p_me0,g) N_cyl S B^2 / 16, Nm. */
hd_real hd_truck_T_e(const hd_calib *cal, hd_real ice_ctrl, hd_real w_e);

/* Fuel mass flow max(0, ice_ctrl w_e / (4 pi q_LHV)), kg/s (2.29), (4.6). */
hd_real hd_truck_fuel_rate(const hd_calib *cal, hd_real ice_ctrl, hd_real w_e);

/* sin(alpha) by an odd Taylor polynomial to x^11, alpha clamped to [-pi/2, pi/2];
 * |error| < 6e-8 for |alpha| <= pi/2 (no trigonometry in the step). */
hd_real hd_truck_sin(hd_real alpha);

/* Per-cell open-circuit voltage U_oc(SoC), V: linear interpolation of the table,
 * clamped at its ends (docs/model.md). */
hd_real hd_truck_U_oc(const hd_calib *cal, hd_real soc);

/* Battery current that delivers power P from n cells (A.3.4 power balance):
 * n R_b I^2 - n U_oc I + P = 0, the root that goes to P/(n U_oc) as R_b -> 0, computed
 * as 2P / (n U_oc + sqrt((n U_oc)^2 - 4 n R_b P)) (the same root, no cancellation).
 * false if the discriminant is negative or n U_oc <= 0. */
bool hd_truck_I_b_from_power(const hd_calib *cal, hd_real U_oc_cell, hd_real P, hd_real *I_b);

/* The small EM and battery relations every system uses. Inline: they cost less than a
 * call; one definition each, here. */

/* EM speed w_em = u_em u_gb w_gb, rad/s (4.6.1, (2.42)): the joint turns at u_gb w_gb,
 * the EM at u_em times that. */
static inline hd_real hd_truck_w_em(const hd_calib *cal, hd_real u_gb, hd_real w_gb)
{
    return cal->u_em * u_gb * w_gb;
}

/* EM torque from the filtered voltage U~_em at speed w_em, Nm (2.25)-(2.26):
 * T_em = k_a I_em, I_em = (U~_em - k_i w_em)/R_em, evaluated as
 * (U~_em k_a - w_em k_a k_i)/R_em (one division). */
static inline hd_real hd_truck_T_em(const hd_calib *cal, hd_real U_em_f, hd_real w_em)
{
    return (U_em_f * cal->k_a - w_em * cal->k_a * cal->k_i) / cal->R_em;
}

/* Filtered EM voltage that drives current I_em at speed w_em, V (2.25):
 * U~_em = I_em R_em + w_em k_i. */
static inline hd_real hd_truck_U_em(const hd_calib *cal, hd_real I_em, hd_real w_em)
{
    return I_em * cal->R_em + w_em * cal->k_i;
}

/* Battery terminal voltage at state of charge soc and current I_b, V (2.8), A.3.3:
 * U_b = n U_oc(SoC) - n R_b I_b. */
static inline hd_real hd_truck_U_b(const hd_calib *cal, hd_real soc, hd_real I_b)
{
    return cal->n_cells * hd_truck_U_oc(cal, soc) - cal->n_cells * cal->R_b * I_b;
}

/* J_tot = (J_gb + J_mj) u_gb^2, kg m^2 ((4.6)/App. B form, THESIS_MAP). */
hd_real hd_truck_J_tot(const hd_calib *cal, hd_real u_gb);

/* The known quantities of the consistency relation (4.6), with T_g (THESIS_MAP). */
typedef struct {
    hd_real u_gb;  /* gearbox ratio of the selected gear, > 0 */
    hd_real m_v;   /* vehicle mass m_v0 - m_f,r, kg */
    hd_real w_gb;  /* gearbox output speed, rad/s (w_w = w_gb / u_f) */
    hd_real w_in;  /* gearbox input speed for T_gb,l, rad/s */
    hd_real T_e;   /* engine torque, Nm */
    hd_real T_em;  /* EM torque, Nm */
    hd_real T_b;   /* mechanical brake torque at the wheels, Nm */
    hd_real sin_alpha; /* sin of the road grade angle alpha, hd_truck_sin */
} hd_truck_dyn_in;

/* r~ = a w_gb' + b (4.6):
 * a = (J_tot + m_v r_w^2 / u_f^2) / u_em
 * b = (T_d + T_r + T_b + T_g)/(u_em u_f) + u_gb eta (T_gb,l - T_e)/u_em - u_gb eta T_em
 * with T_d = 0.5 rho C_d A_f w_w^2 r_w^3, T_r = clamp(k_roll_low w_w, +-m_v g C_r r_w)
 * (2.52), T_g = m_v g r_w sin(alpha) (2.54), T_mj = T_e + u_em T_em. */
void hd_truck_ab(const hd_calib *cal, const hd_truck_dyn_in *in, hd_real *a, hd_real *b);

#endif
