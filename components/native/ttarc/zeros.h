/*
 * components/zeros.py in C: the zeros of u -> y_G = theta + Gamma alpha of
 * the linearised N-mode beam, and Gamma*_N, the smallest Gamma at which one
 * of them enters the right half plane (docs/native.md, TTARC).
 *
 * zeros.py takes them as the finite generalised eigenvalues of the Rosenbrock
 * pencil of the whole plant (scipy's QZ).  Here they are the eigenvalues of
 * the zero dynamics, which the structure of the plant gives in closed form:
 * holding y_G = theta + Gamma w^T q at zero (w = phi_e / l, the linearised
 * alpha) leaves the modal rows of M [theta'', q''] + C [theta', q'] + K q = e_0 kappa_1 u,
 *
 *     a theta'' + q'' + D q' + Omega^2 q = 0,   theta = -Gamma w^T q,
 *
 * that is  N q'' + D q' + Omega^2 q = 0  with  N = I - Gamma a w^T,
 * D = diag(2 xi omega_i), Omega = diag(omega_i); the hub row only fixes u.
 * With x = [Omega q, q'] the 2N zeros are the eigenvalues of
 *
 *     Z = [[0, Omega], [-N^-1 Omega, -N^-1 D]],
 *
 * N^-1 = I + Gamma a w^T / (1 - Gamma w^T a) (Sherman-Morrison).  The
 * scaling by Omega keeps every entry of Z of the order of the frequencies.
 * As 1 - Gamma w^T a -> 0 (K_u of the N-mode model -> 0, the one-mode Gamma*
 * for N = 1) one zero leaves through infinity.
 */
#ifndef SLFM_TTARC_ZEROS_H
#define SLFM_TTARC_ZEROS_H

#include "beam.h"

#define ZEROS_MAX (2 * BEAM_MAX_MODES)

/* zeros.zeros for the modes md of a link of length l with modal damping xi:
 * the number of zeros (2 n_modes, or -1 if the eigenvalue iteration failed or
 * N is singular) and their real and imaginary parts */
int zeros_of(const BeamModes *md, double l, double xi, double gamma, double *re, double *im);

/* zeros.max_zero_real_part; NAN if the zeros could not be computed.  Where N
 * is singular its zero is at infinity, not finite: as zeros.py drops it, the
 * value is the limit from below Gamma, where that zero is at -infinity.
 * *noise (if not NULL): the rounding level of the real parts, 64 eps |Z|_1. */
double zeros_max_real_part(const BeamModes *md, double l, double xi, double gamma, double *noise);

/* zeros.gamma_star: the same grid of `points` Gammas on [0, hi] and the same
 * first change into the right half plane, the crossing then located to the
 * last bit (zeros.py's brentq stops at xtol 1e-10, which bounds the
 * difference).  A zero counts as in the right half plane once its real part
 * exceeds the rounding of the eigenvalues (see zeros_max_real_part), where
 * zeros.py takes any real part >= 0: the two differ only by ~1e-13 in Gamma
 * for a damped link, and for an undamped one (xi = 0) only C is not at the
 * mercy of rounding.  0 and *out, or
 * -1 if no zero crosses on [0, hi], -2 if the modes or the zeros could not be
 * computed. */
int zeros_gamma_star(const Physical *p, int n_modes, double hi, int points, double *out);

#endif
