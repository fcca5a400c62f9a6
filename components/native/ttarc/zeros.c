#include "zeros.h"

#include <float.h>
#include <math.h>
#include <string.h>

#define ZN ZEROS_MAX
#define H(i, j) h[(i) * ZN + (j)]

/* The eigenvalues of a real matrix of order <= 10 come from the textbook
 * route (Golub & Van Loan, 7.4-7.5): Householder reduction to Hessenberg
 * form, then Francis double-shift QR steps on the active window until every
 * block on the diagonal is 1 x 1 or 2 x 2.  Only eigenvalues are wanted, so
 * the transformations are applied to the active window alone. */

/* v (length m, v[0] = 1 after scaling) and beta of the reflector
 * I - beta v v^T that maps x to a multiple of e_1; beta = 0 if x = 0 */
static double house(int m, const double *x, double *v)
{
    double scale = 0.0;
    for (int i = 0; i < m; i++) scale += fabs(x[i]);
    if (scale == 0.0) return 0.0;
    double nrm = 0.0;
    for (int i = 0; i < m; i++) {
        v[i] = x[i] / scale;
        nrm += v[i] * v[i];
    }
    nrm = sqrt(nrm);
    v[0] += copysign(nrm, v[0]);
    double vv = 0.0;
    for (int i = 0; i < m; i++) vv += v[i] * v[i];
    return 2.0 / vv;
}

/* rows r0..r0+m-1 of h, columns c0..c1, from the left by I - beta v v^T */
static void reflect_rows(double *h, int m, const double *v, double beta, int r0, int c0, int c1)
{
    for (int j = c0; j <= c1; j++) {
        double s = 0.0;
        for (int i = 0; i < m; i++) s += v[i] * H(r0 + i, j);
        s *= beta;
        for (int i = 0; i < m; i++) H(r0 + i, j) -= s * v[i];
    }
}

/* columns c0..c0+m-1 of h, rows r0..r1, from the right by I - beta v v^T */
static void reflect_cols(double *h, int m, const double *v, double beta, int c0, int r0, int r1)
{
    for (int i = r0; i <= r1; i++) {
        double s = 0.0;
        for (int j = 0; j < m; j++) s += H(i, c0 + j) * v[j];
        s *= beta;
        for (int j = 0; j < m; j++) H(i, c0 + j) -= s * v[j];
    }
}

static void hessenberg(int n, double *h)
{
    double x[ZN], v[ZN];
    for (int k = 0; k + 2 < n; k++) {
        int m = n - k - 1;
        for (int i = 0; i < m; i++) x[i] = H(k + 1 + i, k);
        double beta = house(m, x, v);
        if (beta == 0.0) continue;
        reflect_rows(h, m, v, beta, k + 1, k, n - 1);
        reflect_cols(h, m, v, beta, k + 1, 0, n - 1);
        for (int i = k + 2; i < n; i++) H(i, k) = 0.0;
    }
}

/* eigenvalues of the 2 x 2 block at rows/columns k, k+1, written so that
 * neither root loses digits to cancellation */
static void block2(const double *h, int k, double *re, double *im)
{
    double a = H(k, k), b = H(k, k + 1), c = H(k + 1, k), d = H(k + 1, k + 1);
    double p = 0.5 * (a - d), q = p * p + b * c;
    if (q >= 0.0) {
        double z = p + copysign(sqrt(q), p);
        re[0] = d + z;
        re[1] = z != 0.0 ? d - b * c / z : d;
        im[0] = im[1] = 0.0;
    } else {
        re[0] = re[1] = d + p;
        im[0] = sqrt(-q);
        im[1] = -im[0];
    }
}

/* one Francis double-shift step on the unreduced window lo..hi (hi - lo >= 2),
 * with shifts of sum s and product t */
