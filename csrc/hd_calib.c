#include "hd_calib.h"
#include "hd_math.h"

/* finite and within [lo, hi] (a NaN fails every comparison) */
static bool in(hd_real x, double lo, double hi) { return hd_isfinite(x) && (double)x >= lo && (double)x <= hi; }
static bool unit_open(hd_real x) { return in(x, 0.0, 1.0) && x < (hd_real)1; }

int32_t hd_calib_check(const hd_calib *cal)
{
    int32_t i, j;
    /* the ranges of hd_calib.h: wide enough for any truck, narrow enough that no
     * product or quotient of the step can overflow a float */
    bool ok = in(cal->Ts, 1e-4, 1.0) && in(cal->g, 1.0, 100.0) && in(cal->rho_air, 0.0, 10.0) &&
              in(cal->N_cyl, 1.0, 64.0) && in(cal->S, 1e-3, 10.0) && in(cal->B, 1e-3, 10.0) &&
              in(cal->eta_ei, 1e-3, 1.0) && in(cal->k1, -1e9, 1e9) && in(cal->k2, -1e9, 1e9) &&
              in(cal->k3, -1e9, 1e9) && in(cal->sqrt_k4_B, 0.0, 1e6) && in(cal->Pi_bl, -1e6, 1e6) &&
              in(cal->p_me0g, -1e9, 1e9) && in(cal->q_LHV, 1e5, 1e9) && in(cal->n_cells, 1.0, 1000.0) &&
              in(cal->Q_b, 1.0, 1e8) && in(cal->R_b, 1e-6, 100.0) && in(cal->R_em, 1e-6, 100.0) &&
              in(cal->k_a, 1e-3, 1e3) && in(cal->k_i, 1e-3, 1e3) && in(cal->u_em, 1e-2, 1e2) &&
              unit_open(cal->a_em) && in(cal->ped_engaged, 0.0, 1.0) && in(cal->J_mj, 0.0, 1e4) &&
              in(cal->J_gb, 0.0, 1e4) && in(cal->eta_pos, 0.1, 10.0) && in(cal->eta_neg, 0.1, 10.0) &&
              in(cal->T_gbl0, -1e4, 1e4) && in(cal->T_gbl1, -1e3, 1e3) && in(cal->m_v0, 1.0, 1e6) &&
              in(cal->r_w, 1e-2, 10.0) && in(cal->C_r, 0.0, 1.0) && in(cal->C_d, 0.0, 10.0) &&
              in(cal->A_f, 0.0, 100.0) && in(cal->u_f, 1e-2, 1e2) && in(cal->k_roll_low, 0.0, 1e9) &&
              in(cal->alpha_f, 1e-3, 1e3) && unit_open(cal->a_reinit) && unit_open(cal->a_r) &&
              unit_open(cal->a_t7) && in(cal->L_t7, 0.0, 10.0) &&
              in(cal->U_em_min, 1e-3, 1e4) &&
              cal->ds1_t2_min_gear >= 1 && cal->ds1_t2_min_gear <= HD_N_GEARS && cal->settle_n >= 0 &&
              cal->holdoff_n >= 0 && cal->debounce_n >= 1 && cal->lag_settle_n >= 0 &&
              cal->lag_settle_n <= 1000000;
    for (i = 0; i < HD_N_SYSTEMS; i++) {
        ok = ok && cal->debounce_sys_n[i] >= 1;
    }
    ok = ok && (cal->ds4 == NULL || hd_ds4_calib_check(cal->ds4) == HD_OK);
    for (i = 0; i < HD_UOC_N; i++) {
        ok = ok && in(cal->U_oc_soc[i], 0.0, 1.0) && in(cal->U_oc[i], 0.0, 100.0);
        if (i > 0) {
            ok = ok && cal->U_oc_soc[i] > cal->U_oc_soc[i - 1]; /* strictly increasing */
        }
    }
    for (i = 0; i < HD_N_INPUTS; i++) {
        ok = ok && in(cal->in_min[i], -1e7, 1e7) && in(cal->in_max[i], -1e7, 1e7) &&
             cal->in_min[i] < cal->in_max[i] && in(cal->in_slew[i], 0.0, 1e7);
    }
    for (i = 0; i < HD_N_GEARS; i++) {
        ok = ok && in(cal->ratios[i], 1e-2, 1e2);
    }
    for (i = 0; i < HD_N_SYSTEMS; i++) {
        for (j = 0; j < HD_MAX_TESTS; j++) {
            ok = ok && in(cal->cusum[i][j].nu, 0.0, 1e9) && in(cal->cusum[i][j].J, 1e-3, 1e12) &&
                 in(cal->w_gb_min[i][j], 0.0, 1e4);
        }
    }
    return ok ? HD_OK : HD_ERR_CALIB;
}
