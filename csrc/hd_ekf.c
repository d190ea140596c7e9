/* Chapter 6: map-based PMSM model (6.15)-(6.17) and the one-state EKFs (6.19)-(6.29). */
#include "hd_ekf.h"
#include "hd_math.h"

/* Index i in 0..n-2 and fraction f in [0, 1] of x on a uniform grid, clamped. */
static int32_t grid_cell(hd_real x, hd_real x0, hd_real dx, int32_t n, hd_real *f)
{
    const hd_real u = (x - x0) / dx;
    const int32_t last = n - 1;
    int32_t i;
    hd_real fl;
    if (!(u > (hd_real)0)) { /* also NaN: the caller guards, this keeps the index sane */
        *f = (hd_real)0;
        return 0;
    }
    if (u >= (hd_real)last) {
        *f = (hd_real)1;
        return n - 2;
    }
    i = (int32_t)u;  /* 0 < u < n - 1: truncation is floor(u), exactly */
    fl = (hd_real)i; /* and exact back in hd_real */
    *f = u - fl;
    return i;
}

/* P_map at torque T in the (w, U_b) cell whose first entry is P_loss[base] (base =
 * (iu NW + iw) NT) with fractions fw, fu: trilinear, two bilinear planes in (T, w), then
 * U_b. */
static hd_real loss_in_cell(const hd_pmsm_map *m, hd_real T, int32_t base, hd_real fw, hd_real fu)
{
    hd_real ft;
    const int32_t it = grid_cell(T, m->T0, m->dT, HD_PMSM_NT, &ft);
    const hd_real *p = &m->P_loss[base + it];                   /* U_b plane iu */
    const hd_real *q = &p[HD_PMSM_NW * HD_PMSM_NT];             /* U_b plane iu + 1 */
    const hd_real a0 = p[0] + ft * (p[1] - p[0]);
    const hd_real b0 = p[HD_PMSM_NT] + ft * (p[HD_PMSM_NT + 1] - p[HD_PMSM_NT]);
    const hd_real acc0 = a0 + fw * (b0 - a0);
    const hd_real a1 = q[0] + ft * (q[1] - q[0]);
    const hd_real b1 = q[HD_PMSM_NT] + ft * (q[HD_PMSM_NT + 1] - q[HD_PMSM_NT]);
    const hd_real acc1 = a1 + fw * (b1 - a1);
    return acc0 + fu * (acc1 - acc0);
}

hd_real hd_pmsm_loss(const hd_pmsm_map *m, hd_real T, hd_real w, hd_real U_b)
{
    hd_real fw, fu;
    const int32_t iw = grid_cell(hd_fabs(w), m->w0, m->dw, HD_PMSM_NW, &fw);
    const int32_t iu = grid_cell(U_b, m->U0, m->dU, HD_PMSM_NU, &fu);
    return loss_in_cell(m, T, (iu * HD_PMSM_NW + iw) * HD_PMSM_NT, fw, fu);
}

static hd_real bilinear(const hd_real *tab, int32_t iw, hd_real fw, int32_t iu, hd_real fu)
{
    const hd_real *p0 = &tab[iu * HD_PMSM_NW + iw];
    const hd_real *p1 = &tab[(iu + 1) * HD_PMSM_NW + iw];
    const hd_real a = p0[0] + fw * (p0[1] - p0[0]);
    const hd_real b = p1[0] + fw * (p1[1] - p1[0]);
    return a + fu * (b - a);
}

void hd_pmsm_limits(const hd_pmsm_map *m, hd_real w, hd_real U_b, hd_real *T_min, hd_real *T_max)
{
    hd_real fw, fu;
    const int32_t iw = grid_cell(hd_fabs(w), m->w0, m->dw, HD_PMSM_NW, &fw);
    const int32_t iu = grid_cell(U_b, m->U0, m->dU, HD_PMSM_NU, &fu);
    *T_min = bilinear(m->T_min, iw, fw, iu, fu);
    *T_max = bilinear(m->T_max, iw, fw, iu, fu);
}

