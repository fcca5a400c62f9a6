/*
 * Numerics of the native plant.  Each function mirrors one in the Python
 * plant (named in its comment) operation for operation where the order of
 * rounding matters, so that the two plants differ only by the last bits of
 * library routines (matrix exponential, inverse, quadrature nodes).  What the
 * blocks share (the beam, the linear algebra, the noise) is in ../common.
 */
#include "model.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "linalg.h"
#include "repr.h"
#include "rng.h"

static const double FRICTION_SLOPES[PM_N_SLOPES] = PM_FRICTION_SLOPES;

/* ---- model.LinearPart ---- */
static int linear_part(const Physical *p, const BeamModes *md, double slope, PmLinear *lin)
{
    int n = md->n_modes + 1, dim = 2 * n;
    double M[PM_MAX_N * PM_MAX_N], Minv[PM_MAX_N * PM_MAX_N];
    memset(M, 0, sizeof M);
    memset(Minv, 0, sizeof Minv);
    for (int i = 0; i < n; i++) {
        M[i * n + i] = 1.0;
        Minv[i * n + i] = 1.0;
    }
    M[0] = md->a0;
    for (int i = 1; i < n; i++) M[i] = M[i * n] = md->a[i - 1];
    if (linalg_solve(n, M, Minv, n) != 0) return -1;
    double K[PM_MAX_N] = {0.0}, C[PM_MAX_N];
    lin->friction_damping = slope * p->A_f * p->lambda_v;
    C[0] = p->kappa_2 + p->b_v + lin->friction_damping;
    for (int i = 1; i < n; i++) {
        K[i] = pow(md->omega[i - 1], 2);
        C[i] = 2 * p->xi * md->omega[i - 1];
    }
    memset(lin, 0, offsetof(PmLinear, friction_damping));
    for (int i = 0; i < n; i++) {
        lin->A[i][n + i] = 1.0;
        for (int j = 0; j < n; j++) {
            /* -Minv @ diag(K) and -Minv @ diag(C) */
            lin->A[n + i][j] = -(Minv[i * n + j] * K[j]);
            lin->A[n + i][n + j] = -(Minv[i * n + j] * C[j]);
        }
        lin->b[n + i] = Minv[i * n + 0] * p->kappa_1;
        lin->d_fric[n + i] = Minv[i * n + 0];
        double dc = Minv[i * n + 0] * p->l;
        for (int j = 1; j < n; j++) dc += Minv[i * n + j] * md->phi_e[j - 1];
        lin->d_contact[n + i] = dc;
    }
    lin->L[0][0] = 1.0;
    for (int i = 1; i < n; i++) lin->L[1][i] = md->phi_e[i - 1] / p->l;
    lin->L[2][n] = 1.0;
    (void)dim;
    return 0;
}

