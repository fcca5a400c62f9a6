/*
 * The flexible-link plant in C: the same model, integrator and noise as
 * components/plant/model.py, components/beam.py and components/plant/noise.py
 * (docs/design.md section 3), so that both plants agree to rounding.
 */
#ifndef SLFM_PLANT_MODEL_H
#define SLFM_PLANT_MODEL_H

#include <stddef.h>
#include <stdint.h>

#include "beam.h"
#include "config.h"
#include "physical.h"

#define PM_MAX_MODES BEAM_MAX_MODES
#define PM_MAX_N (PM_MAX_MODES + 1)   /* generalised coordinates: theta, q_1..q_N */
#define PM_MAX_DIM (2 * PM_MAX_N)     /* state: coordinates and their rates */
/* PM_FRICTION_SLOPES, PM_N_SLOPES and PM_MAX_REFINE are FRICTION_SLOPES and
 * MAX_REFINE of components/plant/model.py, written into config.h by the build
 * (components/native/plant/config.py), so that the two plants cannot drift
 * apart in how they integrate */
/* schemes kept per instance: every slope at every halving depth, for two step sizes */
#define PM_CACHE (2 * PM_N_SLOPES * (PM_MAX_REFINE + 1))

typedef struct {
    Physical p;
    int n_modes;
    double theta_0;
    int env_dir;
    int64_t seed;
    double theta_resolution, theta_noise, alpha_noise;
    double max_substep;
} PmParams;

/* x' = A x + b u + d_fric g_f + d_contact f_e, and the functionals theta, z, theta' */
typedef struct {
    double A[PM_MAX_DIM][PM_MAX_DIM];
    double b[PM_MAX_DIM], d_fric[PM_MAX_DIM], d_contact[PM_MAX_DIM];
    double L[3][PM_MAX_DIM];
    double friction_damping;
} PmLinear;

/* one step of length h of the Lawson RK4 scheme for one friction slope */
typedef struct {
    double h;
    int slope;
    /* x_new = E x + G u + c1 Ed1 + c2 Ed2 + c3 E2d1 + c4 E2d2 + c5 d1 + c6 d2 */
    double E[PM_MAX_DIM][PM_MAX_DIM];
    double G[PM_MAX_DIM], Ed1[PM_MAX_DIM], Ed2[PM_MAX_DIM], E2d1[PM_MAX_DIM], E2d2[PM_MAX_DIM];
    double LE2[3][PM_MAX_DIM], LE[3][PM_MAX_DIM], LG2[3], LG[3], LE2d1[3], LE2d2[3], Ld1[3], Ld2[3];
} PmScheme;

/* everything that changes while stepping: what an FMU state must hold */
typedef struct {
    double x[PM_MAX_DIM];
    uint64_t rng[4];
    double u_applied, K_e, y_e, theta_meas, alpha_meas;
} PmState;

typedef struct {
    PmParams prm;
    BeamModes modes;
    int n, dim;
    PmLinear lins[PM_N_SLOPES];
    PmScheme *cache[PM_CACHE];
    int n_cached;
    PmState s;
} PmModel;

/* 0 on success; otherwise why[] says which parameter is wrong, in the Python plant's words */
int pm_init(PmModel *m, const PmParams *prm, char *why, size_t why_len);
void pm_free(PmModel *m);
int pm_step(PmModel *m, double h, double u, double K_e, double y_e, char *why, size_t why_len);

/* clamp and keep the inputs as pm_step does (0, or -1 with why[] for a bad env_K_e) */
int pm_inputs(PmModel *m, double u, double K_e, double y_e, char *why, size_t why_len);

/* Model Exchange: the right-hand side at m->s.x (dim entries), the event
 * indicators, and the sensor outputs without noise (noise is drawn per
 * communication step, which Model Exchange has not) */
#define PM_NZ 2
void pm_derivatives(const PmModel *m, double *dx);
void pm_indicators(const PmModel *m, double z[PM_NZ]);
void pm_measure_clean(PmModel *m);

double pm_theta(const PmModel *m);
double pm_dtheta(const PmModel *m);
double pm_alpha(const PmModel *m);
double pm_dalpha(const PmModel *m);
double pm_f_e(const PmModel *m);
double pm_energy(const PmModel *m);

#endif
