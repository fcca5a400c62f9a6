/* The physical parameters of components/params.py, in its order, and its
 * check: shared by the plant and by the nominal models of the controllers and
 * the observer (one name per concept, the same FMU parameters in each). */
#ifndef SLFM_PHYSICAL_H
#define SLFM_PHYSICAL_H

#include <stddef.h>

typedef struct {
    double l, EI, rho_A, J_h, m_p, kappa_1, kappa_2, b_v, A_f, lambda_v, xi, u_max;
} Physical;

/* The Physical of a block's FMU parameters: every block declares these names
 * (components/fmi/base.py physical_params), so a facade reads them with the
 * VR_<name> of its own vars.h, in one place. */
#define PHYSICAL_OF(r)                                                                                            \
    {(r)[VR_l],       (r)[VR_EI],  (r)[VR_rho_A], (r)[VR_J_h],      (r)[VR_m_p], (r)[VR_kappa_1],                   \
     (r)[VR_kappa_2], (r)[VR_b_v], (r)[VR_A_f],   (r)[VR_lambda_v], (r)[VR_xi],  (r)[VR_u_max]}

/* Physical.check: 0, or -1 with why[] naming the first non-physical parameter
 * in the Python words ("parameter l = 0.0 must be > 0") */
int physical_check(const Physical *p, char *why, size_t n);

#endif
