/* Diagnosis system 4, chapter 6: observers (hd_ekf.c), CUSUM (4.1)-(4.2), Table 6.1. */
#include "hd_ds4.h"
#include "hd_isolation.h"
#include "hd_math.h"

#define COUNT_CAP 1000000000
#define FBIT(i) ((uint32_t)1u << (uint32_t)(i))
#define DS4_FAULTS (FBIT(HD_F_EM_K) | FBIT(HD_F_EM_R) | FBIT(HD_F_PE))
#define NEEDS (FBIT(HD_IN_T_EM_REQ) | FBIT(HD_IN_W_EM_SENS) | FBIT(HD_IN_U_B_SENS_A) | \
               FBIT(HD_IN_T_EM_SENS) | FBIT(HD_IN_I_B_SENS))

void hd_ds4_signatures(uint32_t *signature)
{
    signature[HD_DS4_OBS_K] = FBIT(HD_F_EM_R) | FBIT(HD_F_PE);  /* Table 6.1, T1 */
    signature[HD_DS4_OBS_R] = FBIT(HD_F_EM_K) | FBIT(HD_F_PE);  /* T2 */
    signature[HD_DS4_OBS_PE] = FBIT(HD_F_EM_K) | FBIT(HD_F_EM_R); /* T3 */
}

void hd_ds4_reset(hd_ds4_state *st)
{
    int32_t j;
    for (j = 0; j < HD_DS4_N_TESTS; j++) {
        hd_ekf_reset(st->cal, j, &st->ekf[j]);
        hd_cusum_reset(&st->cusum[j]);
    }
    st->dtc = 0u;
    st->alone_fault = 0u;
    st->alone_n = 0;
}

int32_t hd_ds4_init(hd_ds4_state *st, const hd_ds4_calib *cal)
{
    if (st == NULL || cal == NULL) {
        return HD_ERR_ARG;
    }
    if (hd_ds4_calib_check(cal) != HD_OK) {
        return HD_ERR_CALIB;
    }
    st->cal = cal;
    hd_ds4_reset(st);
    return HD_OK;
}

/* An input counts if its bit is set, it is finite and |x| < 1e7 (hd_runtime.h). */
static bool usable(const hd_input *in, int32_t bit, hd_real x)
{
    return (in->valid & FBIT(bit)) != 0u && hd_isfinite(x) && hd_fabs(x) < (hd_real)1e7;
}

void hd_ds4_step(hd_ds4_state *st, const hd_input *in, hd_ds4_output *out)
{
    const hd_ds4_calib *cal = st->cal;
    uint32_t sig[HD_DS4_N_TESTS];
    hd_ds4_meas m;
    uint32_t single;
    int32_t j;
    const bool ok = usable(in, HD_IN_T_EM_REQ, in->T_em_req) && usable(in, HD_IN_W_EM_SENS, in->w_em_sens) &&
                    usable(in, HD_IN_U_B_SENS_A, in->U_b_sens_a) && usable(in, HD_IN_T_EM_SENS, in->T_em_sens) &&
                    usable(in, HD_IN_I_B_SENS, in->I_b_sens) && in->U_b_sens_a >= cal->U_b_min &&
                    hd_fabs(in->w_em_sens) >= cal->w_min;
    m.T_em_req = in->T_em_req;
    m.w_em = in->w_em_sens;
    m.U_b = in->U_b_sens_a;
    m.T_em = in->T_em_sens;
    m.I_b = in->I_b_sens;
    out->valid = 0u;
    out->alarm = 0u;
    for (j = 0; j < HD_DS4_N_TESTS; j++) {
        out->r[j] = (hd_real)0;
        if (ok) {
            (void)hd_ekf_step(cal, j, &st->ekf[j], &m);
            out->r[j] = st->ekf[j].rf;
            hd_cusum_update(&st->cusum[j], &cal->cusum[j], out->r[j]);
            out->valid |= FBIT(j);
        } else {
            hd_ekf_pause(&st->ekf[j]);
        }
        out->est[j] = st->ekf[j].x;
        out->T[j] = st->cusum[j].T;
        out->Tn[j] = hd_cusum_norm(&st->cusum[j], &cal->cusum[j]);
        if (out->Tn[j] > (hd_real)1) {
            out->alarm |= FBIT(j);
        }
    }
    hd_ds4_signatures(sig);
    out->diag = hd_isolate(sig, HD_DS4_N_TESTS, DS4_FAULTS, out->alarm, &out->diag_status);
    /* a fault is confirmed once diagnosed alone for debounce_n samples; latched */
    single = (out->diag_status == HD_DIAG_CANDIDATES && (out->diag & (out->diag - 1u)) == 0u) ? out->diag : 0u;
    if (single != 0u && single == st->alone_fault) {
        st->alone_n = st->alone_n < COUNT_CAP ? st->alone_n + 1 : COUNT_CAP;
    } else {
        st->alone_n = single != 0u ? 1 : 0;
    }
    st->alone_fault = single;
    if (single != 0u && st->alone_n >= cal->debounce_n) {
        st->dtc |= single;
    }
    out->dtc = st->dtc;
}

int32_t hd_ds4_run(hd_ds4_state *st, const hd_input *in, hd_ds4_output *out, int32_t n)
{
    int32_t i;
    if (st == NULL || in == NULL || out == NULL || n < 0) {
        return HD_ERR_ARG;
    }
    for (i = 0; i < n; i++) {
        hd_ds4_step(st, &in[i], &out[i]);
    }
    return n;
}
