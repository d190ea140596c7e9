/* libFuzzer target: the calibration check.
 *
 * The fuzzer's bytes overwrite part of the default calibration (any field, any bits).
 * hd_calib_check must answer without undefined behaviour; when it accepts the
 * calibration, hd_init accepts it for every system and a drive of the synthetic
 * scenario gives finite outputs (the check is what keeps the state finite).
 *
 * The drive is DRIVE_N steps from the restart, in gear with the clutch closed: tests
 * that wait for the clutch to settle or for their hold-off run within it when the input
 * also shortens settle_n / lag_settle_n / holdoff_n (coverage leads the fuzzer there),
 * instead of every execution paying hundreds of steps. */
#include <math.h>
#include "fuzz_common.h"
#include "hd_calib_default.h"
#include "hd_runtime.h"
#include "../scenario.h"

#define DRIVE_N 128
#define DRIVE_K 1200 /* scenario.h at 15 s: first gear, clutch closed */

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fz_bytes b = {data, size};
    static hd_calib cal;
    hd_state st;
    hd_input in;
    hd_output out;
    int32_t system, k, i, edits = 0;
    unsigned int seed = 7u;

    cal = hd_calib_default;
    while (b.n > 2 && edits++ < 16) {
        uint16_t at;
        uint8_t len;
        fz_take(&b, &at, sizeof at);
        len = (uint8_t)(1u + fz_u8(&b) % 16u);
        at = (uint16_t)(at % sizeof cal);
        if ((size_t)at + len > sizeof cal) len = (uint8_t)(sizeof cal - at);
        fz_take(&b, (uint8_t *)&cal + at, len);
    }
    /* the pointer to DS4's observer tables is an address, not a calibration value: keep it */
    cal.ds4 = hd_calib_default.ds4;
    if (hd_calib_check(&cal) != HD_OK) {
        FZ_REQUIRE(hd_init(&st, &cal, HD_SYS_DS1) == HD_ERR_CALIB);
        return 0;
    }
    for (system = 1; system <= HD_N_SYSTEMS; ++system) {
        FZ_REQUIRE(hd_init(&st, &cal, system) == HD_OK);
    }
    /* one system, chosen by the input, on a drive long enough for its tests to run */
    system = 1 + (int32_t)(fz_u8(&b) % HD_N_SYSTEMS);
    FZ_REQUIRE(hd_init(&st, &cal, system) == HD_OK);
    {
        for (k = DRIVE_K; k < DRIVE_K + DRIVE_N; ++k) {
            scenario(k, &seed, &in);
            hd_step(&st, &in, &out);
            for (i = 0; i < HD_MAX_TESTS; ++i) {
                FZ_REQUIRE(isfinite(out.r[i]) && isfinite(out.T[i]) && isfinite(out.Tn[i]));
            }
        }
    }
    return 0;
}
