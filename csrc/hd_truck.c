#include "hd_truck.h"
#include "hd_math.h"

#define HD_PI ((hd_real)3.14159265358979323846)

int32_t hd_truck_gear(hd_real gear)
{
    hd_real g;
    if (!hd_isfinite(gear) || gear < (hd_real)-0.5 || gear > (hd_real)HD_N_GEARS + (hd_real)0.5) {
        return -1;
    }
    g = (hd_real)(int32_t)(gear + (hd_real)0.5); /* floor: 0 <= gear + 0.5 <= 12.5 + 0.5, exact */
    if (hd_fabs(gear - g) > (hd_real)1e-3) {
        return -1; /* not an integer: not a gear */
    }
    return (int32_t)g;
}

hd_real hd_truck_u_gb(const hd_calib *cal, int32_t g)
{
    return (g >= 1 && g <= HD_N_GEARS) ? cal->ratios[g - 1] : (hd_real)0;
}

hd_real hd_truck_T_gbl(const hd_calib *cal, hd_real w_in)
{
    return cal->T_gbl0 + cal->T_gbl1 * w_in; /* (2.44) */
}

hd_real hd_truck_eta(const hd_calib *cal, hd_real T_mj, hd_real T_gbl)
{
    return T_mj > T_gbl ? cal->eta_pos : cal->eta_neg; /* (4.6) */
}

hd_real hd_truck_p_me0f(const hd_calib *cal, hd_real w_e)
{
    /* (2.37) */
    return cal->k1 * (cal->k2 + cal->k3 * cal->S * cal->S * w_e * w_e) * cal->Pi_bl * cal->sqrt_k4_B;
}

hd_real hd_truck_T_e(const hd_calib *cal, hd_real ice_ctrl, hd_real w_e)
{
    const hd_real SB2 = cal->S * cal->B * cal->B;
    const hd_real p_mf = ice_ctrl * (hd_real)4 * cal->eta_ei / (cal->N_cyl * HD_PI * SB2);
    return (p_mf - hd_truck_p_me0f(cal, w_e) - cal->p_me0g) * cal->N_cyl * SB2 / (hd_real)16; /* A.3.2 */
}

hd_real hd_truck_fuel_rate(const hd_calib *cal, hd_real ice_ctrl, hd_real w_e)
{
    return hd_fmax((hd_real)0, ice_ctrl * w_e / ((hd_real)4 * HD_PI * cal->q_LHV)); /* (2.29) */
}

hd_real hd_truck_sin(hd_real alpha)
{
    const hd_real x = hd_clamp(alpha, -HD_PI / (hd_real)2, HD_PI / (hd_real)2);
    const hd_real x2 = x * x;
    /* Horner form of x - x^3/3! + x^5/5! - x^7/7! + x^9/9! - x^11/11! */
    hd_real p = (hd_real)(-1.0 / 39916800.0);
    p = p * x2 + (hd_real)(1.0 / 362880.0);
    p = p * x2 + (hd_real)(-1.0 / 5040.0);
    p = p * x2 + (hd_real)(1.0 / 120.0);
    p = p * x2 + (hd_real)(-1.0 / 6.0);
    p = p * x2 + (hd_real)1;
    return p * x;
}

hd_real hd_truck_U_oc(const hd_calib *cal, hd_real soc)
{
    const int32_t n = HD_UOC_N, half = n / 2;
    int32_t i;
    hd_real s0, s1, f;
    if (!(soc > cal->U_oc_soc[0])) {
        return cal->U_oc[0];
    }
    if (!(soc < cal->U_oc_soc[HD_UOC_N - 1])) {
        return cal->U_oc[HD_UOC_N - 1];
    }
    /* i = the first breakpoint above soc (they increase strictly, hd_calib_check): in the
     * lower half if the middle one is above soc, else in the upper half; bounded:
     * HD_UOC_N / 2 + 1 comparisons at most */
    i = (soc < cal->U_oc_soc[half]) ? 1 : half + 1;
    for (; i < HD_UOC_N - 1; i++) {
        if (soc < cal->U_oc_soc[i]) {
            break;
        }
    }
    s0 = cal->U_oc_soc[i - 1];
    s1 = cal->U_oc_soc[i];
    f = (soc - s0) / (s1 - s0); /* s1 > s0: checked by hd_calib_check */
    return cal->U_oc[i - 1] + f * (cal->U_oc[i] - cal->U_oc[i - 1]);
}

bool hd_truck_I_b_from_power(const hd_calib *cal, hd_real U_oc_cell, hd_real P, hd_real *I_b)
{
    const hd_real nU = cal->n_cells * U_oc_cell;
    const hd_real disc = nU * nU - (hd_real)4 * cal->n_cells * cal->R_b * P;
    *I_b = (hd_real)0;
    if (!(nU > (hd_real)0) || !(disc >= (hd_real)0)) {
        return false;
    }
    /* nU + sqrt(disc) >= nU > 0 */
    return hd_div((hd_real)2 * P, nU + hd_sqrt(disc), (hd_real)1e-6, I_b);
}

hd_real hd_truck_J_tot(const hd_calib *cal, hd_real u_gb)
{
    return (cal->J_gb + cal->J_mj) * u_gb * u_gb;
}

void hd_truck_ab(const hd_calib *cal, const hd_truck_dyn_in *in, hd_real *a, hd_real *b)
{
    const hd_real w_w = in->w_gb / cal->u_f;
    const hd_real rw = cal->r_w;
    const hd_real T_d = (hd_real)0.5 * cal->rho_air * cal->C_d * cal->A_f * w_w * w_w * rw * rw * rw;
    const hd_real T_rmax = in->m_v * cal->g * cal->C_r * rw;
    const hd_real T_r = hd_clamp(cal->k_roll_low * w_w, -hd_fabs(T_rmax), hd_fabs(T_rmax)); /* (2.52) */
    const hd_real T_g = in->m_v * cal->g * rw * in->sin_alpha;                           /* (2.54) */
    const hd_real T_gbl = hd_truck_T_gbl(cal, in->w_in);
    const hd_real T_mj = in->T_e + cal->u_em * in->T_em;                                 /* (2.42) */
    const hd_real eta = hd_truck_eta(cal, T_mj, T_gbl);
    *a = (hd_truck_J_tot(cal, in->u_gb) + in->m_v * rw * rw / (cal->u_f * cal->u_f)) / cal->u_em; /* (4.6) a */
    *b = (T_d + T_r + in->T_b + T_g) / (cal->u_em * cal->u_f)                             /* (4.6) b */
         + in->u_gb * eta * (T_gbl - in->T_e) / cal->u_em - in->u_gb * eta * in->T_em;
}
