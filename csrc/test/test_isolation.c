/* Isolation on every row of Tables 4.4, 4.6 and 4.8 (with DS3's Test 7); the systems' tables against the
 * transcription below (tests/test_core_tables.py checks this transcription against
 * hybridiag/data/thesis_tables.json). */
#include "hd_runtime.h"
#include "hd_isolation.h"
#include "hd_check.h"

/* Transcription: one line per test, columns in FAULTS order
 * f_em_ka f_em_R f_pe f_b_sc f_em_U_sens f_b_U_sens_a f_b_U_sens_b f_gb_w_sens */
static const int TABLE_4_4[4][HD_N_FAULTS] = {
    /* T1 */ {0, 0, 1, 0, 1, 0, 0, 0, 0},
    /* T2 */ {1, 1, 1, 0, 0, 0, 0, 0, 0},
    /* T3 */ {0, 1, 0, 1, 0, 0, 0, 0, 0},
    /* T4 */ {1, 0, 0, 1, 1, 0, 0, 0, 0},
};
static const int TABLE_4_6[4][HD_N_FAULTS] = {
    /* T1 */ {0, 0, 1, 0, 1, 0, 0, 0, 0},
    /* T2 */ {0, 1, 0, 1, 0, 0, 0, 0, 0},
    /* T3 */ {1, 1, 1, 0, 0, 0, 0, 0, 0},
    /* T4 */ {1, 0, 0, 1, 1, 0, 0, 0, 0},
};
static const int TABLE_4_8[7][HD_N_FAULTS] = {
    /* T1 */ {0, 0, 0, 0, 0, 1, 1, 0, 0},
    /* T2 */ {0, 1, 1, 1, 0, 0, 1, 1, 0},
    /* T3 */ {1, 1, 1, 0, 0, 0, 0, 1, 0},
    /* T4 */ {1, 1, 0, 1, 0, 1, 0, 1, 0},
    /* T5 */ {1, 0, 1, 1, 0, 0, 1, 1, 0},
    /* T6 */ {1, 1, 1, 1, 0, 0, 1, 0, 0},
    /* T7, beyond the thesis: T6's MSO with (2.8) as residual equation (docs/structure.md) */
    /* T7 */ {1, 1, 1, 1, 0, 0, 1, 0, 0},
};
static const uint32_t FAULTS_DS12 = 0x1Fu; /* f_em_ka .. f_em_U_sens */
static const uint32_t FAULTS_DS3 = 0xEFu;  /* all but f_em_U_sens */

static void check_system(int32_t system, const int (*table)[HD_N_FAULTS], int32_t n, uint32_t faults)
{
    int32_t n_tests, status, i, j;
    uint32_t fmask, sig[HD_MAX_TESTS], alarm, diag;
    CHECK(hd_system_info(system, &n_tests, &fmask, sig) == HD_OK);
    CHECK(n_tests == n);
    CHECK(fmask == faults);
    for (i = 0; i < n; i++) {
        uint32_t row = 0u;
        for (j = 0; j < HD_N_FAULTS; j++) {
            row |= table[i][j] ? (1u << j) : 0u;
        }
        CHECK(sig[i] == row);
    }
    /* every fault of the system: its column alarms -> diagnosed alone (full isolability) */
    for (j = 0; j < HD_N_FAULTS; j++) {
        if (!((faults >> j) & 1u)) {
            continue;
        }
        alarm = 0u;
        for (i = 0; i < n; i++) {
            alarm |= table[i][j] ? (1u << i) : 0u;
        }
        diag = hd_isolate(sig, n, fmask, alarm, &status);
        CHECK(status == HD_DIAG_CANDIDATES);
        CHECK(diag == (1u << j));
    }
    /* a single alarmed test: the candidates are its row */
    for (i = 0; i < n; i++) {
        diag = hd_isolate(sig, n, fmask, 1u << i, &status);
        CHECK(status == HD_DIAG_CANDIDATES && diag == sig[i]);
    }
    /* no alarm */
    diag = hd_isolate(sig, n, fmask, 0u, &status);
    CHECK(status == HD_DIAG_NONE && diag == 0u);
    /* every alarm pattern: the result is the brute-force intersection */
    for (alarm = 1u; alarm < (1u << n); alarm++) {
        uint32_t expect = fmask;
        for (i = 0; i < n; i++) {
            if ((alarm >> i) & 1u) {
                expect &= sig[i];
            }
        }
        diag = hd_isolate(sig, n, fmask, alarm, &status);
        CHECK(diag == expect);
        CHECK(status == (expect ? HD_DIAG_CANDIDATES : HD_DIAG_UNEXPLAINED));
    }
}

int main(void)
{
    int32_t n, st;
    uint32_t f, sig[HD_MAX_TESTS];
    check_system(HD_SYS_DS1, TABLE_4_4, 4, FAULTS_DS12);
    check_system(HD_SYS_DS2, TABLE_4_6, 4, FAULTS_DS12);
    check_system(HD_SYS_DS3, TABLE_4_8, 7, FAULTS_DS3);
    /* DS1: T1 and T3 have no fault in common: '?' */
    CHECK(hd_system_info(HD_SYS_DS1, &n, &f, sig) == HD_OK);
    CHECK(hd_isolate(sig, n, f, 0x5u, &st) == 0u && st == HD_DIAG_UNEXPLAINED);
    /* bad arguments */
    CHECK(hd_system_info(0, &n, &f, sig) == HD_ERR_ARG);
    CHECK(hd_system_info(HD_N_SYSTEMS + 1, &n, &f, sig) == HD_ERR_ARG);
    CHECK(hd_system_info(HD_SYS_DS1, NULL, &f, sig) == HD_ERR_ARG);
    DONE("test_isolation");
}
