/* Symmetric positive definite pentadiagonal systems (bandwidth 2): the smoothers' banded
 * solves (modelgen.identify.tvr), without the per-column BLAS calls of LAPACK's unblocked
 * band Cholesky, which dominate at this bandwidth.
 *
 * ab: the lower band form of scipy.linalg.solveh_banded(lower=True), (3, n) row-major:
 *     ab[0][i] = A[i][i], ab[1][i] = A[i+1][i], ab[2][i] = A[i+2][i].
 * b:  (n, nrhs) row-major, overwritten by the solution.
 * work: 4 n doubles (the Cholesky factor and the reciprocals of its diagonal).
 * Returns 0, or j + 1 when the leading minor of order j + 1 is not positive (nothing
 * is then overwritten in b).
 *
 * Vectorisation keeps every number: the loops that vectorise (the diffusivities, the systems'
 * assembly, the reciprocals of the factor's diagonal, the derivative) are element-wise, and
 * a vector square root, division, product or sum is the scalar one's IEEE result per lane;
 * no reduction is reordered (no -ffast-math) and no product is fused into a multiply-add
 * (ISO C mode: contraction off; the AVX2 clones have no FMA). GCC vectorises them at -O3
 * (its -O2 cost model leaves these loops scalar); on x86-64 each entry point has an AVX2
 * clone, taken where the CPU has AVX2 (__builtin_cpu_supports), else the baseline code. */

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("O3")
#endif
#ifdef __clang__
#pragma STDC FP_CONTRACT OFF
#endif

#include <math.h>

#if (defined(__GNUC__) || defined(__clang__)) && defined(__x86_64__)
#define MG_AVX2 1
#define MG_INLINE static inline __attribute__((always_inline))
/* name(...) calls name_avx2 (the body compiled for AVX2) where the CPU has it, else name_base */
#define MG_DISPATCH(ret, name, params, args) \
    __attribute__((target("avx2"))) static ret name##_avx2 params { return name##_body args; } \
    static ret name##_base params { return name##_body args; } \
    ret name params { return __builtin_cpu_supports("avx2") ? name##_avx2 args : name##_base args; }
#else
#define MG_INLINE static inline
#define MG_DISPATCH(ret, name, params, args) ret name params { return name##_body args; }
#endif

/* work: 4 n doubles: L[j][j], L[j+1][j], L[j+2][j] and 1 / L[j][j] (the substitutions' factors) */
MG_INLINE long mg_pentadiag_factor_body(long n, const double *ab, double *work)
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
    double *inv = work + 3 * n;                               /* off the factor's chain: vectorised */
    for (long j = 0; j < n; ++j)
        inv[j] = 1.0 / d[j];
    return 0;
}

MG_DISPATCH(long, mg_pentadiag_factor, (long n, const double *ab, double *work), (n, ab, work))

/* One right-hand side: the sweeps of the general loop below, the same operations, with the
 * two previous unknowns in registers instead of a store and a load per row. n >= 2. */
static void substitute_one(long n, const double *l1, const double *l2, const double *inv, double *b)
{
    double x2 = b[0] * inv[0], x1;
    b[0] = x2;
    x1 = (b[1] - l1[0] * x2) * inv[1];
    b[1] = x1;
    for (long j = 2; j < n; ++j) {                            /* L y = b */
        double v = b[j];
        v -= l1[j - 1] * x1;
        v -= l2[j - 2] * x2;
        v = v * inv[j];
        b[j] = v;
        x2 = x1;
        x1 = v;
    }
    x2 = b[n - 1] * inv[n - 1];                               /* L^T x = y */
    b[n - 1] = x2;
    x1 = (b[n - 2] - l1[n - 2] * x2) * inv[n - 2];
    b[n - 2] = x1;
    for (long j = n - 3; j >= 0; --j) {
        double v = b[j];
        v -= l1[j] * x1;
        v -= l2[j] * x2;
        v = v * inv[j];
        b[j] = v;
        x2 = x1;
        x1 = v;
    }
}

