/* Chapter 6 observers (hd_ekf.c) and Diagnosis system 4 (hd_ds4.c through the runtime) on a synthetic
 * machine that is the model itself: map lookups, convergence of the matching observer
 * to the true fault, Table 6.1, guards. */
#include "hd_runtime.h"
#include "hd_calib_default.h"
#include "hd_ds4_calib_default.h"
#include "hd_check.h"
#include <string.h>

static double uniform(unsigned int *s)
{
    *s = *s * 1103515245u + 12345u;
    return ((double)((*s >> 8) & 0xFFFFu) / 65535.0) - 0.5;
}

/* The machine with one fault j of size f, as sim/pmsm.py: torque and battery current
 * of sample k (T = the lag state), then the lag state moved on. Noise ~ +-0.5 Nm/A. */
typedef struct {
    double T;      /* delivered torque, the lag state */
    unsigned int seed;
} plant;

static void plant_sample(const hd_ds4_calib *cal, plant *p, int32_t j, double f, double T_req, double w,
                         double U_b, hd_input *in)
{
    const double k0 = (double)cal->k, R0 = (double)cal->R_em, c = (double)cal->c_f;
    const double k = k0 * (1.0 + (j == HD_DS4_OBS_K ? f : 0.0));
    const double R = R0 * (1.0 + (j == HD_DS4_OBS_R ? f : 0.0));
    const double pe = 1.0 + (j == HD_DS4_OBS_PE ? f : 0.0);
    const double U0 = (T_req / k0 + c * w / k0) * R0 + k0 * w;                 /* (6.6) */
    const double dT = k / R * (pe * U0 - k * w) - k0 / R0 * (U0 - k0 * w);     /* (6.5) */
    const double s = p->T + c * w;
    const double Pl = (double)hd_pmsm_loss(&cal->map, (hd_real)p->T, (hd_real)w, (hd_real)U_b) +
                      (R / (k * k) - R0 / (k0 * k0)) * s * s;                  /* (6.8)-(6.9) */
    hd_real lo, hi;
    double Tl;
    memset(in, 0, sizeof *in);
    in->valid = HD_IN_ALL_VALID;
    in->T_em_req = (hd_real)T_req;
    in->w_em_sens = (hd_real)w;
    in->U_b_sens_a = (hd_real)U_b;
    in->U_b_sens_b = (hd_real)U_b;
    in->T_em_sens = (hd_real)(p->T + uniform(&p->seed));
    in->I_b_sens = (hd_real)((p->T * w + Pl) / U_b + uniform(&p->seed));
    hd_pmsm_limits(&cal->map, (hd_real)w, (hd_real)U_b, &lo, &hi);
    Tl = T_req + dT;
    Tl = Tl < (double)lo ? (double)lo : (Tl > (double)hi ? (double)hi : Tl);
    p->T = (double)cal->a_T * p->T + (1.0 - (double)cal->a_T) * Tl;          /* (3.3) */
}

/* An operating point that wanders over torque and speed (period 40 s / 53 s). */
static void op(int32_t k, double *T_req, double *w)
{
    const double t = (double)k * 0.0125;
    const double a = t / 40.0 - (double)(int32_t)(t / 40.0), b = t / 53.0 - (double)(int32_t)(t / 53.0);
    *T_req = -60.0 + 160.0 * (a < 0.5 ? 2.0 * a : 2.0 - 2.0 * a); /* triangle -60 .. 100 Nm */
    *w = 200.0 + 300.0 * (b < 0.5 ? 2.0 * b : 2.0 - 2.0 * b);     /* triangle 200 .. 500 rad/s */
}