/* The machine's parameters when observer j's fault is x (the other two zero) (6.2). */
typedef struct {
    hd_real k, R, pe;
} machine;

static void machine_of(const hd_ds4_calib *cal, int32_t j, hd_real x, machine *e)
{
    e->k = cal->k * ((hd_real)1 + (j == HD_DS4_OBS_K ? x : (hd_real)0));     /* (6.2a) */
    e->R = cal->R_em * ((hd_real)1 + (j == HD_DS4_OBS_R ? x : (hd_real)0));  /* (6.2b) */
    e->pe = (hd_real)1 + (j == HD_DS4_OBS_PE ? x : (hd_real)0);              /* (6.2c) */
}

/* T_lim of (6.4)-(6.6), (3.2) for machine e at the sample: U0 = U_ctrl (6.6) and
 * c = T_req - k0/R0 (U_ctrl - k0 w) are the same for every e (smp). */
static hd_real torque_lim(const machine *e, const hd_ds4_sample *smp)
{
    return hd_clamp(smp->c + e->k / e->R * (e->pe * smp->U0 - e->k * smp->m.w_em), smp->m.T_min,
                    smp->m.T_max); /* (6.5), (3.2) */
}

/* R/k^2 - R0/k0^2 of machine e, the factor of (6.9). */
static hd_real loss_gain(const machine *e, const hd_ds4_sample *smp)
{
    return e->R / (e->k * e->k) - smp->g0;
}

/* P_em,e of (6.15) at delivered torque T for a machine of (6.9) factor dg (loss_gain)
 * (3.4)-(3.5), (6.8)-(6.9). Few arguments on purpose: all of them fit in registers, so
 * the step's stack stays static. */
static hd_real power_el(const hd_pmsm_map *map, const hd_ds4_sample *smp, hd_real dg, hd_real T)
{
    const hd_real s = T + smp->cw;
    const hd_real dP = dg * s * s; /* (6.9) */
    return T * smp->m.w_em + loss_in_cell(map, T, smp->base, smp->fw, smp->fu) + dP;
}

/* *smp from m, its limits taken as they are. */
static void sample_fill(const hd_ds4_calib *cal, const hd_ds4_meas *m, hd_ds4_sample *smp)
{
    const hd_real k0 = cal->k, R0 = cal->R_em, w = m->w_em;
    smp->m = *m;
    smp->cw = cal->c_f * w;
    smp->U0 = (m->T_em_req / k0 + smp->cw / k0) * R0 + k0 * w; /* (6.6) */
    smp->c = m->T_em_req - k0 / R0 * (smp->U0 - k0 * w);       /* (6.5) */
    smp->g0 = R0 / (k0 * k0);
    smp->iw = grid_cell(hd_fabs(w), cal->map.w0, cal->map.dw, HD_PMSM_NW, &smp->fw);
    smp->iu = grid_cell(m->U_b, cal->map.U0, cal->map.dU, HD_PMSM_NU, &smp->fu);
    smp->base = (smp->iu * HD_PMSM_NW + smp->iw) * HD_PMSM_NT;
}

void hd_ds4_sample_of(const hd_ds4_calib *cal, const hd_ds4_meas *m, hd_ds4_sample *smp)
{
    sample_fill(cal, m, smp);
    smp->m.T_min = bilinear(cal->map.T_min, smp->iw, smp->fw, smp->iu, smp->fu); /* (3.2) */
    smp->m.T_max = bilinear(cal->map.T_max, smp->iw, smp->fw, smp->iu, smp->fu);
}