/* The two triangular sweeps with the factor of mg_pentadiag_factor (work, 4 n doubles):
 * b (n, nrhs) row-major overwritten by the solution. Each row is multiplied by the stored
 * 1 / L[j][j], the number the division 1.0 / d[j] gives. */
void mg_pentadiag_substitute(long n, long nrhs, const double *work, double *b)
{
    const double *l1 = work + n, *l2 = work + 2 * n, *d = work + 3 * n;
    if (nrhs == 1 && n >= 2) {
        substitute_one(n, l1, l2, d, b);
        return;
    }
    for (long j = 0; j < n; ++j) {                            /* L y = b */
        double *x = b + j * nrhs;
        const double *x1 = j >= 1 ? b + (j - 1) * nrhs : 0;
        const double *x2 = j >= 2 ? b + (j - 2) * nrhs : 0;
        double c1 = j >= 1 ? l1[j - 1] : 0.0, c2 = j >= 2 ? l2[j - 2] : 0.0, inv = d[j];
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
        double c1 = l1[j], c2 = l2[j], inv = d[j];
        for (long k = 0; k < nrhs; ++k) {
            double v = x[k];
            if (x1) v -= c1 * x1[k];
            if (x2) v -= c2 * x2[k];
            x[k] = v * inv;
        }
    }
}

long mg_pentadiag_solve(long n, long nrhs, const double *ab, double *b, double *work)
{
    long bad = mg_pentadiag_factor(n, ab, work);
    if (bad)
        return bad;
    mg_pentadiag_substitute(n, nrhs, work, b);
    return 0;
}

/* The band (|i - j| <= 2) of M = A^-1 W A^-1 for the same A (lower band form ab, as above)
 * and W = diag(w) (w NULL: the identity): the covariance of the smoothed noise A^-1 W n for
 * white n of unit variance, exactly, without forming A^-1 (modelgen.identify.tvr).
 *
 * M = -d/db (A + b W)^-1 at b = 0. The band of (A + b W)^-1 is Takahashi's recursion on the
 * factorisation A + b W = L D L^T (L unit lower, bandwidth 2): Z_ij = [i = j]/D_i -
 * sum_{k = i+1}^{i+2} L_ki Z_kj for j >= i, from the last row up; it touches only the band.
 * Both the factorisation and the recursion are differentiated in b (forward mode, exact).
 *
 * out: (3, n) row-major: out[0][i] = M[i][i], out[1][i] = M[i][i+1] (0 for i = n-1),
 *      out[2][i] = M[i][i+2] (0 for i >= n-2).
 * work: 6 n doubles. Returns 0, or j + 1 when the leading minor of order j + 1 is not
 * positive. */
