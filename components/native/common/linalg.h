/* Small dense linear algebra shared by the native blocks; matrices are
 * row-major n x n arrays of doubles with n <= LINALG_MAX_N. */
#ifndef SLFM_LINALG_H
#define SLFM_LINALG_H

#include <math.h>

#if defined(__GNUC__)
#define LINALG_INLINE static inline __attribute__((always_inline))
#else
#define LINALG_INLINE static inline
#endif

#define LINALG_MAX_N 13 /* the plant's augmented [A b; 0 0] with 5 modes */

/* a x = b in place (b becomes x, n x nrhs) by Gaussian elimination with
 * partial pivoting; a is destroyed.  -1 if a is singular. */
int linalg_solve(int n, double *a, double *b, int nrhs);

/* c = a b */
void linalg_matmul(int n, const double *a, const double *b, double *c);

/* c = a b in the order numpy.dot rounds it with OpenBLAS's x86-64 FMA
 * kernels: one fused multiply-add chain per entry, in k's order (fma() is
 * exact, so the result is the same on every machine).  Inline, so that a
 * caller compiled for FMA hardware gets the instruction, not a libm call. */
LINALG_INLINE void linalg_matmul_fused(int n, const double *a, const double *b, double *c)
{
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            double s = 0.0;
            for (int k = 0; k < n; k++) s = fma(a[i * n + k], b[k * n + j], s);
            c[i * n + j] = s;
        }
}

/* exp(a) by scaling and squaring with the degree-13 Pade approximant
 * (Higham 2005): the plant's.  -1 if n is too large or a not finite. */
int linalg_expm(int n, const double *a, double *out);

/* exp(a) as components/linalg.py expm_taylor computes it (scaling to a row-sum
 * norm <= 1/4, 18 Taylor terms, squaring), its products as numpy's
 * (linalg_matmul_fused): for blocks whose Python model uses that one.  -1 if
 * n is too large or a not finite. */
int linalg_expm_taylor(int n, const double *a, double *out);

#endif