int32_t hd_ds4_calib_check(const hd_ds4_calib *cal)
{
    int32_t j, i;
    bool ok = cal != NULL;
    if (ok) {
        ok = cal->k > (hd_real)0 && cal->R_em > (hd_real)0 && cal->c_f >= (hd_real)0 &&
             cal->a_T >= (hd_real)0 && cal->a_T < (hd_real)1 && cal->eps > (hd_real)0 &&
             cal->U_b_min > (hd_real)0 && cal->w_min >= (hd_real)0 && cal->a_r >= (hd_real)0 &&
             cal->a_r < (hd_real)1 && cal->x_lim > (hd_real)0 && cal->x_lim < (hd_real)1 &&
             cal->P_max > (hd_real)0 && cal->R_T > (hd_real)0 && cal->R_I > (hd_real)0 &&
             cal->skew_c >= (hd_real)0 && cal->skew_c <= (hd_real)4 && cal->skew_s >= (hd_real)0 &&
             cal->skew_s <= (hd_real)4 &&
             cal->map.dT > (hd_real)0 && cal->map.dw > (hd_real)0 && cal->map.dU > (hd_real)0;
        for (j = 0; ok && j < HD_DS4_N_TESTS; j++) {
            ok = cal->P0[j] > (hd_real)0 && cal->P0[j] <= cal->P_max && cal->Q[j] >= (hd_real)0;
        }
        for (i = 0; ok && i < HD_PMSM_NU * HD_PMSM_NW; i++) {
            ok = hd_isfinite(cal->map.T_max[i]) && hd_isfinite(cal->map.T_min[i]) &&
                 cal->map.T_min[i] <= cal->map.T_max[i];
        }
        for (i = 0; ok && i < HD_PMSM_NU * HD_PMSM_NW * HD_PMSM_NT; i++) {
            ok = hd_isfinite(cal->map.P_loss[i]);
        }
    }
    return ok ? HD_OK : HD_ERR_CALIB;
}

void hd_ekf_reset(const hd_ds4_calib *cal, int32_t j, hd_ekf *e)
{
    e->x = (hd_real)0;
    e->P = cal->P0[j];
    e->s = (hd_real)0;
    e->ds = (hd_real)0;
    e->rf = (hd_real)0;
    e->live = false;
}

void hd_ekf_pause(hd_ekf *e) { e->live = false; }

hd_real hd_ekf_step(const hd_ds4_calib *cal, int32_t j, hd_ekf *e, const hd_ds4_meas *m)
{
    hd_ds4_sample smp;
    sample_fill(cal, m, &smp);
    return hd_ekf_step_at(cal, j, e, &smp);
}