long mg_pentadiag_noise_band(long n, const double *ab, const double *w, double *out, double *work)
{
    const double *a0 = ab, *a1 = ab + n, *a2 = ab + 2 * n;
    double *D = work, *l1 = work + n, *l2 = work + 2 * n;          /* D_j, L[j+1][j], L[j+2][j] */
    double *dD = work + 3 * n, *dl1 = work + 4 * n, *dl2 = work + 5 * n;   /* their b-derivatives */
    double *m0 = out, *m1 = out + n, *m2 = out + 2 * n;
    for (long j = 0; j < n; ++j) {
        double p1 = 0.0, p2 = 0.0, q = 0.0, D1 = 0.0, D2 = 0.0;
        double dp1 = 0.0, dp2 = 0.0, dq = 0.0, dD1 = 0.0, dD2 = 0.0;
        if (j >= 1) {
            p1 = l1[j - 1]; dp1 = dl1[j - 1]; q = l2[j - 1]; dq = dl2[j - 1];
            D1 = D[j - 1]; dD1 = dD[j - 1];
        }
        if (j >= 2) {
            p2 = l2[j - 2]; dp2 = dl2[j - 2]; D2 = D[j - 2]; dD2 = dD[j - 2];
        }
        double d = a0[j] - D1 * p1 * p1 - D2 * p2 * p2;
        if (!(d > 0.0))
            return j + 1;
        double dd = (w ? w[j] : 1.0) - dD1 * p1 * p1 - 2.0 * D1 * p1 * dp1 - dD2 * p2 * p2 - 2.0 * D2 * p2 * dp2;
        double r = 1.0 / d;
        D[j] = d;
        dD[j] = dd;
        if (j + 1 < n) {
            double num = a1[j] - D1 * q * p1;
            double dnum = -(dD1 * q * p1 + D1 * dq * p1 + D1 * q * dp1);
            l1[j] = num * r;
            dl1[j] = (dnum - l1[j] * dd) * r;
        } else {
            l1[j] = dl1[j] = 0.0;
        }
        if (j + 2 < n) {
            l2[j] = a2[j] * r;
            dl2[j] = -l2[j] * dd * r;
        } else {
            l2[j] = dl2[j] = 0.0;
        }
    }
    /* Z[i+1][i+1], Z[i+1][i+2], Z[i+2][i+2] and their derivatives, rolled up the rows */
    double z0a = 0.0, z1a = 0.0, z0b = 0.0, dz0a = 0.0, dz1a = 0.0, dz0b = 0.0;
    for (long i = n - 1; i >= 0; --i) {
        double c1 = l1[i], c2 = l2[i], dc1 = dl1[i], dc2 = dl2[i];
        double z2 = -(c1 * z1a + c2 * z0b);
        double dz2 = -(dc1 * z1a + c1 * dz1a + dc2 * z0b + c2 * dz0b);
        double z1 = -(c1 * z0a + c2 * z1a);
        double dz1 = -(dc1 * z0a + c1 * dz0a + dc2 * z1a + c2 * dz1a);
        double r = 1.0 / D[i];
        double z0 = r - (c1 * z1 + c2 * z2);
        double dz0 = -dD[i] * r * r - (dc1 * z1 + c1 * dz1 + dc2 * z2 + c2 * dz2);
        m0[i] = -dz0;
        m1[i] = -dz1;
        m2[i] = -dz2;
        z0b = z0a; dz0b = dz0a;
        z0a = z0; dz0a = dz0;
        z1a = z1; dz1a = dz1;
    }
    return 0;
}

/* One lagged-diffusivity step of TV smoothing (modelgen.identify.tvr.smooth) for m
 * independent signals at once. Signal s (length n[s] >= 3, iterate u[s]) gets the system
 * A = W + stencil D2^T diag(q) D2 with q_i = 1 / sqrt(z_i^2 / d4 + eps) and z_i the
 * unit-stencil second difference ((u_i - 2 u_i+1 + u_i+2) / dd) dt dt, written to ab[s]
 * ((3, n) lower band form, as above); the solution of A x = rhs[s] to x[s] and its
 * derivative (central inside, second-order one-sided at the ends) to grad[s]. Every
 * operation, and its order, is that of the NumPy expressions of tvr.py and of
 * mg_pentadiag_solve, so the numbers are the same to the last bit; the m Cholesky sweeps
 * run interleaved, row by row, so that their latency chains (a square root and a division
 * per row) overlap.
 *
 * par: 6 doubles per signal: dt, dd = dt*dt, d4 = dt**4, eps, stencil, 2*dt.
 * fw[s]: the fidelity weights (n[s]) or NULL (all one). work[s]: 4 n[s] + 2 doubles.
 * status[s]: 0, or j + 1 when the leading minor of order j + 1 of signal s's system is not
 * positive (x[s] and grad[s] are then not written; ab[s] is). Returns the number of such
 * signals. */
