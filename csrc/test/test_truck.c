/* The shared truck equations: sin polynomial, U_oc table, gear parsing, battery root,
 * engine torque and the (4.6) a, b against direct evaluations. */
#include "hd_truck.h"
#include "hd_calib_default.h"
#include "hd_check.h"

int main(void)
{
    const hd_calib *cal = &hd_calib_default;
    int i;
    double worst = 0;
    /* sin: |error| < 6e-8 (double build: the polynomial's own error) + float rounding */
    for (i = -2000; i <= 2000; i++) {
        const double x = 1.5707963267948966 * i / 2000.0;
        const double e = fabs((double)hd_truck_sin((hd_real)x) - sin((double)(hd_real)x));
        worst = e > worst ? e : worst;
    }
    CHECK(worst < 2.5e-7);
    CHECK(hd_truck_sin((hd_real)10) == hd_truck_sin((hd_real)1.5707963267948966)); /* clamped */

    /* U_oc: the table at its breakpoints, linear between, clamped outside */
    for (i = 0; i < HD_UOC_N; i++) {
        CHECK_NEAR(hd_truck_U_oc(cal, cal->U_oc_soc[i]), cal->U_oc[i], 1e-6);
    }
    CHECK_NEAR(hd_truck_U_oc(cal, (hd_real)0.55), 0.5 * (cal->U_oc[6] + cal->U_oc[7]), 1e-5);
    CHECK(hd_truck_U_oc(cal, (hd_real)-1) == cal->U_oc[0]);
    CHECK(hd_truck_U_oc(cal, (hd_real)2) == cal->U_oc[HD_UOC_N - 1]);

    /* the shared EM and battery relations against their equations in double */
    {
        const double Uf = 300.0, w = 120.0, I = 80.0, soc = 0.55;
        const double w_em = cal->u_em * 1.5 * w;
        CHECK_NEAR(hd_truck_w_em(cal, (hd_real)1.5, (hd_real)w), w_em, 1e-4);
        CHECK_NEAR(hd_truck_T_em(cal, (hd_real)Uf, (hd_real)w_em), cal->k_a * (Uf - cal->k_i * w_em) / cal->R_em,
                   1e-6 * cal->k_a * Uf / cal->R_em);                                        /* (2.25)-(2.26) */
        CHECK_NEAR(hd_truck_U_em(cal, (hd_real)I, (hd_real)w_em), I * cal->R_em + w_em * cal->k_i, 1e-4); /* (2.25) */
        CHECK_NEAR(hd_truck_U_b(cal, (hd_real)soc, (hd_real)I),
                   cal->n_cells * 0.5 * (cal->U_oc[6] + cal->U_oc[7]) - cal->n_cells * cal->R_b * I, 1e-3); /* (2.8) */
    }

    /* gear */
    CHECK(hd_truck_gear(0) == 0 && hd_truck_gear(12) == 12 && hd_truck_gear((hd_real)7.0002) == 7);
    CHECK(hd_truck_gear((hd_real)6.5) == -1 && hd_truck_gear(-1) == -1 && hd_truck_gear(13) == -1);
    CHECK(hd_truck_gear((hd_real)NAN) == -1 && hd_truck_gear((hd_real)INFINITY) == -1);
    CHECK(hd_truck_u_gb(cal, 1) == cal->ratios[0] && hd_truck_u_gb(cal, 0) == 0 && hd_truck_u_gb(cal, 13) == 0);

    /* battery: the root solves n R_b I^2 - n U_oc I + P = 0 and is the small one */
    {
        const double P[] = {-60000, -20000, 0, 1000, 33000, 90000};
        for (i = 0; i < 6; i++) {
            hd_real I;
            const double n = cal->n_cells, R = cal->R_b, U = 8.0;
            CHECK(hd_truck_I_b_from_power(cal, (hd_real)U, (hd_real)P[i], &I));
            CHECK_NEAR(n * R * I * I - n * U * I + P[i], 0.0, 1e-3 * (1 + fabs(P[i])));
            CHECK_NEAR(I, (n * U - sqrt(n * U * n * U - 4 * n * R * P[i])) / (2 * n * R), 1e-3 * (1 + fabs(I)));
        }
        {
            hd_real I;
            CHECK(!hd_truck_I_b_from_power(cal, (hd_real)8, (hd_real)1e9, &I) && I == 0); /* beyond the pack */
            CHECK(!hd_truck_I_b_from_power(cal, (hd_real)0, (hd_real)100, &I));
        }
    }

    /* engine torque: T_e = (ice 4 eta/(N pi S B^2) - p_me0f - p_me0g) N S B^2 / 16 */
    {
        const double S = cal->S, B = cal->B, N = cal->N_cyl, w = 150, ice = 30000;
        const double pf = cal->k1 * (cal->k2 + cal->k3 * S * S * w * w) * cal->Pi_bl * cal->sqrt_k4_B;
        const double Te = (ice * 4 * cal->eta_ei / (N * 3.141592653589793 * S * B * B) - pf - cal->p_me0g) * N * S * B * B / 16;
        CHECK_NEAR(hd_truck_T_e(cal, (hd_real)ice, (hd_real)w), Te, 1e-4 * fabs(Te));
        CHECK(hd_truck_fuel_rate(cal, (hd_real)-5, (hd_real)100) == 0);
    }

    /* (4.6) a and b, checked by energy and power rather than by the torque balance they
     * come from: a u_em is the inertia seen at the gearbox output, so a u_em w_gb^2 / 2
     * must be the kinetic energy of the truck and its driveline (locked clutch, J_gb and
     * J_mj turning at u_gb w_gb, (2.45)); and -b u_em w_gb must be the power that
     * accelerates them: what leaves the gearbox, eta (T_mj - T_gb,l) w_mj (2.44), less
     * what drag, brakes, rolling and grade take at the wheels, (T_d + T_b + T_r + T_g) w_w. */
    {
        hd_truck_dyn_in d;
        hd_real a, b;
        int32_t g;
        for (g = 0; g < HD_N_GEARS; g += 3) {
            const double u_gb = cal->ratios[g], m = 39800, w_gb = 30, Te = 1500, Tem = -80, Tb = 300, al = 0.02;
            const double w_w = w_gb / cal->u_f, v = w_w * cal->r_w, w_mj = u_gb * w_gb;
            const double E = 0.5 * m * v * v + 0.5 * (cal->J_gb + cal->J_mj) * w_mj * w_mj;
            const double Tmj = Te + cal->u_em * Tem, Tgbl = cal->T_gbl0 + cal->T_gbl1 * w_mj;
            const double eta = Tmj > Tgbl ? cal->eta_pos : cal->eta_neg;
            const double F_res = 0.5 * cal->rho_air * cal->C_d * cal->A_f * v * v * cal->r_w /* T_d (2.53) */
                                 + Tb + fmin(cal->k_roll_low * w_w, m * cal->g * cal->C_r * cal->r_w)
                                 + m * cal->g * cal->r_w * sin(al);
            const double P = eta * (Tmj - Tgbl) * w_mj - F_res * w_w;
            d.u_gb = (hd_real)u_gb;
            d.m_v = (hd_real)m;
            d.w_gb = (hd_real)w_gb;
            d.w_in = (hd_real)w_mj;
            d.T_e = (hd_real)Te;
            d.T_em = (hd_real)Tem;
            d.T_b = (hd_real)Tb;
            d.sin_alpha = hd_truck_sin((hd_real)al);
            hd_truck_ab(cal, &d, &a, &b);
            CHECK_NEAR(0.5 * (double)a * cal->u_em * w_gb * w_gb, E, 1e-5 * E);
            CHECK_NEAR(-(double)b * cal->u_em * w_gb, P, 1e-4 * fabs(P) + 1.0);
        }
    }
    DONE("test_truck");
}
