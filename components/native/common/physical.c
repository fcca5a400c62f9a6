#include "physical.h"

#include <math.h>
#include <stdio.h>

#include "repr.h"

int physical_check(const Physical *p, char *why, size_t n)
{
    static const char *names[] = {"l", "EI", "rho_A", "J_h", "m_p", "kappa_1", "kappa_2",
                                  "b_v", "A_f", "lambda_v", "xi", "u_max"};
    const double v[] = {p->l, p->EI, p->rho_A, p->J_h, p->m_p, p->kappa_1,
                        p->kappa_2, p->b_v, p->A_f, p->lambda_v, p->xi, p->u_max};
    char r[64];
    for (int i = 0; i < 12; i++)
        if (!isfinite(v[i])) {
            repr_double(v[i], r, sizeof r);
            snprintf(why, n, "parameter %s = %s is not finite", names[i], r);
            return -1;
        }
    const int positive[] = {0, 1, 2, 11}, nonneg[] = {3, 4, 6, 7, 8, 9, 10};
    for (size_t i = 0; i < sizeof positive / sizeof *positive; i++)
        if (v[positive[i]] <= 0) {
            repr_double(v[positive[i]], r, sizeof r);
            snprintf(why, n, "parameter %s = %s must be > 0", names[positive[i]], r);
            return -1;
        }
    for (size_t i = 0; i < sizeof nonneg / sizeof *nonneg; i++)
        if (v[nonneg[i]] < 0) {
            repr_double(v[nonneg[i]], r, sizeof r);
            snprintf(why, n, "parameter %s = %s must be >= 0", names[nonneg[i]], r);
            return -1;
        }
    if (p->kappa_1 == 0) {
        snprintf(why, n, "parameter kappa_1 = 0.0 must be non-zero (the motor would have no authority)");
        return -1;
    }
    return 0;
}
