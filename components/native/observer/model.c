/*
 * EKF force observer and environment estimator: components/observer/model.py
 * in C, function for function (each section names its Python counterpart),
 * operation for operation where the order of rounding matters, so that the
 * two observers differ only by the last bits of library routines (matrix
 * products, the beam's root and quadrature nodes).
 *
 * The derivation, as in model.py:
 *
 * State v = [theta', theta, alpha', alpha, f_e].  The transition is the
 * one-mode control model (components/onemode.py) with f_e a random walk:
 * v' = A v + b u + g tanh(lambda_v theta'), linear but for the tanh friction,
 * which acts along the fixed direction g and depends on the one coordinate
 * theta'.  It is integrated over the communication step (in substeps of at
 * most max_substep) with the exponential (Lawson) RK4 scheme the plant uses:
 * the linear part and the held voltage exactly, from matrix exponentials
 * computed once per step size, and only the scalar friction by RK4.  Near zero
 * hub speed the friction is a stiff damper, so a share c of its slope (the
 * FRICTION_SLOPES value nearest sech^2(lambda_v theta') at the substep's
 * start) is moved into the exact linear part and the RK4 sees the remainder
 * rho(s) = tanh(lambda_v s) - c lambda_v s.  Every RK4 stage is then one
 * scalar (the stage's theta'), and F, the exact Jacobian of the discrete map
 * (chain rule through the stages), is E plus rank-one terms along E g, E2 g
 * and g: the covariance sees the same linearisation as the state.
 *
 * Measurements are theta and alpha (H constant, selecting entries 1 and 3).
 * The filter's algebra is model.py's fast path, the one its FMU runs:
 * filterpy's ExtendedKalmanFilter predict (x = f(x), P = F P F^T + Q) and
 * update with P H^T and H P H^T as slices of P, S = H P H^T + R inverted in
 * closed form, K = P H^T S^-1, x += K (z - H x), and the covariance update
 * P - K (P H^T)^T, symmetrised (filterpy's Joseph form has that value for the
 * optimal gain; model.py's tests check the fast path against filterpy's own
 * predict/update to rounding).
 *
 * Timing: u is the voltage applied over the step, the readings are taken at
 * its end, so the posterior belongs to t + h.
 *
 * Static correction: the one-mode static tip compliance phi_1e^2/omega_1^2 is
 * 2.9 % below the cantilever's l^3/(3 EI); with static_correction the modal
 * stiffness omega_1^2 (in zeta_2 and zeta_6) is scaled so the two agree; the
 * damping 2 xi omega_1 stays.
 *
 * Environment: contact switches on when |f_e_hat| > f_threshold and off after
 * |f_e_hat| stayed below f_threshold_off for t_release.  Estimator 0 takes a
 * snapshot y_e_hat = y_hat at onset and then K_e_hat = -f_e_hat/(l (y_hat -
 * y_e_hat)); estimator 1 is an RLS with forgetting on f_e_hat = K_e l (y_e -
 * y) with regressor [-l (y - rls_lag y' - y_on), l], restarted at each onset.
 * Both skip samples at noise level and samples where the tip leaves the wall
 * faster than leave_speed (model.py's module doc says why).
 */
#include "model.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "linalg.h"
#include "onemode.h"
#include "repr.h"

/* Every a * b + c below is rounded twice, as in Python; only the explicit
 * fma() calls fuse.  A compiler targeting FMA hardware must not contract. */
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#elif defined(__GNUC__)
#pragma GCC optimize("fp-contract=off")
#endif

static const double FRICTION_SLOPES[OB_N_SLOPES] = OB_FRICTION_SLOPES;

/* The step runs some 800 fused multiply-adds.  As libm calls they cost ten
 * times the step's other work, so where GCC or clang can compile a copy for
 * FMA hardware the step is built twice, with the same source and the same
 * bits (fma() is exact either way), and the copy is chosen at run time.
 * -DOB_NO_FMA_COPY builds the portable step alone. */
