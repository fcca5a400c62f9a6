/*
 * Numerics of the native plant.  Each function mirrors one in the Python
 * plant (named in its comment) operation for operation where the order of
 * rounding matters, so that the two plants differ only by the last bits of
 * library routines (matrix exponential, inverse, quadrature nodes).
 */
#include "model.h"

#include <float.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const double FRICTION_SLOPES[PM_N_SLOPES] = PM_FRICTION_SLOPES;
#define GAUSS_N PM_GAUSS_N /* beam.py's quadrature order, from the build */

/* ---- formatting as Python's repr(float), for messages that match the Python plant's ---- */
void pm_repr(double v, char *buf, size_t n)
{
    if (isnan(v)) {
        snprintf(buf, n, "nan");
        return;
    }
    if (isinf(v)) {
        snprintf(buf, n, v > 0 ? "inf" : "-inf");
        return;
    }
    char tmp[64];
    int p = 1;
    for (; p < 17; p++) {
        snprintf(tmp, sizeof tmp, "%.*e", p - 1, v);
        if (strtod(tmp, NULL) == v) break;
    }
    snprintf(tmp, sizeof tmp, "%.*e", p - 1, v);
    int exp10 = atoi(strchr(tmp, 'e') + 1);
    if (exp10 < -4 || exp10 >= 16) {
        snprintf(buf, n, "%s", tmp);
        return;
    }
    int decimals = p - 1 - exp10;
    snprintf(buf, n, "%.*f%s", decimals > 0 ? decimals : 0, v, decimals > 0 ? "" : ".0");
}