/* ---- model.ExpRK4 ---- */
static int build_scheme(const PmModel *m, double h, int slope, PmScheme *s)
{
    const PmLinear *lin = &m->lins[slope];
    int dim = m->dim, na = dim + 1;
    double aug[(PM_MAX_DIM + 1) * (PM_MAX_DIM + 1)], full[(PM_MAX_DIM + 1) * (PM_MAX_DIM + 1)],
        half[(PM_MAX_DIM + 1) * (PM_MAX_DIM + 1)];
    memset(s, 0, sizeof *s);
    s->h = h;
    s->slope = slope;
    for (int k = 0; k < 2; k++) {
        double f = k == 0 ? h : h / 2;
        memset(aug, 0, sizeof aug);
        for (int i = 0; i < dim; i++) {
            for (int j = 0; j < dim; j++) aug[i * na + j] = lin->A[i][j] * f;
            aug[i * na + dim] = lin->b[i] * f;
        }
        if (linalg_expm(na, aug, k == 0 ? full : half) != 0) return -1;
    }
    double E2[PM_MAX_DIM][PM_MAX_DIM], G2[PM_MAX_DIM];
    for (int i = 0; i < dim; i++) {
        for (int j = 0; j < dim; j++) {
            s->E[i][j] = full[i * na + j];
            E2[i][j] = half[i * na + j];
        }
        s->G[i] = full[i * na + dim];
        G2[i] = half[i * na + dim];
    }
    for (int i = 0; i < dim; i++) {
        double e1 = 0, e2 = 0, h1 = 0, h2 = 0;
        for (int j = 0; j < dim; j++) {
            e1 += s->E[i][j] * lin->d_fric[j];
            e2 += s->E[i][j] * lin->d_contact[j];
            h1 += E2[i][j] * lin->d_fric[j];
            h2 += E2[i][j] * lin->d_contact[j];
        }
        s->Ed1[i] = e1, s->Ed2[i] = e2, s->E2d1[i] = h1, s->E2d2[i] = h2;
    }
    for (int r = 0; r < 3; r++) {
        double lg2 = 0, lg = 0, a1 = 0, a2 = 0, d1 = 0, d2 = 0;
        for (int j = 0; j < dim; j++) {
            double le2 = 0, le = 0;
            for (int k = 0; k < dim; k++) {
                le2 += lin->L[r][k] * E2[k][j];
                le += lin->L[r][k] * s->E[k][j];
            }
            s->LE2[r][j] = le2, s->LE[r][j] = le;
            lg2 += lin->L[r][j] * G2[j];
            lg += lin->L[r][j] * s->G[j];
            a1 += lin->L[r][j] * s->E2d1[j];
            a2 += lin->L[r][j] * s->E2d2[j];
            d1 += lin->L[r][j] * lin->d_fric[j];
            d2 += lin->L[r][j] * lin->d_contact[j];
        }
        s->LG2[r] = lg2, s->LG[r] = lg, s->LE2d1[r] = a1, s->LE2d2[r] = a2, s->Ld1[r] = d1, s->Ld2[r] = d2;
    }
    return 0;
}

static const PmScheme *scheme(PmModel *m, double h, int slope)
{
    for (int i = 0; i < m->n_cached; i++)
        if (m->cache[i]->h == h && m->cache[i]->slope == slope) return m->cache[i];
    if (m->n_cached == PM_CACHE) { /* a host varying its step: start over rather than grow */
        for (int i = 0; i < m->n_cached; i++) free(m->cache[i]);
        m->n_cached = 0;
    }
    PmScheme *s = malloc(sizeof *s);
    if (!s || build_scheme(m, h, slope, s) != 0) {
        free(s);
        return NULL;
    }
    m->cache[m->n_cached++] = s;
    return s;
}

/* ---- model.PlantModel ---- */
static double contact_force(const PmModel *m, double y)
{
    double pen = m->prm.env_dir * (y - m->s.y_e);
    if (pen <= 0.0 || m->s.K_e == 0.0) return 0.0;
    return -m->prm.env_dir * m->s.K_e * m->prm.p.l * pen;
}

static void g(const PmModel *m, double th, double z, double dth, double damping, double *fric, double *fe)
{
    *fric = -m->prm.p.A_f * tanh(m->prm.p.lambda_v * dth) + damping * dth;
    *fe = contact_force(m, th + atan(z));
}

static int slope_index(const PmModel *m, double dtheta)
{
    double a = m->prm.p.lambda_v * dtheta;
    if (a > 20.0 || a < -20.0 || !(m->prm.p.A_f > 0)) return PM_N_SLOPES - 1;
    /* bisect_left over the negated midpoints of the decreasing FRICTION_SLOPES */
    double x = -1.0 / pow(cosh(a), 2);
    int idx = 0;
    for (int j = 0; j + 1 < PM_N_SLOPES; j++)
        if (-(FRICTION_SLOPES[j] + FRICTION_SLOPES[j + 1]) / 2 < x) idx++;
    return idx;
}