#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__)) && !defined(OB_NO_FMA_COPY)
#define OB_FMA_COPY 1
#define OB_HOT static inline __attribute__((always_inline))
#else
#define OB_HOT static
#endif

/* ---- model.corrected_model (common/onemode.c: onemode.one_mode) ---- */
int ob_corrected_model(const Physical *p, int static_correction, double z[13], double *omega1, double *scale)
{
    OneMode om;
    if (one_mode(p, &om) != 0) return -1;
    memcpy(z, om.zeta, sizeof om.zeta);
    *omega1 = om.omega1;
    *scale = 1.0;
    if (static_correction) {
        double s = (pow(om.phi1e, 2) / pow(om.omega1, 2)) / (pow(p->l, 3) / (3.0 * p->EI));
        /* zeta_4 and zeta_8 hold the damping 2 xi omega_1, which stays as it is */
        z[2] *= s;
        z[6] *= s;
        *omega1 = om.omega1 * sqrt(s);
        *scale = s;
    }
    return 0;
}

/* ---- numpy's products, in the order they round ----
 * model.py's matrix products are numpy.dot, which hands them to OpenBLAS; on
 * x86-64 with FMA its kernels fuse multiply and add, each in a fixed order.
 * The observer's outputs include quotients that amplify the last bits of the
 * state (K_e_hat = -f_e_hat/(l (y_hat - y_e_hat)) with a denominator of a few
 * mrad), so the products below take the same order (checked bit for bit
 * against numpy by tests/test_native_observer.py).  fma() is exact by
 * definition, so these results do not depend on the machine. */

/* E @ g for a 5 x 5 E, as numpy's matrix-vector product (OpenBLAS dgemv_t):
 * the first four products summed pairwise by lanes, the fifth fused in */
OB_HOT double row_dot5(const double *a, const double *x)
{
    double p0 = a[0] * x[0], p1 = a[1] * x[1], p2 = a[2] * x[2], p3 = a[3] * x[3];
    return fma(a[4], x[4], (p0 + p2) + (p1 + p3));
}

/* w @ T for w of 16 and T of 16 x 30, as numpy's vector-matrix product
 * (OpenBLAS dgemv_n): outputs in groups of four rows take the columns four at
 * a time (the second product rounded, the first fused onto it, the next two
 * fused in), the last two outputs one fused chain */
OB_HOT void vecmat_16x30(const double *w, const double T[16][OB_DIM + OB_DIM * OB_DIM], double *r)
{
    enum { M = OB_DIM + OB_DIM * OB_DIM, M4 = M & ~3 };
    for (int j = 0; j < M4; j++) {
        double y = 0.0;
        for (int b = 0; b < 16; b += 4) {
            double s = fma(T[b][j], w[b], T[b + 1][j] * w[b + 1]);
            s = fma(T[b + 2][j], w[b + 2], s);
            s = fma(T[b + 3][j], w[b + 3], s);
            y = y + s;
        }
        r[j] = y;
    }
    for (int j = M4; j < M; j++) {
        double s = 0.0;
        for (int i = 0; i < 16; i++) s = fma(T[i][j], w[i], s);
        r[j] = s;
    }
}