/* ---- noise.py: SplitMix64 seeding, xoshiro256**, polar method ---- */
static uint64_t splitmix64(uint64_t *x)
{
    uint64_t z = (*x += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

void pm_rng_seed(uint64_t s[4], int64_t seed)
{
    uint64_t x = (uint64_t)seed; /* two's complement: Python's seed & (2**64 - 1) */
    for (int i = 0; i < 4; i++) s[i] = splitmix64(&x);
}

static inline uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

static uint64_t xoshiro_next(uint64_t s[4])
{
    uint64_t result = rotl(s[1] * 5, 7) * 9;
    uint64_t t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return result;
}

static double uniform_pm1(uint64_t s[4])
{
    return 2.0 * ((double)(xoshiro_next(s) >> 11) * (1.0 / 9007199254740992.0)) - 1.0;
}

double pm_standard_normal(uint64_t s[4])
{
    for (;;) {
        double u = uniform_pm1(s), v = uniform_pm1(s);
        double q = u * u + v * v;
        if (q > 0.0 && q < 1.0) return u * sqrt(-2.0 * log(q) / q);
    }
}

/* ---- beam.py ---- */
static double freq_eq_scaled(double b, double mu)
{
    return 1.0 / cosh(b) + cos(b) + mu * b * (cos(b) * tanh(b) - sin(b));
}

/* beam.frequency_roots: the same 0.01 scan from 1e-6, each bracket then
 * bisected until it cannot shrink (brentq there stops at xtol 1e-15) */
int pm_frequency_roots(double mu, int n, double *roots)
{
    if (!(mu >= 0 && isfinite(mu))) return -1;
    int found = 0;
    double step = 0.01, lo = 1e-6, flo = freq_eq_scaled(lo, mu);
    while (found < n) {
        double hi = lo + step, fhi = freq_eq_scaled(hi, mu);
        if (flo == 0.0) {
            roots[found++] = lo;
        } else if (flo * fhi < 0) {
            double a = lo, b = hi, fa = flo;
            for (int it = 0; it < 200; it++) {
                double mid = 0.5 * (a + b);
                if (mid <= a || mid >= b) break;
                double fm = freq_eq_scaled(mid, mu);
                if (fm == 0.0) {
                    a = b = mid;
                    break;
                }
                if ((fm < 0) == (fa < 0)) {
                    a = mid;
                    fa = fm;
                } else {
                    b = mid;
                }
            }
            roots[found++] = 0.5 * (a + b);
        }
        lo = hi;
        flo = fhi;
        if (lo > 1e4) return -1;
    }
    return 0;
}

/* numpy.polynomial.legendre.leggauss: Newton on P_n from Chebyshev-like guesses */
void pm_gauss_legendre(int n, double *x, double *w)
{
    for (int i = 0; i < n; i++) {
        double z = cos(M_PI * (i + 0.75) / (n + 0.5)), dp = 1.0;
        for (int it = 0; it < 100; it++) {
            double p0 = 1.0, p1 = z;
            for (int k = 2; k <= n; k++) {
                double p2 = ((2.0 * k - 1.0) * z * p1 - (k - 1.0) * p0) / k;
                p0 = p1;
                p1 = p2;
            }
            dp = n * (z * p1 - p0) / (z * z - 1.0);
            double dz = p1 / dp;
            z -= dz;
            if (fabs(dz) < 1e-17) break;
        }
        /* ascending, as numpy returns them */
        x[n - 1 - i] = z;
        w[n - 1 - i] = 2.0 / ((1.0 - z * z) * dp * dp);
    }
    /* numpy symmetrises the nodes; do the same so the quadrature is exactly even */
    for (int i = 0; i < n / 2; i++) {
        double m = 0.5 * (x[n - 1 - i] - x[i]), wm = 0.5 * (w[i] + w[n - 1 - i]);
        x[i] = -m;
        x[n - 1 - i] = m;
        w[i] = w[n - 1 - i] = wm;
    }
}

/* beam._shape_unscaled, with 1 - s computed directly */
static double shape_unscaled(double b, double xi)
{
    double z = b * xi;
    double sb = sin(b), cb = cos(b);
    double den = sinh(b) + sb;
    double s = (cosh(b) + cb) / den;
    double one_minus_s = (-exp(-b) + sb - cb) / den;
    return 0.5 * (one_minus_s * exp(z) + (1.0 + s) * exp(-z)) - cos(z) + s * sin(z);
}

static double gx[GAUSS_N], gw[GAUSS_N];
static pthread_once_t nodes_once = PTHREAD_ONCE_INIT;

static void compute_nodes(void) { pm_gauss_legendre(GAUSS_N, gx, gw); }

static int modal_model(const PmPhysical *p, int n_modes, PmModes *md)
{
    pthread_once(&nodes_once, compute_nodes); /* hosts may instantiate from several threads */
    double mu = p->m_p / (p->rho_A * p->l);
    md->n_modes = n_modes;
    if (pm_frequency_roots(mu, n_modes, md->b) != 0) return -1;
    for (int i = 0; i < n_modes; i++) {
        double bi = md->b[i], ff = 0.0, xf = 0.0;
        for (int k = 0; k < GAUSS_N; k++) {
            double xi = 0.5 * (gx[k] + 1.0), w = 0.5 * gw[k];
            double f = shape_unscaled(bi, xi);
            ff += w * (f * f);
            xf += w * (xi * f);
        }
        double f_tip = shape_unscaled(bi, 1.0);
        double mass = p->rho_A * p->l * ff + p->m_p * pow(f_tip, 2);
        double c = 1.0 / sqrt(mass);
        md->phi_e[i] = c * f_tip;
        md->a[i] = c * (p->rho_A * pow(p->l, 2) * xf + p->m_p * p->l * f_tip);
        md->omega[i] = bi * bi / pow(p->l, 2) * sqrt(p->EI / p->rho_A);
    }
    md->a0 = p->J_h + p->m_p * pow(p->l, 2) + p->rho_A * pow(p->l, 3) / 3.0;
    return 0;
}

/* ---- small dense linear algebra (row-major) ---- */
static int solve(int n, double *a, double *b, int nrhs)
{
    /* a x = b in place by Gaussian elimination with partial pivoting; b is n x nrhs */
    for (int k = 0; k < n; k++) {
        int piv = k;
        for (int i = k + 1; i < n; i++)
            if (fabs(a[i * n + k]) > fabs(a[piv * n + k])) piv = i;
        if (a[piv * n + k] == 0.0) return -1;
        if (piv != k) {
            for (int j = 0; j < n; j++) {
                double t = a[k * n + j];
                a[k * n + j] = a[piv * n + j];
                a[piv * n + j] = t;
            }
            for (int j = 0; j < nrhs; j++) {
                double t = b[k * nrhs + j];
                b[k * nrhs + j] = b[piv * nrhs + j];
                b[piv * nrhs + j] = t;
            }
        }
        for (int i = k + 1; i < n; i++) {
            double f = a[i * n + k] / a[k * n + k];
            if (f == 0.0) continue;
            for (int j = k; j < n; j++) a[i * n + j] -= f * a[k * n + j];
            for (int j = 0; j < nrhs; j++) b[i * nrhs + j] -= f * b[k * nrhs + j];
        }
    }
    for (int k = n - 1; k >= 0; k--)
        for (int j = 0; j < nrhs; j++) {
            double s = b[k * nrhs + j];
            for (int i = k + 1; i < n; i++) s -= a[k * n + i] * b[i * nrhs + j];
            b[k * nrhs + j] = s / a[k * n + k];
        }
    return 0;
}

static void matmul(int n, const double *a, const double *b, double *c)
{
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            double s = 0.0;
            for (int k = 0; k < n; k++) s += a[i * n + k] * b[k * n + j];
            c[i * n + j] = s;
        }
}

/* Matrix exponential by scaling and squaring with the degree-13 Pade
 * approximant (Higham 2005): accurate to double precision for any norm. */
int pm_expm(int n, const double *a, double *out)
{
    enum { MAXE = PM_MAX_DIM + 1 };
    static const double c[14] = {64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                                 1187353796428800.0,  129060195264000.0,   10559470521600.0,
                                 670442572800.0,      33522128640.0,       1323241920.0,
                                 40840800.0,          960960.0,            16380.0,
                                 182.0,               1.0};
    static const double theta13 = 5.371920351148152;
    if (n > MAXE) return -1;
    double A[MAXE * MAXE] = {0}, A2[MAXE * MAXE] = {0}, A4[MAXE * MAXE] = {0}, A6[MAXE * MAXE] = {0},
           T[MAXE * MAXE] = {0};
    double U[MAXE * MAXE] = {0}, V[MAXE * MAXE] = {0}, P[MAXE * MAXE] = {0}, Q[MAXE * MAXE] = {0};
    double norm = 0.0;
    for (int j = 0; j < n; j++) {
        double s = 0.0;
        for (int i = 0; i < n; i++) s += fabs(a[i * n + j]);
        if (s > norm) norm = s;
    }
    if (!isfinite(norm)) return -1;
    int sq = 0;
    if (norm > theta13) sq = (int)ceil(log2(norm / theta13));
    double scale = ldexp(1.0, -sq);
    for (int i = 0; i < n * n; i++) A[i] = a[i] * scale;
    matmul(n, A, A, A2);
    matmul(n, A2, A2, A4);
    matmul(n, A2, A4, A6);
    for (int i = 0; i < n * n; i++) {
        T[i] = c[13] * A6[i] + c[11] * A4[i] + c[9] * A2[i];
        Q[i] = c[12] * A6[i] + c[10] * A4[i] + c[8] * A2[i];
    }
    matmul(n, A6, T, U); /* U temporarily A6 (b13 A6 + b11 A4 + b9 A2) */
    for (int i = 0; i < n * n; i++) T[i] = U[i] + c[7] * A6[i] + c[5] * A4[i] + c[3] * A2[i];
    for (int i = 0; i < n; i++) T[i * n + i] += c[1];
    matmul(n, A, T, U);
    matmul(n, A6, Q, V);
    for (int i = 0; i < n * n; i++) V[i] += c[6] * A6[i] + c[4] * A4[i] + c[2] * A2[i];
    for (int i = 0; i < n; i++) V[i * n + i] += c[0];
    for (int i = 0; i < n * n; i++) {
        P[i] = V[i] + U[i]; /* numerator, becomes the solution */
        Q[i] = V[i] - U[i];
    }
    if (solve(n, Q, P, n) != 0) return -1;
    for (int s = 0; s < sq; s++) {
        matmul(n, P, P, T);
        memcpy(P, T, sizeof(double) * (size_t)(n * n));
    }
    memcpy(out, P, sizeof(double) * (size_t)(n * n));
    return 0;
}

/* ---- model.LinearPart ---- */
static int linear_part(const PmPhysical *p, const PmModes *md, double slope, PmLinear *lin)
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
    if (solve(n, M, Minv, n) != 0) return -1;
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
        if (pm_expm(na, aug, k == 0 ? full : half) != 0) return -1;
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

static void measure(PmModel *m)
{
    double th = pm_theta(m);
    if (m->prm.theta_noise > 0) th += m->prm.theta_noise * pm_standard_normal(m->s.rng);
    if (m->prm.theta_resolution > 0)
        th = m->prm.theta_resolution * nearbyint(th / m->prm.theta_resolution); /* Python round(): half to even */
    double al = pm_alpha(m);
    if (m->prm.alpha_noise > 0) al += m->prm.alpha_noise * pm_standard_normal(m->s.rng);
    m->s.theta_meas = th;
    m->s.alpha_meas = al;
}

/* Physical.check, Sensors.check and PlantModel.__init__, in their order and words */
static int check(const PmParams *prm, char *why, size_t n)
{
    const PmPhysical *p = &prm->p;
    static const char *names[] = {"l", "EI", "rho_A", "J_h", "m_p", "kappa_1", "kappa_2",
                                  "b_v", "A_f", "lambda_v", "xi", "u_max"};
    const double *v = &p->l;
    char r[64];
    for (int i = 0; i < 12; i++)
        if (!isfinite(v[i])) {
            pm_repr(v[i], r, sizeof r);
            snprintf(why, n, "parameter %s = %s is not finite", names[i], r);
            return -1;
        }
    const int positive[] = {0, 1, 2, 11}, nonneg[] = {3, 4, 6, 7, 8, 9, 10};
    for (size_t i = 0; i < sizeof positive / sizeof *positive; i++)
        if (v[positive[i]] <= 0) {
            pm_repr(v[positive[i]], r, sizeof r);
            snprintf(why, n, "parameter %s = %s must be > 0", names[positive[i]], r);
            return -1;
        }
    for (size_t i = 0; i < sizeof nonneg / sizeof *nonneg; i++)
        if (v[nonneg[i]] < 0) {
            pm_repr(v[nonneg[i]], r, sizeof r);
            snprintf(why, n, "parameter %s = %s must be >= 0", names[nonneg[i]], r);
            return -1;
        }
    if (p->kappa_1 == 0) {
        snprintf(why, n, "parameter kappa_1 = 0.0 must be non-zero (the motor would have no authority)");
        return -1;
    }
    const char *sn[] = {"theta_resolution", "theta_noise", "alpha_noise"};
    const double sv[] = {prm->theta_resolution, prm->theta_noise, prm->alpha_noise};
    for (int i = 0; i < 3; i++)
        if (!(isfinite(sv[i]) && sv[i] >= 0)) {
            pm_repr(sv[i], r, sizeof r);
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
        pm_repr(prm->theta_0, r, sizeof r);
        snprintf(why, n, "parameter theta_0 = %s is not finite", r);
        return -1;
    }
    if (!(prm->max_substep > 0 && isfinite(prm->max_substep))) {
        pm_repr(prm->max_substep, r, sizeof r);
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
    if (modal_model(&prm->p, prm->n_modes, &m->modes) != 0) {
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
    pm_rng_seed(m->s.rng, prm->seed);
    measure(m);
    return 0;
}

void pm_free(PmModel *m)
{
    for (int i = 0; i < m->n_cached; i++) free(m->cache[i]);
    m->n_cached = 0;
}

int pm_step(PmModel *m, double h, double u, double K_e, double y_e, char *why, size_t why_len)
{
    char r[64];
    if (K_e < 0) {
        pm_repr(K_e, r, sizeof r);
        snprintf(why, why_len, "input env_K_e = %s must be >= 0 (0 means no environment)", r);
        return -1;
    }
    double umax = m->prm.p.u_max;
    m->s.u_applied = u > umax ? umax : (u < -umax ? -umax : u);
    m->s.K_e = K_e;
    m->s.y_e = y_e;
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
