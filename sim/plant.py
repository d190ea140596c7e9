"""The truck plant and its controllers in one fixed-step loop (docs/model.md).

At sample k the loop publishes everything it knows at t_k = k Ts, then integrates the
states to k+1 (forward Euler for speeds, SoC, fuel, distance and the PI integrator;
exact ZOH lags for the filters). The loop is plain Python float arithmetic over local
variables, for speed: the component equations are inlined here, each block under its
thesis equation number; the EMS (ems.py) and the electric machine (machines.py) are
closures built before the loop.

Plant details where the thesis is silent (docs/sim.md lists them all):
- synchroniser: at a gear change the gearbox input shaft (J_gb + J_em u_em^2 + J_c,
  clutch open) is brought to the new gear's speed by an inelastic, momentum-conserving
  impulse against the vehicle; the lost kinetic energy is the synchroniser loss;
- clutch lock: when a slipping clutch's slip changes sign within a step (or is below
  slip_lock with the pedal up) engine and driveline merge, momentum conserved;
- brakes hold the vehicle at standstill (stiction up to T_b), instead of pushing it
  backwards as chassis_simple4 would (2.12.2 notes the problem);
- neutral: the input shaft spins free with the clutch disc and rotor, no gearbox loss.
"""

from __future__ import annotations

import math
from array import array
from bisect import bisect_right

from .ems import make_ems
from .machines import make_machine

# energy ledger (J), keys in the order docs/sim.md explains them
LEDGER = (
    "fuel", "battery_chem",  # in
    "engine_indicated", "engine_friction", "em_copper", "em_k", "battery_R", "pe_limit",
    "gearbox_idle", "gearbox_eta", "clutch_slip", "clutch_lock", "synchroniser",
    "drag", "rolling", "grade", "brakes", "kinetic_change", "battery_chem_abs",
)


def _interp_table(xs, ys):
    """Piecewise-linear y(x) clamped at the ends, over Python lists (no numpy scalars)."""
    xs = [float(x) for x in xs]
    ys = [float(y) for y in ys]
    n = len(xs)
    slopes = [(ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i]) for i in range(n - 1)]
    return xs, ys, slopes


