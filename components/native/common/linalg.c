#include "linalg.h"

#include <math.h>
#include <string.h>

/* max over k of the sum over l of |a[k*stride_k + l*stride_l]|, summed in l's
   order: the 1-norm (column sums: stride_k = 1, stride_l = n) or the infinity
   norm (row sums: stride_k = n, stride_l = 1) of the row-major n x n matrix a. */
static double max_abs_sum(int n, const double *a, int stride_k, int stride_l)
{
    double norm = 0.0;
    for (int k = 0; k < n; k++) {
        double s = 0.0;
        for (int l = 0; l < n; l++) s += fabs(a[k * stride_k + l * stride_l]);
        if (s > norm) norm = s;
    }
    return norm;
}

int linalg_solve(int n, double *a, double *b, int nrhs)
{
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

void linalg_matmul(int n, const double *a, const double *b, double *c)
{
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            double s = 0.0;
            for (int k = 0; k < n; k++) s += a[i * n + k] * b[k * n + j];
            c[i * n + j] = s;
        }
}

int linalg_expm(int n, const double *a, double *out)
{
    enum { MAXE = LINALG_MAX_N };
    static const double c[14] = {64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                                 1187353796428800.0,  129060195264000.0,   10559470521600.0,
                                 670442572800.0,      33522128640.0,       1323241920.0,
                                 40840800.0,          960960.0,            16380.0,
                                 182.0,               1.0};
    static const double theta13 = 5.371920351148152;
    if (n < 1 || n > MAXE) return -1;
    double A[MAXE * MAXE] = {0}, A2[MAXE * MAXE] = {0}, A4[MAXE * MAXE] = {0}, A6[MAXE * MAXE] = {0},
           T[MAXE * MAXE] = {0};
    double U[MAXE * MAXE] = {0}, V[MAXE * MAXE] = {0}, P[MAXE * MAXE] = {0}, Q[MAXE * MAXE] = {0};
    double norm = max_abs_sum(n, a, 1, n); /* the 1-norm: column sums */
    if (!isfinite(norm)) return -1;
    int sq = 0;
    if (norm > theta13) sq = (int)ceil(log2(norm / theta13));
    double scale = ldexp(1.0, -sq);
    for (int i = 0; i < n * n; i++) A[i] = a[i] * scale;
    linalg_matmul(n, A, A, A2);
    linalg_matmul(n, A2, A2, A4);
    linalg_matmul(n, A2, A4, A6);
    for (int i = 0; i < n * n; i++) {
        T[i] = c[13] * A6[i] + c[11] * A4[i] + c[9] * A2[i];
        Q[i] = c[12] * A6[i] + c[10] * A4[i] + c[8] * A2[i];
    }
    linalg_matmul(n, A6, T, U); /* U temporarily A6 (b13 A6 + b11 A4 + b9 A2) */
    for (int i = 0; i < n * n; i++) T[i] = U[i] + c[7] * A6[i] + c[5] * A4[i] + c[3] * A2[i];
    for (int i = 0; i < n; i++) T[i * n + i] += c[1];
    linalg_matmul(n, A, T, U);
    linalg_matmul(n, A6, Q, V);
    for (int i = 0; i < n * n; i++) V[i] += c[6] * A6[i] + c[4] * A4[i] + c[2] * A2[i];
    for (int i = 0; i < n; i++) V[i * n + i] += c[0];
    for (int i = 0; i < n * n; i++) {
        P[i] = V[i] + U[i]; /* numerator, becomes the solution */
        Q[i] = V[i] - U[i];
    }
    if (linalg_solve(n, Q, P, n) != 0) return -1;
    for (int s = 0; s < sq; s++) {
        linalg_matmul(n, P, P, T);
        memcpy(P, T, sizeof(double) * (size_t)(n * n));
    }
    memcpy(out, P, sizeof(double) * (size_t)(n * n));
    return 0;
}

int linalg_expm_taylor(int n, const double *a, double *out)
{
    enum { MAXE = LINALG_MAX_N };
    if (n < 1 || n > MAXE) return -1;
    double norm = max_abs_sum(n, a, n, 1); /* the infinity norm: row sums, as components/linalg.py */
    if (!isfinite(norm)) return -1;
    int sq = norm > 0.25 ? (int)ceil(log2(norm / 0.25)) : 0;
    if (sq < 0) sq = 0;
    double A[MAXE * MAXE], term[MAXE * MAXE], next[MAXE * MAXE], sum[MAXE * MAXE];
    double div = ldexp(1.0, sq);
    for (int i = 0; i < n * n; i++) A[i] = a[i] / div;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) term[i * n + j] = sum[i * n + j] = i == j ? 1.0 : 0.0;
    for (int k = 1; k <= 18; k++) {
        linalg_matmul_fused(n, term, A, next);
        for (int i = 0; i < n * n; i++) {
            term[i] = next[i] / k;
            sum[i] = sum[i] + term[i];
        }
    }
    for (int s = 0; s < sq; s++) {
        linalg_matmul_fused(n, sum, sum, next);
        memcpy(sum, next, sizeof(double) * (size_t)(n * n));
    }
    memcpy(out, sum, sizeof(double) * (size_t)(n * n));
    return 0;
}
