/*
 * The force observer in C: the EKF on v = [theta', theta, alpha', alpha, f_e]
 * with the one-mode model and a random-walk force, contact detection with
 * hysteresis and a release time, and the snapshot and RLS environment
 * estimators of components/observer/model.py, with its names, its equations
 * and its discretisation (model.c's header comment follows its derivation).
 */
#ifndef SLFM_OBSERVER_MODEL_H
#define SLFM_OBSERVER_MODEL_H

#include <stddef.h>

#include "config.h" /* OB_N_SLOPES, OB_FRICTION_SLOPES: model.py's FRICTION_SLOPES (config.py) */
#include "physical.h"

#define OB_DIM 5   /* v = [theta', theta, alpha', alpha, f_e] */
#define OB_PLANS 2 /* step sizes whose plans are kept (a master alternating two sizes) */
#define OB_MAX_SUBSTEPS 1000000 /* of max_substep in one step; more is refused */

/* the arguments of ObserverModel.__init__ */
typedef struct {
    Physical p;
    int static_correction;
    double q_f, sigma_ddtheta, sigma_ddalpha, r_theta, r_alpha, f_threshold, f_threshold_off;
    int env_estimator;
    double forgetting, max_substep, theta_0, alpha_0, leave_speed, t_release, rls_lag;
} ObParams;

/* _Lawson: one Lawson-RK4 substep of length h for one friction share c */
typedef struct {
    double h, lam, cl;
    double p[OB_DIM + 1], q[OB_DIM + 1]; /* rows giving the stage speeds */
    double beta, gamma;
    double T[16][OB_DIM + OB_DIM * OB_DIM]; /* [v+, F.ravel()] = w @ T */
} ObLawson;

/* _Plan: what a step of length h needs */
typedef struct {
    double h;
    int n;
    ObLawson schemes[OB_N_SLOPES];
    double Q[OB_DIM][OB_DIM];
} ObPlan;

/* everything that changes while stepping: what an FMU state must hold */
typedef struct {
    double x[OB_DIM];
    double P[OB_DIM][OB_DIM];
    int contact;
    double t_below, y_e_hat, K_e_hat, y_on;
    double rls_theta[2], rls_P[3]; /* [K_e, K_e (y_e - y_on)] and (p00, p01, p11) */
} ObState;

typedef struct {
    ObParams prm;
    double zeta[13], omega1, stiffness_scale, l;
    /* v' = A v + b u + g tanh(lambda_v theta') */
    double A[OB_DIM][OB_DIM], b[OB_DIM], g[OB_DIM], lam;
    int has_friction;
    double R[2][2];
    double rls_P0[3];
    ObPlan plans[OB_PLANS];
    int n_plans, next_plan;
    int fma_hardware; /* the step's copy compiled for FMA instructions runs (model.c) */
    ObState s;
} ObModel;

/* 0 on success; otherwise why[] names the parameter and its value, in the Python model's words */
int ob_init(ObModel *m, const ObParams *prm, char *why, size_t why_len);
/* One step of length h > 0: u applied over it, readings at its end */
int ob_step(ObModel *m, double h, double u, double theta_meas, double alpha_meas, char *why, size_t why_len);

/* what changes while stepping (an FMU state copies it) */
ObState *ob_state(ObModel *m);
size_t ob_model_size(void);

double ob_f_e_std(const ObModel *m);

/* building blocks, exposed for tests */
/* the discrete map over h from v and its Jacobian F (row-major 5 x 5) */
int ob_transition(ObModel *m, const double *v, double u, double h, double *v_next, double *F);
/* one_mode with the optional static correction: zeta[1..12], and the scale applied */
int ob_corrected_model(const Physical *p, int static_correction, double zeta[13], double *omega1, double *scale);

#endif
