/* The physical parameters of components/params.py, in its order, and its
 * check: shared by the plant and by the nominal models of the controllers and
 * the observer (one name per concept, the same FMU parameters in each). */
#ifndef SLFM_PHYSICAL_H
#define SLFM_PHYSICAL_H

#include <stddef.h>

typedef struct {
    double l, EI, rho_A, J_h, m_p, kappa_1, kappa_2, b_v, A_f, lambda_v, xi, u_max;
} Physical;

/* Physical.check: 0, or -1 with why[] naming the first non-physical parameter
 * in the Python words ("parameter l = 0.0 must be > 0") */
int physical_check(const Physical *p, char *why, size_t n);

#endif