static void francis_step(double *h, int lo, int hi, double s, double t)
{
    double x[3], v[3];
    x[0] = H(lo, lo) * H(lo, lo) + H(lo, lo + 1) * H(lo + 1, lo) - s * H(lo, lo) + t;
    x[1] = H(lo + 1, lo) * (H(lo, lo) + H(lo + 1, lo + 1) - s);
    x[2] = H(lo + 1, lo) * H(lo + 2, lo + 1);
    for (int k = lo - 1; k <= hi - 3; k++) {
        double beta = house(3, x, v);
        if (beta != 0.0) {
            int q = k > lo ? k : lo, r = k + 4 < hi ? k + 4 : hi;
            reflect_rows(h, 3, v, beta, k + 1, q, hi);
            reflect_cols(h, 3, v, beta, k + 1, lo, r);
        }
        x[0] = H(k + 2, k + 1);
        x[1] = H(k + 3, k + 1);
        if (k < hi - 3) x[2] = H(k + 4, k + 1);
    }
    double beta = house(2, x, v);
    if (beta != 0.0) {
        reflect_rows(h, 2, v, beta, hi - 1, hi - 2, hi);
        reflect_cols(h, 2, v, beta, hi - 1, lo, hi);
    }
    /* what the reflections leave below the subdiagonal is rounding */
    for (int i = lo + 2; i <= hi; i++)
        for (int j = lo; j < i - 1; j++) H(i, j) = 0.0;
}

/* eigenvalues of the leading n x n block of h (row stride ZN, destroyed); -1
 * if QR does not converge */
static int eigenvalues(int n, double *h, double *re, double *im)
{
    hessenberg(n, h);
    double norm = 0.0;
    for (int i = 0; i < n; i++)
        for (int j = i > 0 ? i - 1 : 0; j < n; j++) norm += fabs(H(i, j));
    int hi = n - 1, iter = 0;
    while (hi >= 0) {
        int lo = hi;
        for (; lo > 0; lo--) {
            double s = fabs(H(lo - 1, lo - 1)) + fabs(H(lo, lo));
            if (s == 0.0) s = norm;
            if (fabs(H(lo, lo - 1)) <= DBL_EPSILON * s) {
                H(lo, lo - 1) = 0.0;
                break;
            }
        }
        if (lo == hi) {
            re[hi] = H(hi, hi);
            im[hi] = 0.0;
            hi -= 1;
            iter = 0;
        } else if (lo == hi - 1) {
            block2(h, hi - 1, re + hi - 1, im + hi - 1);
            hi -= 2;
            iter = 0;
        } else {
            if (++iter > 30 * n) return -1;
            double s, t;
            if (iter % 10 == 0) {
                /* an ad hoc shift breaks the rare cycles of the standard one */
                double w = fabs(H(hi, hi - 1)) + fabs(H(hi - 1, hi - 2)), d = H(hi, hi);
                s = 2.0 * d + 1.5 * w;
                t = d * d + 1.5 * w * d + w * w;
            } else {
                /* the eigenvalues of the trailing 2 x 2 block */
                s = H(hi - 1, hi - 1) + H(hi, hi);
                t = H(hi - 1, hi - 1) * H(hi, hi) - H(hi - 1, hi) * H(hi, hi - 1);
            }
            francis_step(h, lo, hi, s, t);
        }
    }
    return 0;
}

/* Z in h; its 1-norm in *norm; -1 if N is singular */
static int zero_dynamics(const BeamModes *md, double l, double xi, double gamma, double *h, double *norm)
{
    int n = md->n_modes;
    double w[BEAM_MAX_MODES], wa = 0.0;
    for (int i = 0; i < n; i++) {
        w[i] = md->phi_e[i] / l;
        wa += w[i] * md->a[i];
    }
    double den = 1.0 - gamma * wa;
    if (den == 0.0) return -1;
    /* N^-1 = I + g a w^T with g = Gamma / (1 - Gamma w^T a) */
    double g = gamma / den;
    memset(h, 0, sizeof(double) * ZN * ZN);
    for (int i = 0; i < n; i++) {
        H(i, n + i) = md->omega[i];
        for (int j = 0; j < n; j++) {
            double ninv = (i == j ? 1.0 : 0.0) + g * md->a[i] * w[j];
            H(n + i, j) = -ninv * md->omega[j];
            H(n + i, n + j) = -ninv * (2.0 * xi * md->omega[j]);
        }
    }
    *norm = 0.0;
    for (int j = 0; j < 2 * n; j++) {
        double s = 0.0;
        for (int i = 0; i < 2 * n; i++) s += fabs(H(i, j));
        if (s > *norm) *norm = s;
    }
    return 0;
}

