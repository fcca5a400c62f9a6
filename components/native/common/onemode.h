/*
 * components/onemode.py in C: the one-mode control model (paper eq. 4-5)
 * that the TTARC controller and the observer share.  zeta[k] is the paper's
 * zeta_k (1-based, zeta[0] unused), with f_e positive toward increasing y.
 */
#ifndef SLFM_ONEMODE_H
#define SLFM_ONEMODE_H

#include "physical.h"

typedef struct {
    double zeta[13];
    double a0, a1, phi1e, omega1, l, lambda_v;
} OneMode;

/* onemode.one_mode for checked parameters p; -1 if the beam has no first mode */
int one_mode(const Physical *p, OneMode *m);

/* OneMode.pb: phi_1e / l */
double one_mode_pb(const OneMode *m);

/* OneMode.gamma_star: the critical Gamma l / (a1 phi_1e) */
double one_mode_gamma_star(const OneMode *m);

/* OneMode.K_u: zeta1 + Gamma zeta5 */
double one_mode_K_u(const OneMode *m, double gamma);

/* OneMode.K_cl: -omega1^2 / (1 - Gamma a1 pb) */
double one_mode_K_cl(const OneMode *m, double gamma);

#endif