/* ---- model._Lawson ---- */
static int lawson_init(ObLawson *s, const ObModel *m, double c, double h)
{
    enum { NA = OB_DIM + 1 };
    double aug[NA * NA] = {0}, half[NA * NA], full[NA * NA];
    for (int i = 0; i < OB_DIM; i++) {
        for (int j = 0; j < OB_DIM; j++) aug[i * NA + j] = m->A[i][j];
        aug[i * NA + 0] += c * m->lam * m->g[i]; /* A_c = A with c lambda_v g added to column 0 */
        aug[i * NA + OB_DIM] = m->b[i];          /* [[A_c, b], [0, 0]]: the held voltage exactly */
    }
    for (int i = 0; i < NA * NA; i++) aug[i] = aug[i] * (h / 2);
    if (linalg_expm_taylor(NA, aug, half) != 0) return -1;
    linalg_matmul_fused(NA, half, half, full);
    double E[OB_DIM][OB_DIM], E2[OB_DIM][OB_DIM], G[OB_DIM], G2[OB_DIM], Eg[OB_DIM], E2g[OB_DIM];
    for (int i = 0; i < OB_DIM; i++) {
        for (int j = 0; j < OB_DIM; j++) {
            E[i][j] = full[i * NA + j];
            E2[i][j] = half[i * NA + j];
        }
        G[i] = full[i * NA + OB_DIM];
        G2[i] = half[i * NA + OB_DIM];
    }
    for (int i = 0; i < OB_DIM; i++) {
        Eg[i] = row_dot5(E[i], m->g);
        E2g[i] = row_dot5(E2[i], m->g);
    }
    s->h = h, s->lam = m->lam, s->cl = c * m->lam;
    for (int j = 0; j < OB_DIM; j++) s->p[j] = E2[0][j], s->q[j] = E[0][j];
    s->p[OB_DIM] = G2[0], s->q[OB_DIM] = G[0];
    s->beta = E2g[0], s->gamma = m->g[0];
    /* One product gives both v+ and F: with
     *   w = [v, u, h/6 rho1, h/3 (rho2 + rho3), h/6 rho4, coef_1..coef_6, 1]
     * v+ = [E, G, E g, E2 g, g] @ w[:9] and F = E + sum_k coef_k col_k row_k^T
     * (flattened), so [v+, F.ravel()] = w @ T. */
    memset(s->T, 0, sizeof s->T);
    for (int i = 0; i < OB_DIM; i++) {
        for (int j = 0; j < OB_DIM; j++) s->T[j][i] = E[i][j];
        s->T[5][i] = G[i], s->T[6][i] = Eg[i], s->T[7][i] = E2g[i], s->T[8][i] = m->g[i];
    }
    static const double e0[OB_DIM] = {1.0, 0.0, 0.0, 0.0, 0.0};
    const double *cols[6] = {Eg, E2g, E2g, m->g, m->g, m->g};
    const double *rows[6] = {e0, e0, E2[0], e0, E2[0], E[0]};
    for (int k = 0; k < 6; k++)
        for (int i = 0; i < OB_DIM; i++)
            for (int j = 0; j < OB_DIM; j++) s->T[9 + k][OB_DIM + i * OB_DIM + j] = cols[k][i] * rows[k][j];
    for (int i = 0; i < OB_DIM; i++)
        for (int j = 0; j < OB_DIM; j++) s->T[15][OB_DIM + i * OB_DIM + j] = E[i][j];
    return 0;
}

/* _Lawson.__call__: (v+, F) from v */
OB_HOT void lawson_step(const ObLawson *s, const double *v, double u, double *v_next, double F[OB_DIM][OB_DIM])
{
    double lam = s->lam, cl = s->cl, h = s->h;
    double v0 = v[0], v1 = v[1], v2 = v[2], v3 = v[3], v4 = v[4];
    const double *p = s->p, *q = s->q;
    double a = p[0] * v0 + p[1] * v1 + p[2] * v2 + p[3] * v3 + p[4] * v4 + p[5] * u;
    double b = q[0] * v0 + q[1] * v1 + q[2] * v2 + q[3] * v3 + q[4] * v4 + q[5] * u;
    double hb = h * s->beta, hg = h * s->gamma;
    double t = tanh(lam * v0);
    double r1 = t - cl * v0, d1 = lam * (1.0 - t * t) - cl; /* rho and rho' of each stage */
    double st = a + 0.5 * hb * r1;
    t = tanh(lam * st);
    double r2 = t - cl * st, d2 = lam * (1.0 - t * t) - cl;
    st = a + 0.5 * hg * r2;
    t = tanh(lam * st);
    double r3 = t - cl * st, d3 = lam * (1.0 - t * t) - cl;
    st = b + hb * r3;
    t = tanh(lam * st);
    double r4 = t - cl * st, d4 = lam * (1.0 - t * t) - cl;
    double h6 = h / 6.0, h3 = h / 3.0;
    /* d s_k / d v as combinations of e0, E2[0], E[0]:
     *   ds2 = a2 e0 + E2[0], ds3 = a3 e0 + b3 E2[0], ds4 = m a3 e0 + m b3 E2[0] + E[0] */
    double a2 = 0.5 * hb * d1;
    double k = 0.5 * hg * d2;
    double a3 = k * a2, b3 = 1.0 + k;
    double mm = hb * d3;
    double w4 = h6 * d4;
    const double w[16] = {v0, v1, v2, v3, v4, u, h6 * r1, h3 * (r2 + r3), h6 * r4, h6 * d1,
                          h3 * (d2 * a2 + d3 * a3), h3 * (d2 + d3 * b3), w4 * mm * a3, w4 * mm * b3, w4, 1.0};
    double r[OB_DIM + OB_DIM * OB_DIM];
    vecmat_16x30(w, s->T, r);
    memcpy(v_next, r, sizeof(double) * OB_DIM);
    memcpy(F, r + OB_DIM, sizeof(double) * OB_DIM * OB_DIM);
}