static void substep(const PmModel *m, const PmScheme *s, double damping, const double *x, double u,
                    double *x_new, double v_dth[3])
{
    int n = m->n, dim = m->dim;
    double h = s->h;
    double z = 0.0;
    for (int j = 0; j < dim; j++) z += m->lins[0].L[1][j] * x[j];
    double f1, c1, f2, c2, f3, c3, f4, c4, base2[3], v2[3], v3[3], v4[3];
    g(m, x[0], z, x[n], damping, &f1, &c1);
    for (int r = 0; r < 3; r++) {
        double acc = 0.0;
        for (int j = 0; j < dim; j++) acc += s->LE2[r][j] * x[j];
        base2[r] = acc + s->LG2[r] * u;
        v2[r] = base2[r] + (0.5 * h) * (f1 * s->LE2d1[r] + c1 * s->LE2d2[r]);
    }
    g(m, v2[0], v2[1], v2[2], damping, &f2, &c2);
    for (int r = 0; r < 3; r++) v3[r] = base2[r] + (0.5 * h) * (f2 * s->Ld1[r] + c2 * s->Ld2[r]);
    g(m, v3[0], v3[1], v3[2], damping, &f3, &c3);
    for (int r = 0; r < 3; r++) {
        double acc = 0.0;
        for (int j = 0; j < dim; j++) acc += s->LE[r][j] * x[j];
        v4[r] = acc + s->LG[r] * u + h * (f3 * s->LE2d1[r] + c3 * s->LE2d2[r]);
    }
    g(m, v4[0], v4[1], v4[2], damping, &f4, &c4);
    double w = h / 6.0;
    double k1 = w * f1, k2 = w * c1, k3 = 2 * w * (f2 + f3), k4 = 2 * w * (c2 + c3), k5 = w * f4, k6 = w * c4;
    const PmLinear *lin = &m->lins[s->slope];
    for (int i = 0; i < dim; i++) {
        double acc = 0.0;
        for (int j = 0; j < dim; j++) acc += s->E[i][j] * x[j];
        x_new[i] = acc + s->G[i] * u + s->Ed1[i] * k1 + s->Ed2[i] * k2 + s->E2d1[i] * k3 + s->E2d2[i] * k4 +
                   lin->d_fric[i] * k5 + lin->d_contact[i] * k6;
    }
    v_dth[0] = v2[2], v_dth[1] = v3[2], v_dth[2] = v4[2];
}

/* model.PlantModel._advance: halve while the friction slope changes within the step */
static int advance(PmModel *m, double *x, double h, int depth)
{
    int i = slope_index(m, x[m->n]);
    const PmScheme *s = scheme(m, h, i);
    if (!s) return -1;
    double x_new[PM_MAX_DIM], v[3];
    substep(m, s, m->lins[i].friction_damping, x, m->s.u_applied, x_new, v);
    if (depth < PM_MAX_REFINE &&
        (slope_index(m, v[0]) != i || slope_index(m, v[1]) != i || slope_index(m, v[2]) != i)) {
        if (advance(m, x, h / 2, depth + 1) != 0) return -1;
        return advance(m, x, h / 2, depth + 1);
    }
    memcpy(x, x_new, sizeof(double) * (size_t)m->dim);
    return 0;
}

static void tip_z(const PmModel *m, double *z, double *dz)
{
    int n = m->n;
    double a = 0.0, b = 0.0;
    for (int i = 1; i < n; i++) {
        double pe = m->modes.phi_e[i - 1] / m->prm.p.l;
        a += pe * m->s.x[i];
        b += pe * m->s.x[n + i];
    }
    *z = a, *dz = b;
}

double pm_theta(const PmModel *m) { return m->s.x[0]; }
double pm_dtheta(const PmModel *m) { return m->s.x[m->n]; }
double pm_alpha(const PmModel *m)
{
    double z, dz;
    tip_z(m, &z, &dz);
    return atan(z);
}
double pm_dalpha(const PmModel *m)
{
    double z, dz;
    tip_z(m, &z, &dz);
    return dz / (1.0 + z * z);
}
double pm_f_e(const PmModel *m) { return contact_force(m, pm_theta(m) + pm_alpha(m)); }