static void test_map(const hd_ds4_calib *cal)
{
    const hd_pmsm_map *m = &cal->map;
    hd_real lo, hi;
    /* at a grid point the table value; halfway the mean; beyond the edge clamped */
    const int32_t iu = 2, iw = 5, it = 14;
    const hd_real T = m->T0 + (hd_real)it * m->dT, w = m->w0 + (hd_real)iw * m->dw, U = m->U0 + (hd_real)iu * m->dU;
    const hd_real p0 = m->P_loss[(iu * HD_PMSM_NW + iw) * HD_PMSM_NT + it];
    const hd_real p1 = m->P_loss[(iu * HD_PMSM_NW + iw) * HD_PMSM_NT + it + 1];
    CHECK_NEAR(hd_pmsm_loss(m, T, w, U), p0, 1e-3 * (double)p0);
    CHECK_NEAR(hd_pmsm_loss(m, T + (hd_real)0.5 * m->dT, w, U), 0.5 * ((double)p0 + (double)p1), 1e-3 * (double)p0);
    CHECK_NEAR(hd_pmsm_loss(m, T, -w, U), p0, 1e-3 * (double)p0); /* |w| */
    CHECK_NEAR(hd_pmsm_loss(m, (hd_real)1e6, w, U), hd_pmsm_loss(m, m->T0 + (hd_real)(HD_PMSM_NT - 1) * m->dT, w, U), 1e-3);
    hd_pmsm_limits(m, w, U, &lo, &hi);
    CHECK_NEAR(hi, m->T_max[iu * HD_PMSM_NW + iw], 1e-3);
    CHECK_NEAR(lo, m->T_min[iu * HD_PMSM_NW + iw], 1e-3);
    CHECK(lo <= (hd_real)0 && hi > (hd_real)0);
    /* the maximum torque line moves down with U_b (3.5.2) somewhere in the speed range */
    {
        hd_real lo2, hi2, lo3, hi3;
        hd_pmsm_limits(m, (hd_real)600, m->U0, &lo2, &hi2);
        hd_pmsm_limits(m, (hd_real)600, m->U0 + (hd_real)(HD_PMSM_NU - 1) * m->dU, &lo3, &hi3);
        CHECK(hi2 < hi3);
    }
}

/* Fault j of size f from t = 100 s: observer j converges to f, the others move. */
static void test_converges(const hd_ds4_calib *cal, int32_t j, double f)
{
    hd_state st;
    hd_output out;
    hd_input in;
    plant p = {0.0, 7u};
    double T_req, w, moved[HD_DS4_N_TESTS] = {0, 0, 0};
    int32_t k, i;
    CHECK(hd_init(&st, &hd_calib_default, HD_SYS_DS4) == HD_OK);
    for (k = 0; k < 80 * 700; k++) {
        op(k, &T_req, &w);
        plant_sample(cal, &p, j, k >= 80 * 100 ? f : 0.0, T_req, w, 256.0, &in);
        hd_step(&st, &in, &out);
        CHECK(out.valid == 7u);
        if (k == 80 * 100 - 1) {
            for (i = 0; i < HD_DS4_N_TESTS; i++) {
                CHECK(fabs((double)out.est[i]) < 0.05 * fabs(f)); /* fault-free: near 0 */
                CHECK(out.alarm == 0u);
            }
        }
        if (k > 80 * 400) {
            for (i = 0; i < HD_DS4_N_TESTS; i++) {
                moved[i] += fabs((double)out.r[i]);
            }
        }
    }
    CHECK_NEAR(out.est[j], f, 0.05 * fabs(f)); /* the size, within 5 % */
    for (i = 0; i < HD_DS4_N_TESTS; i++) {
        if (i != j) {
            CHECK(moved[i] > 3.0 * moved[j]); /* a wrong observer keeps moving (6.18) */
        }
    }
}

static void test_table(void)
{
    uint32_t sig[HD_MAX_TESTS], faults;
    int32_t n;
    CHECK(hd_system_info(HD_SYS_DS4, &n, &faults, sig) == HD_OK);
    CHECK(n == 3);
    CHECK(faults == ((1u << HD_F_EM_K) | (1u << HD_F_EM_R) | (1u << HD_F_PE)));
    CHECK(sig[0] == ((1u << HD_F_EM_R) | (1u << HD_F_PE)));
    CHECK(sig[1] == ((1u << HD_F_EM_K) | (1u << HD_F_PE)));
    CHECK(sig[2] == ((1u << HD_F_EM_K) | (1u << HD_F_EM_R)));
}

