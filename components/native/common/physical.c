#include "physical.h"

#include <stdio.h>

#include "checks.h"

int physical_check(const Physical *p, char *why, size_t n)
{
    static const char *const names[] = {"l", "EI", "rho_A", "J_h", "m_p", "kappa_1", "kappa_2",
                                        "b_v", "A_f", "lambda_v", "xi", "u_max"};
    const double v[] = {p->l, p->EI, p->rho_A, p->J_h, p->m_p, p->kappa_1,
                        p->kappa_2, p->b_v, p->A_f, p->lambda_v, p->xi, p->u_max};
    if (check_finite(names, v, 12, why, n) != 0) return -1;
    const int positive[] = {0, 1, 2, 11}, nonneg[] = {3, 4, 6, 7, 8, 9, 10};
    for (size_t i = 0; i < sizeof positive / sizeof *positive; i++)
        if (check_sign(names[positive[i]], v[positive[i]], "", ">", why, n) != 0) return -1;
    for (size_t i = 0; i < sizeof nonneg / sizeof *nonneg; i++)
        if (check_sign(names[nonneg[i]], v[nonneg[i]], "", ">=", why, n) != 0) return -1;
    if (p->kappa_1 == 0) {
        snprintf(why, n, "parameter kappa_1 = 0.0 must be non-zero (the motor would have no authority)");
        return -1;
    }
    return 0;
}
