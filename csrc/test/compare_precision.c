/* Compares the float and the double build's verdicts of test_precision:
 * valid bits equal; |r_f - r_d| <= 1e-3 nu + 1e-3 |r_d| or <= 1e-6 (DS4's residual is
 * 100 x the change of a float estimate of up to 0.5, whose rounding moves r by a few 1e-7:
 * at nu 6.4e-5 % that is 2e-3 nu; every DS1-DS3 residual's nu is >= 1e-2);
 * |Tn_f - Tn_d| <= 1e-3 (1 + Tn_d); alarm, diag and dtc equal except where Tn_d is within
 * 1e-2 of the threshold. */
#include <stdio.h>
#include <string.h>
#include <math.h>

int main(int argc, char **argv)
{
    FILE *a, *b;
    char la[256], lb[256];
    long lines = 0, near = 0, bad = 0;
    double worst_r = 0, worst_tn = 0;
    int near_threshold = 0;
    if (argc != 3 || !(a = fopen(argv[1], "r")) || !(b = fopen(argv[2], "r"))) {
        fprintf(stderr, "usage: compare_precision float.txt double.txt\n");
        return 2;
    }
    while (fgets(la, sizeof la, a)) {
        if (!fgets(lb, sizeof lb, b)) {
            fprintf(stderr, "double output is shorter\n");
            return 1;
        }
        lines++;
        if (la[0] == 'R') {
            int s1, k1, i1, s2, k2, i2;
            double r1, t1, nu, r2, t2, nu2, er, et;
            if (sscanf(la, "R %d %d %d %lf %lf %lf", &s1, &k1, &i1, &r1, &t1, &nu) != 6 ||
                sscanf(lb, "R %d %d %d %lf %lf %lf", &s2, &k2, &i2, &r2, &t2, &nu2) != 6 || s1 != s2 ||
                k1 != k2 || i1 != i2) {
                fprintf(stderr, "line %ld: malformed or out of step\n", lines);
                return 1;
            }
            er = fabs(r1 - r2) / (nu + fabs(r2) + 1e-12);
            et = fabs(t1 - t2) / (1.0 + t2);
            worst_r = er > worst_r ? er : worst_r;
            worst_tn = et > worst_tn ? et : worst_tn;
            if ((er > 1e-3 && fabs(r1 - r2) > 1e-6) || et > 1e-3) {
                if (bad++ < 10) {
                    fprintf(stderr, "sys %d k %d test %d: r %.9g vs %.9g, Tn %.9g vs %.9g\n", s1, k1, i1, r1, r2, t1, t2);
                }
            }
            if (fabs(t2 - 1.0) < 1e-2) {
                near_threshold = 1;
            }
        } else {
            if (strcmp(la, lb) != 0) {
                unsigned v1, v2;
                int s, k;
                if (sscanf(la, "D %d %d %u", &s, &k, &v1) == 3 && sscanf(lb, "D %*d %*d %u", &v2) == 1 && v1 != v2) {
                    if (bad++ < 10) {
                        fprintf(stderr, "sys %d k %d: valid bits differ\n", s, k);
                    }
                } else if (near_threshold) {
                    near++;
                } else if (bad++ < 10) {
                    fprintf(stderr, "differs: %s        vs %s", la, lb);
                }
            }
            near_threshold = 0;
        }
    }
    printf("float vs double: %ld lines, worst |dr|/(nu+|r|) %.3g, worst |dTn|/(1+Tn) %.3g, %ld verdicts differ at the threshold\n",
           lines, worst_r, worst_tn, near);
    fclose(a);
    fclose(b);
    return bad ? 1 : 0;
}