/* ---- ObserverModel._process_noise ---- */
static void process_noise(const ObModel *m, double h, double Q[OB_DIM][OB_DIM])
{
    double s_th = m->prm.sigma_ddtheta, s_al = m->prm.sigma_ddalpha;
    /* the accelerations get a random value held over each step (the "discrete
     * white noise acceleration" model): effect on [rate, angle] */
    double gam[2] = {h, 0.5 * h * h};
    memset(Q, 0, sizeof(double) * OB_DIM * OB_DIM);
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 2; j++) {
            double pair = gam[i] * gam[j];
            Q[i][j] = pow(s_th, 2) * pair;
            Q[2 + i][2 + j] = pow(s_al, 2) * pair;
        }
    Q[4][4] = m->prm.q_f * h; /* continuous random walk of the force */
}

/* ---- ObserverModel._plan: the substeps and Q for a step of length h ---- */
/* NULL if the matrix exponential is not finite */
static const ObPlan *plan_for(ObModel *m, double h)
{
    for (int i = 0; i < m->n_plans; i++)
        if (m->plans[i].h == h) return &m->plans[i];
    ObPlan *pl;
    if (m->n_plans < OB_PLANS) {
        pl = &m->plans[m->n_plans++];
    } else { /* a host varying its step: overwrite the oldest */
        pl = &m->plans[m->next_plan];
        m->next_plan = (m->next_plan + 1) % OB_PLANS;
    }
    double ratio = ceil(h / m->prm.max_substep - 1e-9);
    pl->n = ratio > 1 ? (int)ratio : 1;
    double hs = h / pl->n;
    pl->h = NAN; /* not a valid plan until it is complete */
    for (int i = 0; i < OB_N_SLOPES; i++)
        if (lawson_init(&pl->schemes[i], m, FRICTION_SLOPES[i], hs) != 0) return NULL;
    process_noise(m, h, pl->Q);
    pl->h = h;
    return pl;
}

/* the share nearest sech^2(lambda_v theta'): bisect_left over the negated
 * midpoints of the decreasing FRICTION_SLOPES */
OB_HOT int slope_index(const ObModel *m, double dtheta)
{
    if (!m->has_friction) return OB_N_SLOPES - 1;
    double t = tanh(m->lam * dtheta), x = t * t - 1.0;
    int idx = 0;
    for (int j = 0; j + 1 < OB_N_SLOPES; j++)
        if (-(FRICTION_SLOPES[j] + FRICTION_SLOPES[j + 1]) / 2 < x) idx++;
    return idx;
}

