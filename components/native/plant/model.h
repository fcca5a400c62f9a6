/*
 * The flexible-link plant in C: the same model, integrator and noise as
 * components/plant/model.py, components/beam.py and components/plant/noise.py
 * (DESIGN.md section 3), so that both plants agree to rounding.
 */
#ifndef SLFM_PLANT_MODEL_H
#define SLFM_PLANT_MODEL_H

#include <stddef.h>
#include <stdint.h>

#define PM_MAX_MODES 5
#define PM_MAX_N (PM_MAX_MODES + 1)   /* generalised coordinates: theta, q_1..q_N */
#define PM_MAX_DIM (2 * PM_MAX_N)     /* state: coordinates and their rates */
/* PM_FRICTION_SLOPES, PM_N_SLOPES and PM_MAX_REFINE are FRICTION_SLOPES and
 * MAX_REFINE of components/plant/model.py (and PM_GAUSS_N, the number of
 * Gauss-Legendre nodes of components/beam.py), passed by the build as -D flags
 * (components/fmi/build.py: native_plant_defines), so that the two plants
 * cannot drift apart in how they integrate */
#if !defined(PM_FRICTION_SLOPES) || !defined(PM_N_SLOPES) || !defined(PM_MAX_REFINE) || !defined(PM_GAUSS_N)
#error "compile with the flags of components.fmi.build.native_plant_defines()"
#endif
/* schemes kept per instance: every slope at every halving depth, for two step sizes */
#define PM_CACHE (2 * PM_N_SLOPES * (PM_MAX_REFINE + 1))

typedef struct {
    double l, EI, rho_A, J_h, m_p, kappa_1, kappa_2, b_v, A_f, lambda_v, xi, u_max;
} PmPhysical;

typedef struct {
    PmPhysical p;
    int n_modes;
    double theta_0;
    int env_dir;
    int64_t seed;
    double theta_resolution, theta_noise, alpha_noise;
    double max_substep;
} PmParams;

typedef struct {
    int n_modes;
    double b[PM_MAX_MODES], omega[PM_MAX_MODES], phi_e[PM_MAX_MODES], a[PM_MAX_MODES], a0;
} PmModes;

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
    PmModes modes;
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

double pm_theta(const PmModel *m);
double pm_dtheta(const PmModel *m);
double pm_alpha(const PmModel *m);
double pm_dalpha(const PmModel *m);
double pm_f_e(const PmModel *m);
double pm_energy(const PmModel *m);

/* building blocks, exposed for tests */
int pm_frequency_roots(double mu, int n, double *roots);
void pm_gauss_legendre(int n, double *x, double *w);
int pm_expm(int n, const double *a, double *out); /* row-major n x n, n <= PM_MAX_DIM + 1 */
void pm_rng_seed(uint64_t s[4], int64_t seed);
double pm_standard_normal(uint64_t s[4]);
void pm_repr(double v, char *buf, size_t n);

#endif
