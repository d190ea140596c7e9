#include "hd_isolation.h"

uint32_t hd_isolate(const uint32_t *signature, int32_t n_tests, uint32_t faults, uint32_t alarm,
                    int32_t *status)
{
    int32_t i;
    uint32_t cand = faults;
    bool any = false;
    for (i = 0; i < n_tests && i < 32; i++) {
        if (((alarm >> (uint32_t)i) & 1u) != 0u) {
            cand &= signature[i]; /* intersection of the alarmed tests' rows */
            any = true;
        }
    }
    if (!any) {
        *status = HD_DIAG_NONE;
        return 0u;
    }
    if (cand != 0u) {
        *status = HD_DIAG_CANDIDATES;
    } else {
        *status = HD_DIAG_UNEXPLAINED;
    }
    return cand;
}