/* ---- ObserverModel._propagate ---- */
OB_HOT void propagate(const ObModel *m, const ObPlan *pl, const double *v0, double u, double *x,
                      double F[OB_DIM][OB_DIM])
{
    double v[OB_DIM], Fs[OB_DIM][OB_DIM], prod[OB_DIM][OB_DIM];
    memcpy(v, v0, sizeof v);
    for (int i = 0; i < pl->n; i++) {
        lawson_step(&pl->schemes[slope_index(m, v[0])], v, u, x, Fs);
        if (i == 0) {
            memcpy(F, Fs, sizeof Fs);
        } else {
            linalg_matmul_fused(OB_DIM, &Fs[0][0], &F[0][0], &prod[0][0]);
            memcpy(F, prod, sizeof prod);
        }
        memcpy(v, x, sizeof v);
    }
}

int ob_transition(ObModel *m, const double *v, double u, double h, double *v_next, double *F)
{
    const ObPlan *pl = h > 0 ? plan_for(m, h) : NULL;
    if (!pl) return -1;
    propagate(m, pl, v, u, v_next, (double (*)[OB_DIM])F);
    return 0;
}

/* ---- ObserverModel._fast_predict_update: filterpy's predict() then update(z, H) ---- */
OB_HOT int predict_update(ObModel *m, const ObPlan *pl, double u, double z0, double z1)
{
    ObState *s = &m->s;
    double v[OB_DIM], F[OB_DIM][OB_DIM], FP[OB_DIM][OB_DIM], P[OB_DIM][OB_DIM];
    propagate(m, pl, s->x, u, v, F);
    /* P = F P F^T + Q */
    double FT[OB_DIM][OB_DIM];
    for (int i = 0; i < OB_DIM; i++)
        for (int j = 0; j < OB_DIM; j++) FT[i][j] = F[j][i];
    linalg_matmul_fused(OB_DIM, &F[0][0], &s->P[0][0], &FP[0][0]);
    linalg_matmul_fused(OB_DIM, &FP[0][0], &FT[0][0], &P[0][0]);
    for (int i = 0; i < OB_DIM; i++)
        for (int j = 0; j < OB_DIM; j++) P[i][j] = P[i][j] + pl->Q[i][j];
    /* S = H P H^T + R and y = z - H x, with H selecting entries 1 and 3 */
    double s00 = P[1][1] + m->R[0][0], s01 = P[1][3] + m->R[0][1];
    double s10 = P[3][1] + m->R[1][0], s11 = P[3][3] + m->R[1][1];
    double det = s00 * s11 - s01 * s10;
    if (det == 0.0) return -1; /* Python: float division by zero */
    double SI[2][2] = {{s11 / det, -s01 / det}, {-s10 / det, s00 / det}};
    double PHT[OB_DIM][2], K[OB_DIM][2];
    for (int i = 0; i < OB_DIM; i++) {
        PHT[i][0] = P[i][1], PHT[i][1] = P[i][3];
        K[i][0] = fma(PHT[i][1], SI[1][0], PHT[i][0] * SI[0][0]);
        K[i][1] = fma(PHT[i][1], SI[1][1], PHT[i][0] * SI[0][1]);
    }
    double y0 = z0 - v[1], y1 = z1 - v[3];
    for (int i = 0; i < OB_DIM; i++) s->x[i] = v[i] + fma(K[i][0], y0, K[i][1] * y1); /* K @ y as numpy */
    /* (I - K H) P: the Joseph form's value for the optimal K */
    double Pn[OB_DIM][OB_DIM];
    for (int i = 0; i < OB_DIM; i++)
        for (int j = 0; j < OB_DIM; j++) Pn[i][j] = P[i][j] - fma(K[i][1], PHT[j][1], K[i][0] * PHT[j][0]);
    /* that form leaves rounding's antisymmetric part undamped: symmetrise */
    for (int i = 0; i < OB_DIM; i++)
        for (int j = 0; j < OB_DIM; j++) s->P[i][j] = 0.5 * (Pn[i][j] + Pn[j][i]);
    return 0;
}