static void test_guards(const hd_ds4_calib *cal)
{
    hd_state st;
    hd_output out;
    hd_input in;
    plant p = {0.0, 3u};
    int32_t k, i;
    const hd_real bad[4] = {(hd_real)NAN, (hd_real)INFINITY, (hd_real)1e9, (hd_real)0};
    {
        static hd_ds4_calib c2; /* test-only: too big for a small stack */
        hd_calib cc = hd_calib_default;
        c2 = *cal;
        c2.R_T = (hd_real)0;
        CHECK(hd_ds4_calib_check(&c2) == HD_ERR_CALIB);
        cc.ds4 = &c2;
        CHECK(hd_init(&st, &cc, HD_SYS_DS4) == HD_ERR_CALIB);
        c2 = *cal;
        c2.skew_c = (hd_real)-1; /* a timing error is an rms: >= 0 */
        CHECK(hd_ds4_calib_check(&c2) == HD_ERR_CALIB);
        c2 = *cal;
        c2.skew_s = (hd_real)NAN;
        CHECK(hd_ds4_calib_check(&c2) == HD_ERR_CALIB);
        c2 = *cal;
        c2.map.P_loss[17] = (hd_real)NAN;
        CHECK(hd_init(&st, &cc, HD_SYS_DS4) == HD_ERR_CALIB);
        cc.ds4 = NULL; /* no map: DS4's tests are invalid, never alarm */
        CHECK(hd_init(&st, &cc, HD_SYS_DS4) == HD_OK);
        plant_sample(cal, &p, 0, 0.0, 50.0, 300.0, 256.0, &in);
        hd_step(&st, &in, &out);
        CHECK(out.valid == 0u);
    }
    CHECK(hd_init(&st, &hd_calib_default, HD_SYS_DS4) == HD_OK);
    for (k = 0; k < 4000; k++) {
        plant_sample(cal, &p, 0, 0.0, 50.0, 300.0, 256.0, &in);
        if (k % 7 == 3) {
            in.I_b_sens = bad[(k / 7) % 4 == 3 ? 0 : (k / 7) % 4];
        }
        if (k % 11 == 5) {
            in.w_em_sens = (hd_real)1; /* below w_min */
        }
        if (k % 13 == 6) {
            in.U_b_sens_a = (hd_real)10; /* below U_b_min */
        }
        if (k % 17 == 8) {
            in.valid &= ~(1u << HD_IN_T_EM_SENS);
        }
        hd_step(&st, &in, &out);
        for (i = 0; i < HD_DS4_N_TESTS; i++) {
            CHECK(isfinite((double)out.r[i]) && isfinite((double)out.est[i]) &&
                  isfinite((double)out.Tn[i]));
        }
        if (k % 7 == 3 || k % 11 == 5 || k % 13 == 6 || k % 17 == 8) {
            CHECK(out.valid == 0u);
        }
    }
    CHECK(out.alarm == 0u && out.dtc == 0u);
    CHECK(fabs((double)out.est[0]) < 1e-3);
    {
        hd_ekf e[3];
        hd_ds4_meas m;
        uint8_t v = 1u;
        hd_real r[3], x[3];
        CHECK(hd_ds4_observers_run(cal, NULL, &m, &v, r, x, 1) == HD_ERR_ARG);
        CHECK(hd_ds4_observers_run(cal, e, &m, &v, r, x, -1) == HD_ERR_ARG);
    }
}

int main(void)
{
    const hd_ds4_calib *cal = &hd_ds4_calib_default;
    CHECK(hd_ds4_calib_check(cal) == HD_OK);
    CHECK(hd_calib_default.ds4 == cal);
    test_map(cal);
    test_table();
    test_converges(cal, HD_DS4_OBS_K, -0.03);
    test_converges(cal, HD_DS4_OBS_R, -0.03);
    test_converges(cal, HD_DS4_OBS_PE, -0.01);
    test_guards(cal);
    DONE("test_ekf");
}
