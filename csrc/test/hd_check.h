/* Minimal check macros for the pure-C tests (tests may use stdio; the core may not). */
#ifndef HD_CHECK_H
#define HD_CHECK_H
#include <stdio.h>
#include <math.h>

static int hd_failures = 0;

#define CHECK(cond)                                                              \
    do {                                                                         \
        if (!(cond)) {                                                           \
            fprintf(stderr, "%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, #cond); \
            hd_failures++;                                                       \
        }                                                                        \
    } while (0)

#define CHECK_NEAR(a, b, tol)                                                    \
    do {                                                                         \
        double a_ = (double)(a), b_ = (double)(b);                               \
        if (!(fabs(a_ - b_) <= (tol))) {                                         \
            fprintf(stderr, "%s:%d: %s = %.9g, expected %.9g (tol %g)\n", __FILE__, __LINE__, #a, a_, b_, \
                    (double)(tol));                                              \
            hd_failures++;                                                       \
        }                                                                        \
    } while (0)

#define DONE(name)                                                               \
    do {                                                                         \
        if (hd_failures) {                                                       \
            fprintf(stderr, "%s: %d check(s) failed\n", name, hd_failures);      \
            return 1;                                                            \
        }                                                                        \
        printf("%s: ok\n", name);                                                \
        return 0;                                                                \
    } while (0)

#endif