/* ---- ObserverModel._environment ---- */
OB_HOT int environment(ObModel *m, double h)
{
    ObState *s = &m->s;
    const double *x = s->x;
    double f = x[4], y = x[1] + x[3], dy = x[0] + x[2];
    int was = s->contact;
    if (!was && fabs(f) > m->prm.f_threshold) {
        s->contact = 1;
        s->t_below = 0.0;
    } else if (was) {
        /* a sudden force step makes the estimate ring for a few tens of ms, briefly below
         * f_threshold_off: contact ends only after t_release below it without a break */
        s->t_below = fabs(f) < m->prm.f_threshold_off ? s->t_below + h : 0.0;
        if (s->t_below >= m->prm.t_release - 1e-12) s->contact = 0;
    }
    if (!s->contact) return 0;
    double l = m->l;
    if (!was) { /* onset */
        if (m->prm.env_estimator == 0) s->y_e_hat = y;
        s->y_on = y;
        s->rls_theta[0] = s->rls_theta[1] = 0.0;
        memcpy(s->rls_P, m->rls_P0, sizeof s->rls_P);
    }
    /* samples the estimators do not use: the tip pulling out of the wall, where the lagging
     * force estimate reads high for the current y, and a force at noise level */
    if ((f * dy > 0.0 && fabs(dy) > m->prm.leave_speed) || fabs(f) < m->prm.f_threshold_off) return 0;
    if (m->prm.env_estimator == 0) {
        double d = y - s->y_e_hat;
        /* the quotient is noise until the tip is clearly past the snapshot, and a spring
         * that pulls (K_e < 0) is not what the model describes */
        if (fabs(d) > 1e-3 && -f / (l * d) > 0.0) s->K_e_hat = -f / (l * d);
        return 0;
    }
    /* f_e_hat trails f_e by about rls_lag: f_e_hat(t) ~ K_e l (y_e - y(t - rls_lag)) */
    double ph0 = -l * (y - m->prm.rls_lag * dy - s->y_on), ph1 = l;
    double p00 = s->rls_P[0], p01 = s->rls_P[1], p11 = s->rls_P[2];
    double t0 = s->rls_theta[0], t1 = s->rls_theta[1];
    double lam = m->prm.forgetting;
    double Pp0 = p00 * ph0 + p01 * ph1, Pp1 = p01 * ph0 + p11 * ph1; /* P phi */
    double den = lam + ph0 * Pp0 + ph1 * Pp1;
    if (den == 0.0) return -1;
    double g0 = Pp0 / den, g1 = Pp1 / den;
    double e = f - (ph0 * t0 + ph1 * t1);
    t0 = t0 + g0 * e, t1 = t1 + g1 * e;
    /* P <- (P - gain (P phi)^T) / lambda, symmetrised */
    double n00 = (p00 - g0 * Pp0) / lam;
    double n01 = 0.5 * ((p01 - g0 * Pp1) + (p01 - g1 * Pp0)) / lam;
    double n11 = (p11 - g1 * Pp1) / lam;
    /* without excitation forgetting inflates P without bound; capping its trace at the
     * restart prior's keeps the next transient sane */
    double tr = n00 + n11, tr0 = m->rls_P0[0] + m->rls_P0[2];
    if (tr > tr0) {
        double sc = tr0 / tr;
        n00 = n00 * sc, n01 = n01 * sc, n11 = n11 * sc;
    }
    s->rls_theta[0] = t0, s->rls_theta[1] = t1;
    s->rls_P[0] = n00, s->rls_P[1] = n01, s->rls_P[2] = n11;
    if (t0 > 1e-6) {
        s->K_e_hat = t0;
        s->y_e_hat = s->y_on + t1 / t0;
    }
    return 0;
}

/* ---- ObserverModel.__init__'s checks, in its order and words ---- */
static int fail(char *why, size_t n, const char *name, double v, const char *rule)
{
    char r[64];
    repr_double(v, r, sizeof r);
    snprintf(why, n, "parameter %s = %s %s", name, r, rule);
    return -1;
}

