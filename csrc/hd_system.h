/* hd_system.h - private: what a diagnosis system is, for the residual generators
 * (hd_<system>.c), the generated tables (hd_registry.c) and hd_runtime.c.
 *
 * A test is data: a residual generator, the inputs it needs, validity flags, and the
 * fault signature (its row of the decision structure). Its CUSUM nu and J live in the
 * calibration (cal->cusum[system - 1][test]). A system is a table of tests. The
 * runtime evaluates the common validity rules (inputs, gear, clutch) and calls the
 * generator only when they hold; the generator adds its own guards. The tables are
 * generated from the systems' declarations (tools/gen_systems.py, hd_registry.c).
 */
#ifndef HD_SYSTEM_H
#define HD_SYSTEM_H
#include "hd_runtime.h"

/* One-entry caches of pure functions of this sample's values (hd_gen.h): tests that
 * evaluate the same function of the same value share the work, bit for bit. Cleared
 * at every sample; written through hd_ctx.memo. */
typedef struct {
    bool sin_ok;
    hd_real sin_alpha;  /* hd_truck_sin of the alpha input */
    bool T_e_ok;
    hd_real T_e_w;      /* engine speed of the cached T_e */
    hd_real T_e;        /* hd_truck_T_e(ice_ctrl, T_e_w) */
    const hd_test_state *sz_ts; /* the test whose size regressors share sz_* (NULL: none) */
    bool sz_ok;         /* its shared model exists at this sample */
    hd_real sz_dr;      /* what its regressors take out of r */
    hd_real sz_v;       /* a model quantity they share (DS3 Test 2: its I_b) */
    bool w6_ok;         /* w6_has and w6 hold this sample */
    bool w6_has;        /* DS3 Test 6's EM-side w_gb exists with SoC = soc_ctrl */
    hd_real w6;         /* that w_gb, the input of the T6/T7 re-initialisation lags */
    bool ds4_ok;        /* ds4 holds this sample */
    hd_ds4_sample ds4;  /* what DS4's three observers share (hd_ekf.h) */
} hd_memo;

/* What the runtime knows at a sample, shared by every test of the system. */
typedef struct {
    hd_real x[HD_N_INPUTS]; /* input values, index HD_IN_x; 0 where unavailable */
    uint32_t avail;         /* bit HD_IN_x: x[i] is available and plausible */
    int32_t gear;           /* 0..12, -1 unknown */
    hd_real u_gb;           /* ratio of the selected gear, 0 unless 1..12 */
    bool clutch_settled;    /* clutch engaged in this gear for settle_n samples (4.6.2) */
    bool Uf_ctrl_ok;        /* Uf_ctrl holds a value */
    hd_real Uf_ctrl;        /* U~_em of U_em_ctrl at this sample, V (2.22) */
    bool Uf_sens_ok;
    hd_real Uf_sens;        /* U~_em of U_em_sens at this sample, V (2.22) */
    bool w_lp_ok;
    hd_real w_gb_lp;        /* w_gb_sens through tau_reinit, rad/s (4.8) */
    /* Truck quantities of this sample that several tests use, computed once by the
     * runtime (hd_truck.h) when a gear is selected (1..12), else 0: a test that reads
     * them has the gear (or clutch) flag and needs their inputs. */
    hd_real w_em;           /* u_em u_gb w_gb,sens, rad/s (4.6.1) */
    hd_real w_mj;           /* u_gb w_gb,sens, the joint (= engine, clutch engaged) speed, rad/s */
    hd_real T_em_ctrl;      /* T_em from U~_em of U_em_ctrl at w_em, Nm (2.25)-(2.26); with Uf_ctrl_ok */
    hd_real U_em_I;         /* U~_em = I_em,sens R_em + w_em k_i, V (2.25) */
    hd_memo *memo;          /* this sample's caches (hd_gen_sin_alpha, hd_gen_T_e) */
} hd_ctx;

/* Residual generator: r at this sample and the state moved to the next one.
 * first: the test was invalid at the previous sample (re-initialise integrators and
 * (4.7) states). Returns false if r does not exist at this sample (guards). */
typedef bool (*hd_residual_fn)(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts,
                               bool first, hd_real *r);

/* Validity flags of a test. */
#define HD_TF_GEAR 1u     /* needs a gear 1..12 (w_em = u_em u_gb w_gb_sens) */
#define HD_TF_CLUTCH 2u   /* needs the clutch engaged and settled (implies a gear) */
#define HD_TF_DYNAMIC 4u  /* uses (4.7): CUSUM hold-off after becoming valid */
#define HD_TF_MIN_GEAR 8u /* needs gear >= cal->ds1_t2_min_gear (DS1 Test 2) */

/* Optional tracker, called at every sample whether or not the test is valid, after the
 * residual (e.g. the re-initialisation lag of a test whose w_gb is computed). NULL if
 * not needed. */
typedef void (*hd_track_fn)(const hd_calib *cal, const hd_ctx *c, hd_test_state *ts);

typedef struct {
    hd_residual_fn residual;
    hd_track_fn track;
    uint32_t needs;     /* input bits (1 << HD_IN_x) that must be available */
    uint32_t flags;     /* HD_TF_x */
    uint32_t signature; /* fault bits (1 << HD_F_x) the test reacts to */
} hd_test_def;

/* Fault size estimation (docs/sizes.md). The size f of a fault is estimated from the
 * residual r of one test of its signature: a regressor s from the model, such that
 * r = s f (HD_SZ_LINEAR), r = s (1/(1 + f) - 1) (HD_SZ_RATIO) or r = s f + s2 f^2
 * (HD_SZ_QUADRATIC; the regressor writes s[0] = s, s[1] = s2) for a fault of that
 * size, and least squares over the test's CUSUM run, the samples since its T was last
 * 0 (the CUSUM's own estimate of the change time). The regressor sees this sample, the
 * test's state after its residual and the residual r (s depends on the model, not on
 * the size); it may take out of *r a part the fault moves through the generator's own
 * integrators, computed from known signals (DS3 Test 2's SoC); false: no regressor at
 * this sample. HD_SZ_OBSERVER: the test's observer estimates the fault itself (DS4,
 * hd_ekf.h). */
typedef bool (*hd_size_fn)(const hd_calib *cal, const hd_ctx *c, const hd_test_state *ts, hd_real *r,
                           hd_real *s);

#define HD_SZ_LINEAR 0
#define HD_SZ_RATIO 1
#define HD_SZ_OBSERVER 2
#define HD_SZ_QUADRATIC 3

typedef struct {
    int32_t fault;         /* HD_F_x */
    int32_t test;          /* index of the test whose residual (or observer) estimates it */
    int32_t form;          /* HD_SZ_x */
    hd_size_fn regressor;  /* NULL for HD_SZ_OBSERVER */
} hd_size_def;

struct hd_system {
    int32_t n_tests;           /* 1 .. HD_MAX_TESTS */
    uint32_t faults;           /* fault bits of the system's faults */
    uint32_t sensors;          /* input bits of its sensor configuration (4.5) */
    const hd_test_def *tests;  /* n_tests entries */
    int32_t n_sizes;           /* size estimators, 0 .. HD_N_FAULTS */
    const hd_size_def *sizes;  /* n_sizes entries (NULL if none) */
};
typedef struct hd_system hd_system;

#define HD_BIT(i) ((uint32_t)1u << (uint32_t)(i)) /* i in 0 .. 31 */

#endif
