/* components/beam.py in C: the clamped-free link with a tip mass, by assumed
 * modes.  The plant, TTARC and the observer build their modal models here, so
 * that the native blocks share one model of the link as the Python ones do. */
#ifndef SLFM_BEAM_H
#define SLFM_BEAM_H

#include "physical.h"

#define BEAM_MAX_MODES 5

/* beam.ModalModel; arrays have n_modes entries */
typedef struct {
    int n_modes;
    double b[BEAM_MAX_MODES];     /* roots beta_i l */
    double omega[BEAM_MAX_MODES]; /* natural frequencies [rad/s] */
    double phi_e[BEAM_MAX_MODES]; /* mode values at the tip */
    double a[BEAM_MAX_MODES];     /* rigid/flexible coupling a_i */
    double a0;                    /* total inertia about the hub [kg m^2] */
    double scale[BEAM_MAX_MODES]; /* mass normalisation of each shape */
} BeamModes;

/* beam.frequency_roots: the first n roots of the scaled frequency equation
 * for tip-mass ratio mu; -1 if mu is not finite and >= 0 or n roots are not found */
int beam_frequency_roots(double mu, int n, double *roots);

/* numpy.polynomial.legendre.leggauss(n): nodes ascending, weights */
void beam_gauss_legendre(int n, double *x, double *w);

/* beam._shape_unscaled at one point xi = x / l */
double beam_shape_unscaled(double b, double xi);

/* beam.modal_model for 1 <= n_modes <= BEAM_MAX_MODES (p already checked);
 * -1 if the frequency equation has no roots there */
int beam_modal_model(const Physical *p, int n_modes, BeamModes *md);

#endif
