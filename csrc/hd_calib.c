#include "hd_calib.h"
#include "hd_math.h"

static bool pos(hd_real x) { return hd_isfinite(x) && x > (hd_real)0; }
static bool nonneg(hd_real x) { return hd_isfinite(x) && x >= (hd_real)0; }
static bool unit_open(hd_real x) { return nonneg(x) && x < (hd_real)1; }

int32_t hd_calib_check(const hd_calib *cal)
{
    int32_t i, j;
    bool ok = pos(cal->Ts) && pos(cal->g) && nonneg(cal->rho_air) && pos(cal->N_cyl) && pos(cal->S) &&
              pos(cal->B) && pos(cal->eta_ei) && hd_isfinite(cal->k1) && hd_isfinite(cal->k2) &&
              hd_isfinite(cal->k3) && nonneg(cal->sqrt_k4_B) && hd_isfinite(cal->Pi_bl) &&
              hd_isfinite(cal->p_me0g) && pos(cal->q_LHV) && pos(cal->n_cells) && pos(cal->Q_b) &&
              pos(cal->R_b) && pos(cal->R_em) && pos(cal->k_a) && pos(cal->k_i) && pos(cal->u_em) &&
              unit_open(cal->a_em) && hd_isfinite(cal->ped_engaged) && nonneg(cal->J_mj) &&
              nonneg(cal->J_gb) && pos(cal->eta_pos) && pos(cal->eta_neg) && hd_isfinite(cal->T_gbl0) &&
              hd_isfinite(cal->T_gbl1) && pos(cal->m_v0) && pos(cal->r_w) && nonneg(cal->C_r) &&
              nonneg(cal->C_d) && nonneg(cal->A_f) && pos(cal->u_f) && nonneg(cal->k_roll_low) &&
              pos(cal->alpha_f) && unit_open(cal->a_reinit) && unit_open(cal->a_r) && pos(cal->U_em_min) &&
              cal->ds1_t2_min_gear >= 1 && cal->ds1_t2_min_gear <= HD_N_GEARS && cal->settle_n >= 0 &&
              cal->holdoff_n >= 0 && cal->debounce_n >= 1;
    for (i = 0; i < HD_UOC_N; i++) {
        ok = ok && hd_isfinite(cal->U_oc_soc[i]) && hd_isfinite(cal->U_oc[i]);
        if (i > 0) {
            ok = ok && cal->U_oc_soc[i] > cal->U_oc_soc[i - 1]; /* strictly increasing */
        }
    }
    for (i = 0; i < HD_N_GEARS; i++) {
        ok = ok && pos(cal->ratios[i]);
    }
    for (i = 0; i < HD_N_SYSTEMS; i++) {
        for (j = 0; j < HD_MAX_TESTS; j++) {
            ok = ok && nonneg(cal->cusum[i][j].nu) && pos(cal->cusum[i][j].J);
        }
    }
    return ok ? HD_OK : HD_ERR_CALIB;
}
