/* A synthetic, deterministic drive for the pure-C tests: gears 1..12 in turn with the
 * clutch opened 0.5 s per change, smooth speeds, voltages and torques, and a seeded
 * pseudo-noise. Not a truck (the simulator is in Python): it only makes every test
 * valid for long stretches and exercises re-initialisation and hold-off. */
#ifndef HD_SCENARIO_H
#define HD_SCENARIO_H
#include "hd_runtime.h"
#include <math.h>

static double scen_noise(unsigned int *s)
{
    *s = *s * 1103515245u + 12345u;
    return ((double)(*s >> 8) / 16777216.0) - 0.5;
}

static void scenario(int32_t k, unsigned int *seed, hd_input *in)
{
    const double t = (double)k * 0.0125;
    const double per = 20.0;
    const int gear = 1 + (int)fmod(floor(t / per), 12.0);
    const double in_gear = fmod(t, per);
    const double w_gb = 15.0 + 5.0 * sin(0.05 * t);
    const double u = 11.73 * pow(0.7816, (double)(gear - 1));
    const double U = 150.0 + 60.0 * sin(0.3 * t);
    const double I_em = 100.0 * sin(0.2 * t);
    in->gear = (hd_real)gear;
    in->clutch_ped = (hd_real)(in_gear < 0.5 ? 0.0 : 1.0);
    in->U_em_ctrl = (hd_real)U;
    in->T_em_req = (hd_real)(50.0 * sin(0.2 * t));
    in->ice_ctrl = (hd_real)(9000.0 + 3000.0 * sin(0.1 * t));
    in->T_b_ctrl = (hd_real)(t > 100.0 && t < 110.0 ? 2000.0 : 0.0);
    in->alpha = (hd_real)(0.02 * sin(0.01 * t));
    in->soc_ctrl = (hd_real)(0.55 + 0.05 * sin(0.001 * t));
    in->m_f_r = (hd_real)(0.002 * t);
    in->w_gb_sens = (hd_real)(w_gb + 0.1 * scen_noise(seed));
    in->w_e_sens = (hd_real)(u * w_gb + 0.3 * scen_noise(seed));
    in->w_em_sens = (hd_real)(u * w_gb + 0.3 * scen_noise(seed));
    in->I_b_sens = (hd_real)(I_em * U / 256.0 + scen_noise(seed));
    in->I_em_sens = (hd_real)(I_em + scen_noise(seed));
    in->U_em_sens = (hd_real)(U + scen_noise(seed));
    in->T_em_sens = (hd_real)(0.5 * I_em + scen_noise(seed));
    in->U_b_sens_a = (hd_real)(256.0 - 0.1 * I_em + 0.3 * scen_noise(seed));
    in->U_b_sens_b = (hd_real)(256.0 - 0.1 * I_em + 0.3 * scen_noise(seed));
    in->valid = HD_IN_ALL_VALID;
}

#endif