static int check(const ObParams *prm, char *why, size_t n)
{
    if (physical_check(&prm->p, why, n) != 0) return -1;
    struct { const char *name; double v; } fin[] = {
        {"q_f", prm->q_f}, {"sigma_ddtheta", prm->sigma_ddtheta}, {"sigma_ddalpha", prm->sigma_ddalpha},
        {"r_theta", prm->r_theta}, {"r_alpha", prm->r_alpha}, {"f_threshold", prm->f_threshold},
        {"f_threshold_off", prm->f_threshold_off}, {"forgetting", prm->forgetting},
        {"max_substep", prm->max_substep}, {"theta_0", prm->theta_0}, {"alpha_0", prm->alpha_0},
        {"leave_speed", prm->leave_speed}, {"t_release", prm->t_release}, {"rls_lag", prm->rls_lag}};
    for (size_t i = 0; i < sizeof fin / sizeof *fin; i++)
        if (!isfinite(fin[i].v)) return fail(why, n, fin[i].name, fin[i].v, "is not finite");
    struct { const char *name; double v; } ge0[] = {
        {"q_f", prm->q_f}, {"sigma_ddtheta", prm->sigma_ddtheta}, {"sigma_ddalpha", prm->sigma_ddalpha},
        {"leave_speed", prm->leave_speed}, {"t_release", prm->t_release}, {"rls_lag", prm->rls_lag}};
    for (size_t i = 0; i < sizeof ge0 / sizeof *ge0; i++)
        if (ge0[i].v < 0) return fail(why, n, ge0[i].name, ge0[i].v, "must be >= 0");
    struct { const char *name; double v; } gt0[] = {
        {"r_theta", prm->r_theta}, {"r_alpha", prm->r_alpha}, {"f_threshold", prm->f_threshold},
        {"max_substep", prm->max_substep}};
    for (size_t i = 0; i < sizeof gt0 / sizeof *gt0; i++)
        if (gt0[i].v <= 0) return fail(why, n, gt0[i].name, gt0[i].v, "must be > 0");
    if (!(0 <= prm->f_threshold_off && prm->f_threshold_off <= prm->f_threshold)) {
        char a[64], b[64];
        repr_double(prm->f_threshold_off, a, sizeof a);
        repr_double(prm->f_threshold, b, sizeof b);
        snprintf(why, n, "parameter f_threshold_off = %s N must be in [0, f_threshold = %s N] (hysteresis)", a, b);
        return -1;
    }
    if (prm->env_estimator != 0 && prm->env_estimator != 1) {
        snprintf(why, n, "parameter env_estimator = %d must be 0 (snapshot) or 1 (RLS)", prm->env_estimator);
        return -1;
    }
    if (!(0 < prm->forgetting && prm->forgetting <= 1)) return fail(why, n, "forgetting", prm->forgetting,
                                                                     "must be in (0, 1]");
    return 0;
}