MG_INLINE long tvr_group(long m, const long *n, const double *par, const double *const *u, const double *const *rhs,
                  const double *const *fw, double *const *ab, double *const *x, double *const *grad,
                  double *const *work, long *status)
{
    long nmax = 0, failed = 0;
    for (long s = 0; s < m; ++s) {
        const long ns = n[s];
        const double *us = u[s], *p = par + 6 * s;
        const double dt = p[0], dd = p[1], d4 = p[2], eps = p[3], stencil = p[4];
        double *qp = work[s] + 3 * ns;                        /* q padded: qp[k + 2] = q[k] */
        double *a0 = ab[s], *a1 = ab[s] + ns, *a2 = ab[s] + 2 * ns;
        qp[0] = qp[1] = qp[ns] = qp[ns + 1] = 0.0;
        for (long i = 0; i + 2 < ns; ++i) {
            double z = (us[i] - 2.0 * us[i + 1] + us[i + 2]) / dd * dt * dt;
            qp[i + 2] = 1.0 / sqrt(z * z / d4 + eps);
        }
        const double *w = fw[s];
        for (long i = 0; i < ns; ++i)
            a0[i] = (w ? w[i] : 1.0) + stencil * (qp[i + 2] + 4.0 * qp[i + 1] + qp[i]);
        const double c = -2.0 * stencil;
        for (long i = 0; i + 1 < ns; ++i)
            a1[i] = c * (qp[i + 2] + qp[i + 1]);
        a1[ns - 1] = 0.0;
        for (long i = 0; i + 2 < ns; ++i)
            a2[i] = stencil * qp[i + 2];
        a2[ns - 2] = a2[ns - 1] = 0.0;
        const double *r = rhs[s];
        double *xs = x[s];
        for (long i = 0; i < ns; ++i)
            xs[i] = r[i];
        status[s] = 0;
        if (ns > nmax)
            nmax = ns;
    }
    for (long j = 0; j < nmax; ++j) {                         /* the factors, interleaved */
        for (long s = 0; s < m; ++s) {
            const long ns = n[s];
            if (j >= ns || status[s])
                continue;
            const double *a0 = ab[s], *a1 = ab[s] + ns, *a2 = ab[s] + 2 * ns;
            double *d = work[s], *l1 = work[s] + ns, *l2 = work[s] + 2 * ns;
            double p1 = j >= 1 ? l1[j - 1] : 0.0;
            double p2 = j >= 2 ? l2[j - 2] : 0.0;
            double sum = a0[j] - p1 * p1 - p2 * p2;
            if (!(sum > 0.0)) {
                status[s] = j + 1;
                ++failed;
                continue;
            }
            double rt = sqrt(sum);
            d[j] = rt;
            double q = j >= 1 ? l2[j - 1] : 0.0;
            l1[j] = j + 1 < ns ? (a1[j] - q * p1) / rt : 0.0;
            l2[j] = j + 2 < ns ? a2[j] / rt : 0.0;
        }
    }
    for (long s = 0; s < m; ++s) {                            /* 1 / d, off the factors' chains */
        if (status[s])
            continue;
        const long ns = n[s];
        const double *d = work[s];
        double *inv = work[s] + 3 * ns;                       /* over q, no longer needed */
        for (long j = 0; j < ns; ++j)
            inv[j] = 1.0 / d[j];
    }
    for (long j = 0; j < nmax; ++j) {                         /* L y = b */
        for (long s = 0; s < m; ++s) {
            const long ns = n[s];
            if (j >= ns || status[s])
                continue;
            const double *l1 = work[s] + ns, *l2 = work[s] + 2 * ns, *inv = work[s] + 3 * ns;
            double *xs = x[s];
            double v = xs[j];
            if (j >= 1) v -= l1[j - 1] * xs[j - 1];
            if (j >= 2) v -= l2[j - 2] * xs[j - 2];
            xs[j] = v * inv[j];
        }
    }
    for (long k = 0; k < nmax; ++k) {                         /* L^T x = y, from the last row of each */
        for (long s = 0; s < m; ++s) {
            const long ns = n[s];
            if (k >= ns || status[s])
                continue;
            const long j = ns - 1 - k;
            const double *l1 = work[s] + ns, *l2 = work[s] + 2 * ns, *inv = work[s] + 3 * ns;
            double *xs = x[s];
            double v = xs[j];
            if (j + 1 < ns) v -= l1[j] * xs[j + 1];
            if (j + 2 < ns) v -= l2[j] * xs[j + 2];
            xs[j] = v * inv[j];
        }
    }
    for (long s = 0; s < m; ++s) {                            /* the derivative */
        const long ns = n[s];
        if (status[s])
            continue;
        const double two = par[6 * s + 5];
        const double *xs = x[s];
        double *g = grad[s];
        for (long i = 1; i + 1 < ns; ++i)
            g[i] = (xs[i + 1] - xs[i - 1]) / two;
        g[0] = (-3.0 * xs[0] + 4.0 * xs[1] - xs[2]) / two;
        g[ns - 1] = (3.0 * xs[ns - 1] - 4.0 * xs[ns - 2] + xs[ns - 3]) / two;
    }
    return failed;
}


