/* Diagnosis system 4, chapter 6 (6.4-6.5, Table 6.1): each test is one observer of
 * hd_ekf.h, its residual the change of the observer's estimate (6.29), lagged by a_r
 * and given in % of the parameter (r = 100 rf: the CUSUM's nu and J in
 * [diagnosis.ds4] are then of a size hd_calib_check accepts). The estimate stays in
 * the test state and is reported as hd_output.est. */
#include "hd_registry.h"
#include "hd_ekf.h"
#include "hd_math.h"

/* Observer j on this sample; false (test invalid, observer paused) below U_b_min or
 * w_min. The observer starts from P0 the first time (a zeroed state has P = 0). */
static bool observe(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, int32_t j,
                    hd_real *r)
{
    const hd_ds4_calib *d = cal->ds4;
    hd_memo *memo = c->memo; /* this sample's caches */
    hd_ds4_meas m;
    if (d == NULL) {
        return false;
    }
    if (!(ts->ekf.P > (hd_real)0)) {
        hd_ekf_reset(d, j, &ts->ekf);
    }
    m.T_em_req = c->x[HD_IN_T_EM_REQ];
    m.w_em = c->x[HD_IN_W_EM_SENS];
    m.U_b = c->x[HD_IN_U_B_SENS_A];
    m.T_em = c->x[HD_IN_T_EM_SENS];
    m.I_b = c->x[HD_IN_I_B_SENS];
    m.T_min = (hd_real)0; /* looked up by hd_ds4_sample_of */
    m.T_max = (hd_real)0;
    if (!(m.U_b >= d->U_b_min) || !(hd_fabs(m.w_em) >= d->w_min)) {
        hd_ekf_pause(&ts->ekf);
        return false;
    }
    if (first) {
        hd_ekf_pause(&ts->ekf); /* the lag state restarts from T_em,sens */
    }
    if (!memo->ds4_ok) { /* the limits and map cells, once for the three observers */
        hd_ds4_sample_of(d, &m, &memo->ds4);
        memo->ds4_ok = true;
    }
    (void)hd_ekf_step_at(d, j, &ts->ekf, &memo->ds4);
    *r = (hd_real)100 * ts->ekf.rf;
    return true;
}

/* Test 1: O_em,k estimates f_em,k (6.2a). */
bool hd_ds4_t1(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    return observe(cal, c, ts, first, HD_DS4_OBS_K, r);
}

/* Test 2: O_em,R estimates f_em,R (6.2b). */
bool hd_ds4_t2(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    return observe(cal, c, ts, first, HD_DS4_OBS_R, r);
}

/* Test 3: O_pe estimates f_pe (6.2c). */
bool hd_ds4_t3(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts, bool first, hd_real *r)
{
    return observe(cal, c, ts, first, HD_DS4_OBS_PE, r);
}