def run(vref, sin_a, fault_events, nz_we, nz_wem, nz_ib, p, substeps):
    """Simulate len(vref) samples. ``fault_events``: sorted [(k, name, size)] onsets.

    Returns (columns: dict of lists, ledger: dict of energies in J).
    """
    n = len(vref)
    Ts = float(p["timing"]["Ts"])
    N = int(substeps)
    dt = Ts / N

    env, drv, eng, bat = p["environment"], p["driver"], p["engine"], p["battery"]
    cl, gb, ch = p["clutch"], p["gearbox"], p["chassis"]
    g = float(env["g"])

    # --- driver (2.1)-(2.5), A.1, Table 3.1
    Kp, Ki = float(drv["Kp"]), float(drv["Ki"])
    anti_windup = bool(drv["anti_windup"])
    eps = float(drv["eps_takeoff"])
    up = [float(x) for x in drv["gear_up_speed"]]
    down = [float(x) for x in drv["gear_down_speed"]]
    n_gears = len(up)
    nD = max(1, int(round(float(drv["clutch_press_time"]) / Ts)))
    T_r_max = float(drv["T_r_max"])
    Tmax_w, Tmax_T, Tmax_s = _interp_table(eng["T_max_w"], eng["T_max"])
    Tmax_n = len(Tmax_w)

    # --- EMS (A.2) and its filters (3.18)
    ems = make_ems(p)
    a_c = math.exp(-Ts / float(p["ems"]["tau_ctrl"]))
    b_c = 1.0 - a_c

    # --- engine (2.34)-(2.37), A.3.2
    N_cyl, S, B = float(eng["N_cyl"]), float(eng["S"]), float(eng["B"])
    eta_ei = float(eng["eta_ei"])
    pf_c = float(eng["k1"]) * float(eng["Pi_bl"]) * math.sqrt(float(eng["k4"]) / B)
    pf0 = pf_c * float(eng["k2"])  # p_me0,f = pf0 + pf2 w^2 (2.37)
    pf2 = pf_c * float(eng["k3"]) * S * S
    pg = float(eng["p_me0g"])
    c16 = 16.0 / (S * B * B * N_cyl)
    c_ice = N_cyl * math.pi * S * B * B / (4.0 * eta_ei)
    ce1 = 4.0 * eta_ei / (N_cyl * math.pi * S * B * B) * N_cyl * S * B * B / 16.0
    ce2 = N_cyl * S * B * B / 16.0
    c_fuel_pow = 1.0 / (4.0 * math.pi)  # fuel power = ice w_e / (4 pi) (2.29) x q_LHV
    q_LHV = float(eng["q_LHV"])
    J_e = float(eng["J_e"])
    w_idle, K_idle = float(eng["w_idle"]), float(eng["K_idle"])

    # --- battery (2.8)-(2.9), A.3.3
    soc_x, soc_y, soc_s = _interp_table(bat["U_oc_soc"], bat["U_oc"])
    soc_n = len(soc_x)
    n_cells0 = int(bat["n_cells"])
    R_cell = float(bat["R_b"])
    Q_b = float(bat["Q_b"])

    # --- electric machine
    machine = make_machine(p)
    em_ctrl = machine.controller()
    u_em = machine.u_em

    # --- clutch, joint, gearbox, chassis
    T_c_max = float(cl["T_c_max"])
    ped_eng = float(cl["ped_engaged"])
    slip_lock = float(cl["slip_lock"])
    J_in = float(gb["J_gb"]) + machine.J_em * u_em * u_em + float(cl["J_c"])  # input shaft
    J_lock = J_in + J_e  # (J_gb + J_mj), J_mj = J_em u_em^2 + J_c + J_e (A.3.7)
    ratio = [1.0] + [float(x) for x in gb["ratios"]]  # ratio[0] = 1: EMS's Gr in neutral
    eta_pos, eta_neg = float(gb["eta_pos"]), float(gb["eta_neg"])
    gbl0, gbl1 = float(gb["T_gbl0"]), float(gb["T_gbl1"])
    m_v0, r_w = float(ch["m_v0"]), float(ch["r_w"])
    r2 = r_w * r_w
    u_f = float(ch["u_f"])
    c_drag = 0.5 * float(env["rho_air"]) * float(ch["C_d"]) * float(ch["A_f"]) * r_w ** 3
    k_roll = float(ch["k_roll_low"])
    gCr_r = g * float(ch["C_r"]) * r_w
    g_r = g * r_w

    # --- faults: parameter values held in locals, rebuilt at each onset
    f_now = {"f_em_ka": 0.0, "f_em_R": 0.0, "f_pe": 0.0, "f_b_sc": 0.0, "f_em_k": 0.0}
    events = [e for e in fault_events if e[1] in f_now]
    ev_i = 0
    k_ev = events[0][0] if events else -1
    em_step = machine.plant(0.0, 0.0, 0.0, dt)
    n_c = n_cells0

    # --- initial state: at v_ref[0], in the gear Table 3.1 gives, clutch locked,
    # controllers in the steady state of the road load (no start transient)
    v0 = float(vref[0])
    gear = 0
    if v0 > eps:
        gear = 1
        while gear < n_gears and v0 > up[gear]:
            gear += 1
    w_w = v0 / r_w
    if gear:
        w_mj = ratio[gear] * u_f * w_w
    else:
        w_mj = w_idle
    w_e = w_mj
    soc = float(bat["SoC_0"])
    soc_ctrl = soc
    m_f_r = 0.0
    s_dist = 0.0
    I_pi = 0.0
    Ter = Temr = Tbc = 0.0
    if gear:
        T_load = (c_drag * w_w * w_w + min(k_roll * w_w, m_v0 * gCr_r)
                  + m_v0 * g_r * float(sin_a[0])) / (u_f * ratio[gear] * eta_pos) + gbl0 + gbl1 * w_mj
        i = min(max(bisect_right(Tmax_w, w_e) - 1, 0), Tmax_n - 2)
        Tm = Tmax_T[i] + Tmax_s[i] * (w_e - Tmax_w[i])
        if T_load > 0 and Tm > 0:
            u0 = min(T_load / Tm, 1.0)
            I_pi = u0 / Ki
            Ter, Temr, _ = ems(u0 * Tm, soc_ctrl, gear, True, ratio[gear])
    x_em = machine.initial_state(Temr, u_em * w_mj)
    k_chg = -nD  # no gear change within the last Delta: clutch pedal up at start

    # --- outputs, preallocated as C doubles (8 B a value; a list of floats takes 32 B,
    # which on a 10 h drive is 2.5 GB for the outputs alone)
    z = array("d", bytes(8 * n))
    o_v, o_gear, o_soc, o_we, o_wmj, o_wem, o_ww = (z[:], array("q", bytes(8 * n)), z[:], z[:], z[:],
                                                    z[:], z[:])
    o_Te, o_Tc, o_Tmj, o_Tgb, o_Tem, o_Iem, o_Uem, o_Uemf = z[:], z[:], z[:], z[:], z[:], z[:], z[:], z[:]
    o_Ib, o_Ub, o_ped, o_Uc, o_Temr, o_Ter, o_ice, o_Tbc = z[:], z[:], z[:], z[:], z[:], z[:], z[:], z[:]
    o_socc, o_mfr, o_Treq, o_s = z[:], z[:], z[:], z[:]

    E_fuel = E_chem = E_chem_abs = E_fric = E_cu = E_k = E_R = E_pel = 0.0
    E_gbi = E_gbe = E_slip = E_lock = E_sync = E_drag = E_roll = E_grade = E_brake = 0.0

    def e_kin(m_v, w_w, w_mj, w_e):
        return 0.5 * (m_v * r2 * w_w * w_w + J_in * w_mj * w_mj + J_e * w_e * w_e)

    E_kin0 = e_kin(m_v0, w_w, w_mj, w_e)
    i = min(max(bisect_right(soc_x, soc) - 1, 0), soc_n - 2)
    U_b = n_c * (soc_y[i] + soc_s[i] * (soc - soc_x[i]))  # open-circuit voltage before the first step
    sqrt = math.sqrt

    for k in range(n):
        if k == k_ev:  # fault onsets at this sample (4.3)
            while ev_i < len(events) and events[ev_i][0] == k:
                f_now[events[ev_i][1]] = events[ev_i][2]
                ev_i += 1
            k_ev = events[ev_i][0] if ev_i < len(events) else -1
            em_step = machine.plant(f_now["f_em_ka"], f_now["f_em_R"], f_now["f_pe"], dt, f_now["f_em_k"])
            n_c = int(round((1.0 + f_now["f_b_sc"]) * n_cells0))  # (4.3d)
        vr = vref[k]
        sa = sin_a[k]
        m_v = m_v0 - m_f_r  # (2.30), A.3.9

        # --- gear, Table 3.1: v compared, except v_ref in first gear; one change per sample
        v = r_w * w_w
        g_old = gear
        if gear == 0:
            if vr > eps:
                gear = 1
        elif gear == 1:
            if v > up[1]:
                gear = 2
            elif vr <= eps and v < down[1]:
                gear = 0
        elif gear < n_gears and v > up[gear]:
            gear += 1
        elif v < down[gear - 1]:
            gear -= 1
        if gear != g_old:
            k_chg = k
            if gear:  # synchroniser: input shaft to the new gear's speed (plant detail)
                G = ratio[gear] * u_f
                M = m_v * r2
                E0 = 0.5 * (M * w_w * w_w + J_in * w_mj * w_mj)
                H = (G * w_w - w_mj) / (1.0 / J_in + G * G / M)
                w_w -= G * H / M
                w_mj = G * w_w
                E_sync += E0 - 0.5 * (M * w_w * w_w + J_in * w_mj * w_mj)
        # clutch pedal (2.5): pressed for Delta after a gear change
        ped = 0.0 if k - k_chg < nD else 1.0
        u_gb = ratio[gear]
        G = u_gb * u_f
        slip = w_e - w_mj
        locked = ped >= ped_eng and -slip_lock < slip < slip_lock  # (2.39)-(2.41)
        if locked and slip != 0.0:  # engage: merge engine and driveline
            J_dl = J_in + (m_v * r2 / (G * G) if gear else 0.0)
            E0 = 0.5 * (J_e * w_e * w_e + J_dl * w_mj * w_mj)
            w_mj = (J_e * w_e + J_dl * w_mj) / (J_e + J_dl)
            E_lock += E0 - 0.5 * (J_e + J_dl) * w_mj * w_mj
            w_e = w_mj
            if gear:
                w_w = w_mj / G

        # --- driver PI (2.1), A.1, with anti-windup (docs/model.md)
        v = r_w * w_w
        e = vr - v
        u = Kp * e + Ki * I_pi
        if vr <= eps:
            # the cycle says stand: hold the brake (thesis silent; else a truck that
            # stops on a grade rolls back, the PI seeing no error at v = 0)
            u = -1.0
            I_pi = 0.0
        elif u >= 1.0:
            u = 1.0
            if not (anti_windup and e > 0):
                I_pi += Ts * e
        elif u < -1.0:
            u = -1.0
            if not (anti_windup and e < 0):
                I_pi += Ts * e
        else:
            I_pi += Ts * e
        # T_req = T_t - T_r (A.1), full-load curve T_e,max(w_e)
        if u > 0.0:
            i = bisect_right(Tmax_w, w_e) - 1
            if i < 0:
                Tm = Tmax_T[0]
            elif i >= Tmax_n - 1:
                Tm = Tmax_T[-1]
            else:
                Tm = Tmax_T[i] + Tmax_s[i] * (w_e - Tmax_w[i])
            T_req = u * Tm
        else:
            T_req = u * T_r_max / (ratio[gear] * u_f)  # pedal -> brake torque at the wheels

        # --- EMS (A.2): connected = clutch engaged and a gear selected (THESIS_MAP)
        Tice, Tem1, Tbrake = ems(T_req, soc_ctrl, gear, ped >= ped_eng and gear != 0, u_gb)
        Tb1 = -Tbrake * u_f  # brake torque at the wheels, >= 0
        # published requests are the filter states at k (3.18)
        o_Ter[k] = Ter
        o_Temr[k] = Temr
        o_Tbc[k] = Tbc
        T_b = Tbc
        Ter_n = a_c * Ter + b_c * Tice
        Temr_n = a_c * Temr + b_c * Tem1
        Tbc = a_c * Tbc + b_c * Tb1

        # --- local controllers: engine (A.3.2) with the idle governor, EM (A.3.4)
        w_e_s = w_e + nz_we[k]
        w_em_s = u_em * w_mj + nz_wem[k]
        Tq = Ter
        if not (locked and gear):
            # speed governor while the engine is not driving the wheels (thesis silent):
            # idle in neutral, the joint's speed during a shift (rev matching), never
            # below idle
            w_t = w_em_s / u_em if gear else w_idle
            if w_t < w_idle:
                w_t = w_idle
            Tq = K_idle * (w_t - w_e_s)
        ice = (Tq * c16 + pf0 + pf2 * w_e_s * w_e_s + pg) * c_ice
        if ice < 0.0:
            ice = 0.0  # an injector cannot take fuel out
        Uc = em_ctrl(Temr, w_em_s)
        Temr_k = Temr  # the request of this sample (the map machine's input, Fig 6.2)
        Ter = Ter_n
        Temr = Temr_n

        o_v[k] = v
        o_gear[k] = gear
        o_ped[k] = ped
        o_Treq[k] = T_req
        o_ice[k] = ice
        o_Uc[k] = Uc
        o_socc[k] = soc_ctrl

        for j in range(N):
            # electric machine (2.22)-(2.26), battery root (docs/model.md)
            w_em = u_em * w_mj
            x_n, U_em, I_em, T_em, P_el, P_cu, P_k = em_step(x_em, Uc, w_em, U_b, Temr_k)
            i = bisect_right(soc_x, soc) - 1
            if i < 0:
                Uoc = soc_y[0]
            elif i >= soc_n - 1:
                Uoc = soc_y[-1]
            else:
                Uoc = soc_y[i] + soc_s[i] * (soc - soc_x[i])
            nU = n_c * Uoc
            nR = n_c * R_cell
            D = nU * nU - 4.0 * nR * P_el
            if D >= 0.0:
                I_b = 2.0 * P_el / (nU + sqrt(D))  # the root -> P/(n U_oc) as R_b -> 0
                U_b = nU - nR * I_b
            else:  # more than the pack can give: limited (never reached at 33 kW)
                I_b = nU / (2.0 * nR)
                U_b = nU - nR * I_b
                E_pel += (P_el - I_b * U_b)
            # engine (A.3.2)
            T_e = ice * ce1 - (pf0 + pg + pf2 * w_e * w_e) * ce2
            P_f = ice * w_e * c_fuel_pow
            if P_f < 0.0:
                P_f = 0.0
            # mechanics
            T_b_e = T_b
            if gear:
                T_gbl = gbl0 + gbl1 * w_mj  # (2.44)
                if locked:
                    T_c = T_e
                    Tc_pow = 0.0
                    M = J_lock * G * G + m_v * r2  # (2.55)-(2.56), (4.6) J_tot form
                else:
                    T_c = T_c_max * ped * ((slip > 0.0) - (slip < 0.0))
                    Tc_pow = T_c * slip
                    M = J_in * G * G + m_v * r2
                T_mj = T_c + u_em * T_em  # (2.42)
                eta = eta_pos if T_mj > T_gbl else eta_neg
                T_gb = (T_mj - T_gbl) * eta * u_gb
                F_drv = T_gb * u_f
                E_gbi += T_gbl * w_mj
                E_gbe += (T_mj - T_gbl) * (1.0 - eta) * w_mj
            else:
                T_c = T_e if locked else T_c_max * ped * ((slip > 0.0) - (slip < 0.0))
                Tc_pow = 0.0 if locked else T_c * slip
                T_mj = T_c + u_em * T_em
                T_gb = 0.0
                F_drv = 0.0
                M = m_v * r2
            T_d = c_drag * w_w * w_w  # (2.53)
            T_r = k_roll * w_w  # (2.52)
            lim = m_v * gCr_r
            if T_r > lim:
                T_r = lim
            elif T_r < -lim:
                T_r = -lim
            T_g = m_v * g_r * sa  # (2.54)
            F = F_drv - T_d - T_r - T_g
            # brakes oppose motion and hold at standstill
            if w_w < 0.0:
                T_b_e = -T_b
            elif w_w == 0.0:
                T_b_e = F if -T_b <= F <= T_b else (T_b if F > 0 else -T_b)
            w_w_n = w_w + dt * (F - T_b_e) / M
            if (w_w > 0.0 and w_w_n < 0.0) or (w_w < 0.0 and w_w_n > 0.0):
                T_need = F + M * w_w / dt
                if -T_b <= T_need <= T_b:
                    T_b_e = T_need
                    w_w_n = 0.0

            if j == 0:  # published at sample k
                o_soc[k] = soc
                o_we[k] = w_e
                o_wmj[k] = w_mj
                o_wem[k] = w_em
                o_ww[k] = w_w
                o_Te[k] = T_e
                o_Tc[k] = T_c
                o_Tmj[k] = T_mj
                o_Tgb[k] = T_gb
                o_Tem[k] = T_em
                o_Iem[k] = I_em
                o_Uem[k] = U_em
                o_Uemf[k] = x_em
                o_Ib[k] = I_b
                o_Ub[k] = U_b
                o_mfr[k] = m_f_r
                o_s[k] = s_dist
                I_b0 = I_b

            # ledger: sums of the powers at each step's start (forward Euler), times dt at the end
            P_ch = nU * I_b
            E_fuel += P_f
            E_chem += P_ch
            E_chem_abs += (P_ch if P_ch > 0.0 else -P_ch)
            E_fric += (pf0 + pg + pf2 * w_e * w_e) * ce2 * w_e
            E_cu += P_cu
            E_k += P_k
            E_R += nR * I_b * I_b
            E_slip += Tc_pow
            E_drag += T_d * w_w
            E_roll += T_r * w_w
            E_grade += T_g * w_w
            E_brake += T_b_e * w_w

            # integrate to the next step
            if gear:
                if locked:
                    w_w = w_w_n
                    w_mj = G * w_w
                    w_e = w_mj
                else:
                    w_e_n = w_e + dt * (T_e - T_c) / J_e
                    w_w = w_w_n
                    w_mj_n = G * w_w
            else:
                w_w = w_w_n
                if locked:
                    w_mj = w_mj + dt * (T_e + u_em * T_em) / (J_in + J_e)
                    w_e = w_mj
                else:
                    w_e_n = w_e + dt * (T_e - T_c) / J_e
                    w_mj_n = w_mj + dt * T_mj / J_in
            if not locked:
                if w_e_n < 0.0:
                    w_e_n = 0.0
                slip_n = w_e_n - w_mj_n
                if ped >= ped_eng and (slip_n == 0.0 or (slip_n > 0.0) != (slip > 0.0)):
                    # the slip changes sign within the step: the clutch locks
                    J_dl = J_in + (m_v * r2 / (G * G) if gear else 0.0)
                    E0 = 0.5 * (J_e * w_e_n * w_e_n + J_dl * w_mj_n * w_mj_n)
                    w_mj_n = (J_e * w_e_n + J_dl * w_mj_n) / (J_e + J_dl)
                    E_lock += E0 - 0.5 * (J_e + J_dl) * w_mj_n * w_mj_n
                    w_e_n = w_mj_n
                    locked = True
                    if gear:
                        w_w = w_mj_n / G
                w_e = w_e_n
                w_mj = w_mj_n
                slip = w_e - w_mj
            x_em = x_n
            # (2.8), SoC in [0, 1]: a limited integrator, as the ECU's (hd_gen.h). A full
            # battery takes no more charge (what a fault keeps pushing in is heat), an
            # empty one gives none; only a fault reaches either (f_pe charges it full)
            soc -= dt * I_b / Q_b
            if soc > 1.0:
                soc = 1.0
            elif soc < 0.0:
                soc = 0.0
            m_f_r += dt * P_f / q_LHV  # (2.30)
            s_dist += dt * v  # (2.59), on the step's start speed
            m_v = m_v0 - m_f_r
            v = r_w * w_w
        # A.3.3 local controller, kept in [0, 1] as the SoC it estimates (2.8): a battery
        # controller that counts a full battery's charging current as charge would report
        # a SoC the battery cannot have (thesis silent; chosen)
        soc_ctrl -= Ts * (I_b0 + nz_ib[k]) / Q_b
        if soc_ctrl > 1.0:
            soc_ctrl = 1.0
        elif soc_ctrl < 0.0:
            soc_ctrl = 0.0

    E_kin1 = e_kin(m_v0 - m_f_r, w_w, w_mj, w_e)
    cols = {
        "v": o_v, "gear": o_gear, "soc": o_soc,
        "w_e": o_we, "w_mj": o_wmj, "w_em": o_wem, "w_w": o_ww,
        "T_e": o_Te, "T_c": o_Tc, "T_mj": o_Tmj, "T_gb": o_Tgb, "T_em": o_Tem,
        "I_em": o_Iem, "U_em": o_Uem, "U_em_f": o_Uemf, "I_b": o_Ib, "U_b": o_Ub,
        "clutch_ped": o_ped, "U_em_ctrl": o_Uc, "T_em_req": o_Temr, "T_e_req": o_Ter,
        "ice_ctrl": o_ice, "T_b_ctrl": o_Tbc, "soc_ctrl": o_socc, "m_f_r": o_mfr,
        "T_req": o_Treq, "s": o_s,
    }
    ledger = dict(zip(LEDGER, (
        E_fuel * dt, E_chem * dt, (1.0 - eta_ei) * E_fuel * dt, E_fric * dt, E_cu * dt, E_k * dt,
        E_R * dt, E_pel * dt, E_gbi * dt, E_gbe * dt, E_slip * dt, E_lock, E_sync, E_drag * dt,
        E_roll * dt, E_grade * dt, E_brake * dt, E_kin1 - E_kin0, E_chem_abs * dt,
    )))
    return cols, ledger
