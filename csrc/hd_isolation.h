/* hd_isolation.h - single-fault isolation on any decision structure.
 *
 * 4.6.1, text under Table 4.4: "the possible fault modes are given by the intersection
 * of the fault modes in the tests that have reacted". A decision structure is an array
 * of fault masks, one per test (bit j = the test reacts to fault j); it knows nothing of
 * the system it belongs to. Bounded work (n_tests iterations), never allocates.
 */
#ifndef HD_ISOLATION_H
#define HD_ISOLATION_H
#include "hd_types.h"

/* Intersection of signature[i] over the alarmed tests (bit i of alarm), within the
 * system's fault mask `faults`. *status = HD_DIAG_NONE if no test alarms (result 0),
 * HD_DIAG_CANDIDATES if the intersection is non-empty, HD_DIAG_UNEXPLAINED if it is
 * empty (no single fault explains the alarms). Returns the candidate mask.
 * n_tests in 0..32; cannot fail. */
uint32_t hd_isolate(const uint32_t *signature, int32_t n_tests, uint32_t faults, uint32_t alarm,
                    int32_t *status);

#endif