static int zeros_and_norm(const BeamModes *md, double l, double xi, double gamma, double *re, double *im,
                          double *norm)
{
    double h[ZN * ZN];
    if (zero_dynamics(md, l, xi, gamma, h, norm) != 0) return -1;
    return eigenvalues(2 * md->n_modes, h, re, im) == 0 ? 2 * md->n_modes : -1;
}

int zeros_of(const BeamModes *md, double l, double xi, double gamma, double *re, double *im)
{
    double norm;
    return zeros_and_norm(md, l, xi, gamma, re, im, &norm);
}

double zeros_max_real_part(const BeamModes *md, double l, double xi, double gamma, double *noise)
{
    double re[ZN], im[ZN], norm = 0.0;
    int m = zeros_and_norm(md, l, xi, gamma, re, im, &norm);
    for (int k = 0; m < 0 && k < 4; k++) {
        /* N singular at this Gamma: its zero is not finite; the others are
         * continuous there, so take them from the next Gamma below */
        gamma = nextafter(gamma, -INFINITY);
        m = zeros_and_norm(md, l, xi, gamma, re, im, &norm);
    }
    if (m < 0) return NAN;
    if (noise) *noise = 64.0 * DBL_EPSILON * norm;
    double mx = -INFINITY;
    for (int i = 0; i < m; i++)
        if (re[i] > mx) mx = re[i];
    return mx;
}

/* 1 if a zero is in the right half plane by more than the rounding of the
 * eigenvalues, 0 if not, -1 if the zeros could not be computed.  Without the
 * margin an undamped link (xi = 0), whose zeros sit on the imaginary axis
 * until a pair collides and splits, would cross wherever rounding put them. */
static int in_rhp(const BeamModes *md, double l, double xi, double gamma)
{
    double noise = 0.0, r = zeros_max_real_part(md, l, xi, gamma, &noise);
    return isnan(r) ? -1 : r > noise;
}

int zeros_gamma_star(const Physical *p, int n_modes, double hi, int points, double *out)
{
    BeamModes md;
    if (points < 2 || !isfinite(hi) || beam_modal_model(p, n_modes, &md) != 0) return -2;
    /* numpy.linspace(0, hi, points) */
    double step = hi / (points - 1), g0 = 0.0;
    int r0 = in_rhp(&md, p->l, p->xi, 0.0);
    if (r0 < 0) return -2;
    for (int k = 1; k < points; k++) {
        double g1 = k == points - 1 ? hi : k * step;
        int r1 = in_rhp(&md, p->l, p->xi, g1);
        if (r1 < 0) return -2;
        if (!r0 && r1) {
            /* bisection until the bracket cannot shrink: the crossing is where
             * a zero first enters the right half plane (continuously for a
             * pair crossing the imaginary axis, by a jump where a zero comes
             * back from infinity) */
            double a = g0, b = g1;
            for (;;) {
                double mid = 0.5 * (a + b);
                if (mid <= a || mid >= b) break;
                int r = in_rhp(&md, p->l, p->xi, mid);
                if (r < 0) return -2;
                if (r) b = mid;
                else a = mid;
            }
            *out = b;
            return 0;
        }
        g0 = g1;
        r0 = r1;
    }
    return -1;
}
