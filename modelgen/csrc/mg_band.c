/* Symmetric positive definite pentadiagonal systems (bandwidth 2): the smoothers' banded
 * solves (modelgen.identify.tvr), without the per-column BLAS calls of LAPACK's unblocked
 * band Cholesky, which dominate at this bandwidth.
 *
 * ab: the lower band form of scipy.linalg.solveh_banded(lower=True), (3, n) row-major:
 *     ab[0][i] = A[i][i], ab[1][i] = A[i+1][i], ab[2][i] = A[i+2][i].
 * b:  (n, nrhs) row-major, overwritten by the solution.
 * work: 3 n doubles (the Cholesky factor).
 * Returns 0, or j + 1 when the leading minor of order j + 1 is not positive (nothing
 * is then overwritten in b). */

#include <math.h>

long mg_pentadiag_solve(long n, long nrhs, const double *ab, double *b, double *work)
{
    const double *a0 = ab, *a1 = ab + n, *a2 = ab + 2 * n;
    double *d = work, *l1 = work + n, *l2 = work + 2 * n;   /* L[j][j], L[j+1][j], L[j+2][j] */
    for (long j = 0; j < n; ++j) {
        double p1 = j >= 1 ? l1[j - 1] : 0.0;                 /* L[j][j-1] */
        double p2 = j >= 2 ? l2[j - 2] : 0.0;                 /* L[j][j-2] */
        double s = a0[j] - p1 * p1 - p2 * p2;
        if (!(s > 0.0))
            return j + 1;
        double r = sqrt(s);
        d[j] = r;
        double q = j >= 1 ? l2[j - 1] : 0.0;                  /* L[j+1][j-1] */
        l1[j] = j + 1 < n ? (a1[j] - q * p1) / r : 0.0;
        l2[j] = j + 2 < n ? a2[j] / r : 0.0;
    }
    for (long j = 0; j < n; ++j) {                            /* L y = b */
        double *x = b + j * nrhs;
        const double *x1 = j >= 1 ? b + (j - 1) * nrhs : 0;
        const double *x2 = j >= 2 ? b + (j - 2) * nrhs : 0;
        double c1 = j >= 1 ? l1[j - 1] : 0.0, c2 = j >= 2 ? l2[j - 2] : 0.0, inv = 1.0 / d[j];
        for (long k = 0; k < nrhs; ++k) {
            double v = x[k];
            if (x1) v -= c1 * x1[k];
            if (x2) v -= c2 * x2[k];
            x[k] = v * inv;
        }
    }
    for (long j = n - 1; j >= 0; --j) {                       /* L^T x = y */
        double *x = b + j * nrhs;
        const double *x1 = j + 1 < n ? b + (j + 1) * nrhs : 0;
        const double *x2 = j + 2 < n ? b + (j + 2) * nrhs : 0;
        double c1 = l1[j], c2 = l2[j], inv = 1.0 / d[j];
        for (long k = 0; k < nrhs; ++k) {
            double v = x[k];
            if (x1) v -= c1 * x1[k];
            if (x2) v -= c2 * x2[k];
            x[k] = v * inv;
        }
    }
    return 0;
}