#ifndef MG_TVR_GROUP
#define MG_TVR_GROUP 4
#endif

MG_INLINE long mg_tvr_steps_body(long m, const long *n, const double *par, const double *const *u,
                                 const double *const *rhs, const double *const *fw, double *const *ab,
                                 double *const *x, double *const *grad, double *const *work, long *status)
{
    /* groups of MG_TVR_GROUP signals: enough independent chains to overlap, few enough that
     * their rows stay in the cache */
    long failed = 0;
    for (long s = 0; s < m; s += MG_TVR_GROUP) {
        long k = m - s < MG_TVR_GROUP ? m - s : MG_TVR_GROUP;
        failed += tvr_group(k, n + s, par + 6 * s, u + s, rhs + s, fw + s, ab + s, x + s, grad + s, work + s,
                            status + s);
    }
    return failed;
}

MG_DISPATCH(long, mg_tvr_steps, (long m, const long *n, const double *par, const double *const *u,
                                 const double *const *rhs, const double *const *fw, double *const *ab,
                                 double *const *x, double *const *grad, double *const *work, long *status),
            (m, n, par, u, rhs, fw, ab, x, grad, work, status))


/* The sum of squares of each column of a row-major (m, k) matrix x, accumulated row by row
 * from 0: the order numpy.add.reduce(x * x, axis=0) takes on a C-contiguous x with k >= 2
 * (each product rounded, then added to its column's sum), so the same numbers. The column
 * normalisation of the fits' regressions (modelgen.identify.dense.column_norms), where
 * NumPy's reduction, an inner loop of k elements per row, cost 15 times the arithmetic. */
long mg_column_sumsq(long m, long k, const double *x, double *out)
{
    for (long j = 0; j < k; ++j)
        out[j] = 0.0;
    for (long i = 0; i < m; ++i) {
        const double *r = x + i * k;
        for (long j = 0; j < k; ++j)
            out[j] += r[j] * r[j];
    }
    return 0;
}


/* One rate's block of the equation-error scores' sensitivity to a column's noise
 * (modelgen.identify.noise.equation_error_meat): for the block of k columns at column
 * offset off of b (n, nb) row-major,
 *     b[t][off + c] += r[t] * (d[t][c] * e[t] - s[t] * th[t][c])
 * with d = dTheta (n, k), e the residuals (n), s = dTheta @ xi (n), th = Theta (n, k), and
 * r the regression rows' 0/1 mask (NULL: every row, no factor). The NumPy expressions'
 * operations in their order (the product d e, less the product s th, times r, added to
 * b), so the same numbers; one pass instead of five over the block. */
long mg_score_block(long n, long nb, long off, long k, const double *d, const double *e, const double *s,
                    const double *th, const double *r, double *b)
{
    for (long t = 0; t < n; ++t) {
        const double *dt = d + t * k, *tt = th + t * k;
        double *bt = b + t * nb + off;
        for (long c = 0; c < k; ++c) {
            double term = dt[c] * e[t];
            term -= s[t] * tt[c];
            if (r)
                term = r[t] * term;
            bt[c] += term;
        }
    }
    return 0;
}