double pm_energy(const PmModel *m)
{
    int n = m->n;
    const double *v = m->s.x + n, *q = m->s.x + 1;
    double kin = 0.0, pot = 0.0;
    for (int j = 0; j < n; j++) {
        double row = 0.0; /* ((0.5 v) @ M)_j */
        for (int i = 0; i < n; i++) {
            double Mij = i == j ? (i == 0 ? m->modes.a0 : 1.0) : (i == 0 ? m->modes.a[j - 1] : (j == 0 ? m->modes.a[i - 1] : 0.0));
            row += (0.5 * v[i]) * Mij;
        }
        kin += row * v[j];
    }
    for (int i = 0; i < n - 1; i++) pot += pow(m->modes.omega[i], 2) * pow(q[i], 2);
    return kin + 0.5 * pot;
}

/* noisy: draw the sensor noise (once per communication step); without, the quantisation only */
static void measure_with(PmModel *m, int noisy)
{
    double th = pm_theta(m);
    if (noisy && m->prm.theta_noise > 0) th += m->prm.theta_noise * rng_standard_normal(m->s.rng);
    if (m->prm.theta_resolution > 0)
        th = m->prm.theta_resolution * nearbyint(th / m->prm.theta_resolution); /* Python round(): half to even */
    double al = pm_alpha(m);
    if (noisy && m->prm.alpha_noise > 0) al += m->prm.alpha_noise * rng_standard_normal(m->s.rng);
    m->s.theta_meas = th;
    m->s.alpha_meas = al;
}

static void measure(PmModel *m) { measure_with(m, 1); }

/* Physical.check, Sensors.check and PlantModel.__init__, in their order and words */
static int check(const PmParams *prm, char *why, size_t n)
{
    if (physical_check(&prm->p, why, n) != 0) return -1;
    char r[64];
    const char *sn[] = {"theta_resolution", "theta_noise", "alpha_noise"};
    const double sv[] = {prm->theta_resolution, prm->theta_noise, prm->alpha_noise};
    for (int i = 0; i < 3; i++)
        if (!(isfinite(sv[i]) && sv[i] >= 0)) {
            repr_double(sv[i], r, sizeof r);
            snprintf(why, n, "parameter %s = %s must be finite and >= 0", sn[i], r);
            return -1;
        }
    if (prm->n_modes < 1 || prm->n_modes > PM_MAX_MODES) {
        snprintf(why, n, "parameter n_modes = %d must be an integer in 1..5", prm->n_modes);
        return -1;
    }
    if (prm->env_dir != -1 && prm->env_dir != 1) {
        snprintf(why, n, "parameter env_dir = %d must be -1 (wall below) or +1 (wall above)", prm->env_dir);
        return -1;
    }
    if (!isfinite(prm->theta_0)) {
        repr_double(prm->theta_0, r, sizeof r);
        snprintf(why, n, "parameter theta_0 = %s is not finite", r);
        return -1;
    }
    if (!(prm->max_substep > 0 && isfinite(prm->max_substep))) {
        repr_double(prm->max_substep, r, sizeof r);
        snprintf(why, n, "parameter max_substep = %s must be > 0", r);
        return -1;
    }
    return 0;
}

int pm_init(PmModel *m, const PmParams *prm, char *why, size_t why_len)
{
    memset(m, 0, sizeof *m);
    if (check(prm, why, why_len) != 0) return -1;
    m->prm = *prm;
    if (beam_modal_model(&prm->p, prm->n_modes, &m->modes) != 0) {
        snprintf(why, why_len, "no roots of the frequency equation found");
        return -1;
    }
    m->n = prm->n_modes + 1;
    m->dim = 2 * m->n;
    for (int i = 0; i < PM_N_SLOPES; i++)
        if (linear_part(&prm->p, &m->modes, FRICTION_SLOPES[i], &m->lins[i]) != 0) {
            snprintf(why, why_len, "singular mass matrix");
            return -1;
        }
    m->s.x[0] = prm->theta_0;
    rng_seed(m->s.rng, prm->seed);
    measure(m);
    return 0;
}