hd_real hd_ekf_step_at(const hd_ds4_calib *cal, int32_t j, hd_ekf *e, const hd_ds4_sample *smp)
{
    const hd_ds4_meas *m = &smp->m;
    const hd_real h = (hd_real)0.5 * cal->eps;
    machine mc, mp, mm;
    hd_real dTl, dg, H1, H2, S11, S12, S22, det, K1, K2, e1, e2, x_new, r, P, Tl, v1, v2, c2, s2;
    machine_of(cal, j, e->x, &mc);
    machine_of(cal, j, e->x + h, &mp);
    machine_of(cal, j, e->x - h, &mm);
    if (!e->live) { /* (re)start: the lag state from the measured torque */
        e->s = m->T_em;
        e->ds = (torque_lim(&mp, smp) - torque_lim(&mm, smp)) / cal->eps; /* (6.26) */
        e->live = true;
    }
    /* y^ = h(x1, G(x1, u), u) (6.17) with the lagged torque; H = dh/dx1 (6.24)-(6.26) */
    e1 = m->T_em - e->s;
    H1 = e->ds;
    /* Departure: the inputs' timing as measurement noise. Through a bus the request
     * and the two sensors come from different senders, each read at its own instant
     * (docs/ch6.md "Through the bus"): a timing error of d samples moves the torque
     * residual by d v1, v1 = the lagged torque's change over this sample, (T_lim - s)
     * (1 - a_T), and the current by g d v1, g = d(P_em,e/U_b)/dT. Zero while the
     * torque is steady. skew_c: the request against the sensors, common to both
     * outputs (rank one); skew_s: one sensor against the other, each its own. */
    c2 = cal->skew_c * cal->skew_c;
    s2 = cal->skew_s * cal->skew_s;
    v1 = (torque_lim(&mc, smp) - e->s) * ((hd_real)1 - cal->a_T);
    dg = loss_gain(&mc, smp);
    e2 = m->I_b - power_el(&cal->map, smp, dg, e->s) / m->U_b;
    H2 = (power_el(&cal->map, smp, loss_gain(&mp, smp), e->s + h * e->ds) -
          power_el(&cal->map, smp, loss_gain(&mm, smp), e->s - h * e->ds)) /
         (cal->eps * m->U_b);
    v2 = v1 * (power_el(&cal->map, smp, dg, e->s + (hd_real)1) - power_el(&cal->map, smp, dg, e->s - (hd_real)1)) /
         ((hd_real)2 * m->U_b);
    S11 = H1 * H1 * e->P + cal->R_T + (c2 + s2) * v1 * v1;
    S12 = H1 * H2 * e->P + c2 * v1 * v2;
    S22 = H2 * H2 * e->P + cal->R_I + (c2 + s2) * v2 * v2;
    /* K = P H^T (H P H^T + R)^-1 (6.22, with the inverse), 2x2 inverse in closed form;
     * det >= R_T R_I > 0: S is a positive definite R plus positive semidefinite terms */
    det = S11 * S22 - S12 * S12;
    K1 = e->P * (H1 * S22 - H2 * S12) / det;
    K2 = e->P * (H2 * S11 - H1 * S12) / det;
    /* x1 = x1 + K (y - y^) (6.21); r = the change of the estimate (6.29) */
    x_new = hd_clamp(e->x + K1 * e1 + K2 * e2, -cal->x_lim, cal->x_lim);
    if (!hd_isfinite(x_new)) {
        x_new = e->x; /* unreachable with finite inputs; keeps the state sane */
    }
    r = x_new - e->x;
    e->x = x_new;
    e->rf = cal->a_r * e->rf + ((hd_real)1 - cal->a_r) * r;
    /* P = (1 - K H) P (6.23), then P = P + Q (6.28); x1 kept (6.27) */
    P = ((hd_real)1 - K1 * H1 - K2 * H2) * e->P + cal->Q[j];
    e->P = hd_clamp(hd_isfinite(P) ? P : cal->P_max, (hd_real)1e-12, cal->P_max);
    /* the lag (3.3) of T_lim at the updated estimate, and its sensitivity */
    machine_of(cal, j, e->x, &mc);
    machine_of(cal, j, e->x + h, &mp);
    machine_of(cal, j, e->x - h, &mm);
    Tl = torque_lim(&mc, smp);
    dTl = (torque_lim(&mp, smp) - torque_lim(&mm, smp)) / cal->eps;
    e->s = cal->a_T * e->s + ((hd_real)1 - cal->a_T) * Tl;
    e->ds = cal->a_T * e->ds + ((hd_real)1 - cal->a_T) * dTl;
    return r;
}

int32_t hd_ds4_observers_run(const hd_ds4_calib *cal, hd_ekf *ekf, const hd_ds4_meas *m,
                             const uint8_t *valid, hd_real *r, hd_real *x, int32_t n)
{
    int32_t i, j;
    if (cal == NULL || ekf == NULL || m == NULL || valid == NULL || r == NULL || x == NULL || n < 0) {
        return HD_ERR_ARG;
    }
    for (i = 0; i < n; i++) {
        const hd_ds4_meas *mi = &m[i];
        hd_ds4_sample smp;
        const bool ok = valid[i] != 0u && hd_isfinite(mi->T_em_req) && hd_isfinite(mi->w_em) &&
                        hd_isfinite(mi->U_b) && hd_isfinite(mi->T_em) && hd_isfinite(mi->I_b) &&
                        mi->U_b >= cal->U_b_min && hd_fabs(mi->w_em) >= cal->w_min;
        if (ok) {
            hd_ds4_sample_of(cal, mi, &smp); /* the limits and map cells, once for the three */
        }
        for (j = 0; j < HD_DS4_N_TESTS; j++) {
            if (ok) {
                (void)hd_ekf_step_at(cal, j, &ekf[j], &smp);
                r[3 * i + j] = ekf[j].rf;
            } else {
                hd_ekf_pause(&ekf[j]);
                r[3 * i + j] = (hd_real)0;
            }
            x[3 * i + j] = ekf[j].x;
        }
    }
    return n;
}