int ob_init(ObModel *m, const ObParams *prm, char *why, size_t why_len)
{
    memset(m, 0, sizeof *m);
    if (check(prm, why, why_len) != 0) return -1;
    m->prm = *prm;
    m->l = prm->p.l;
#ifdef OB_FMA_COPY
    __builtin_cpu_init();
    m->fma_hardware = __builtin_cpu_supports("fma") ? 1 : 0;
#endif
    double mu = prm->p.m_p / (prm->p.rho_A * prm->p.l);
    if (!(mu >= 0 && isfinite(mu))) {
        char r[64];
        repr_double(mu, r, sizeof r);
        snprintf(why, why_len, "tip mass ratio mu = %s must be finite and >= 0", r);
        return -1;
    }
    double *z = m->zeta;
    if (ob_corrected_model(&prm->p, prm->static_correction != 0, z, &m->omega1, &m->stiffness_scale) != 0) {
        snprintf(why, why_len, "no root of the beam's frequency equation found");
        return -1;
    }
    /* v' = A v + b u + g tanh(lambda_v theta'), v = [theta', theta, alpha', alpha, f_e] */
    const double A0[OB_DIM] = {z[3], 0.0, z[4], z[2], z[11]}, A2[OB_DIM] = {z[7], 0.0, z[8], z[6], z[12]};
    memcpy(m->A[0], A0, sizeof A0);
    memcpy(m->A[2], A2, sizeof A2);
    m->A[1][0] = 1.0;
    m->A[3][2] = 1.0;
    m->b[0] = z[1], m->b[2] = z[5];
    m->g[0] = z[9], m->g[2] = z[10];
    m->lam = prm->p.lambda_v;
    m->has_friction = (m->g[0] != 0.0 || m->g[2] != 0.0) && m->lam != 0.0;
    m->R[0][0] = pow(prm->r_theta, 2);
    m->R[1][1] = pow(prm->r_alpha, 2);
    ObState *s = &m->s;
    s->x[1] = prm->theta_0;
    s->x[3] = prm->alpha_0;
    /* initial uncertainty: at rest, near the first reading, no force known */
    s->P[0][0] = pow(0.1, 2);
    s->P[1][1] = pow(prm->r_theta, 2);
    s->P[2][2] = pow(0.1, 2);
    s->P[3][3] = pow(prm->r_alpha, 2);
    s->P[4][4] = pow(0.05, 2);
    /* an RLS restart forgets what it knew: wide prior on K_e [N/m] and on K_e (y_e - y_on) [N/m rad] */
    m->rls_P0[0] = pow(100.0, 2);
    m->rls_P0[1] = 0.0;
    m->rls_P0[2] = pow(10.0, 2);
    s->rls_P[0] = 1.0, s->rls_P[1] = 0.0, s->rls_P[2] = 1.0;
    return 0;
}

/* ---- ObserverModel.step ---- */
OB_HOT int step_body(ObModel *m, const ObPlan *pl, double h, double u, double z0, double z1)
{
    return predict_update(m, pl, u, z0, z1) != 0 || environment(m, h) != 0 ? -1 : 0;
}

static int step_plain(ObModel *m, const ObPlan *pl, double h, double u, double z0, double z1)
{
    return step_body(m, pl, h, u, z0, z1);
}

#ifdef OB_FMA_COPY
__attribute__((target("fma"))) static int step_fma(ObModel *m, const ObPlan *pl, double h, double u, double z0,
                                                   double z1)
{
    return step_body(m, pl, h, u, z0, z1);
}
#endif

static int advance(ObModel *m, const ObPlan *pl, double h, double u, double z0, double z1)
{
#ifdef OB_FMA_COPY
    if (m->fma_hardware) return step_fma(m, pl, h, u, z0, z1);
#endif
    return step_plain(m, pl, h, u, z0, z1);
}

int ob_step(ObModel *m, double h, double u, double theta_meas, double alpha_meas, char *why, size_t why_len)
{
    char r[64];
    if (!(h > 0)) {
        repr_double(h, r, sizeof r);
        snprintf(why, why_len, "step size h = %s must be > 0", r);
        return -1;
    }
    if (ceil(h / m->prm.max_substep - 1e-9) > OB_MAX_SUBSTEPS) { /* Python would loop for hours */
        char r2[64];
        repr_double(h, r, sizeof r);
        repr_double(m->prm.max_substep, r2, sizeof r2);
        snprintf(why, why_len, "step size h = %s s needs more than %d substeps of max_substep = %s s", r,
                 OB_MAX_SUBSTEPS, r2);
        return -1;
    }
    const ObPlan *pl = plan_for(m, h);
    if (!pl) { /* where Python's expm_taylor fails on an infinite norm */
        snprintf(why, why_len, "cannot convert float infinity to integer");
        return -1;
    }
    if (advance(m, pl, h, u, theta_meas, alpha_meas) != 0) {
        snprintf(why, why_len, "float division by zero");
        return -1;
    }
    return 0;
}

ObState *ob_state(ObModel *m) { return &m->s; }
size_t ob_model_size(void) { return sizeof(ObModel); }

double ob_f_e_std(const ObModel *m) { return sqrt(fmax(0.0, m->s.P[4][4])); }