void pm_free(PmModel *m)
{
    for (int i = 0; i < m->n_cached; i++) free(m->cache[i]);
    m->n_cached = 0;
}

int pm_inputs(PmModel *m, double u, double K_e, double y_e, char *why, size_t why_len)
{
    char r[64];
    if (K_e < 0) {
        repr_double(K_e, r, sizeof r);
        snprintf(why, why_len, "input env_K_e = %s must be >= 0 (0 means no environment)", r);
        return -1;
    }
    double umax = m->prm.p.u_max;
    m->s.u_applied = u > umax ? umax : (u < -umax ? -umax : u);
    m->s.K_e = K_e;
    m->s.y_e = y_e;
    return 0;
}

int pm_step(PmModel *m, double h, double u, double K_e, double y_e, char *why, size_t why_len)
{
    if (pm_inputs(m, u, K_e, y_e, why, why_len) != 0) return -1;
    double ratio = ceil(h / m->prm.max_substep - 1e-9);
    int n_sub = ratio > 1 ? (int)ratio : 1;
    for (int k = 0; k < n_sub; k++)
        if (advance(m, m->s.x, h / n_sub, 0) != 0) {
            snprintf(why, why_len, "matrix exponential failed for step %g s", h / n_sub);
            return -1;
        }
    measure(m);
    return 0;
}

/* ---- the continuous model, for Model Exchange (docs/interop.md) ----
 * x' = A x + b u + d_fric g_f + d_contact f_e, with the friction slope whose
 * damping g adds back (any slope gives the same right-hand side: A holds
 * slope * A_f * lambda_v of damping and g returns it), the inputs of the last
 * pm_inputs, and the state in m->s.x. */
void pm_derivatives(const PmModel *m, double *dx)
{
    const PmLinear *lin = &m->lins[PM_N_SLOPES - 1];
    const double *x = m->s.x;
    int n = m->n, dim = m->dim;
    double z = 0.0;
    for (int j = 0; j < dim; j++) z += lin->L[1][j] * x[j];
    double fric, fe;
    g(m, x[0], z, x[n], lin->friction_damping, &fric, &fe);
    for (int i = 0; i < dim; i++) {
        double acc = 0.0;
        for (int j = 0; j < dim; j++) acc += lin->A[i][j] * x[j];
        dx[i] = acc + lin->b[i] * m->s.u_applied + lin->d_fric[i] * fric + lin->d_contact[i] * fe;
    }
}

/* where the right-hand side changes its law, as functions that cross 0 there
 * and are away from 0 at rest (a solver cannot locate a root of a function
 * that stays at 0):
 *  z[0], contact: the penetration env_dir (y - y_e), whose sign switches the
 *        wall's spring on and off (contact_force has a kink at 0); 1 while
 *        env_K_e = 0 (no wall);
 *  z[1], friction: (lambda_v dtheta)^2 - 1, where the tanh friction law passes
 *        between its steep, viscous-like part (|lambda_v dtheta| < 1) and its
 *        saturated, Coulomb part; the co-simulation integrator switches its
 *        friction linearisation in the same region (slope_index). */
void pm_indicators(const PmModel *m, double z[PM_NZ])
{
    double pen = m->prm.env_dir * (pm_theta(m) + pm_alpha(m) - m->s.y_e);
    z[0] = m->s.K_e == 0.0 ? 1.0 : pen;
    double a = m->prm.p.lambda_v * pm_dtheta(m);
    z[1] = a * a - 1.0;
}

void pm_measure_clean(PmModel *m) { measure_with(m, 0); }
