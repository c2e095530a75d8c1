/* Small dense eigenvalue kernel: balancing, Householder reduction to upper
 * Hessenberg form, Francis double-shift QR on the active window (eigenvalues
 * only), and polynomial stability tests. See mg_eig.h and docs/codegen.md. */
#include "mg_eig.h"

#include <complex.h>
#include <float.h>
#include <math.h>
#include <string.h>
#ifdef _OPENMP
#include <omp.h>
#endif

#define A_(i, j) a[(i) * n + (j)]

/* Diagonal similarity by powers of 2 so rows and columns have comparable norms
 * (Parlett-Reinsch). Exact in floating point; leaves eigenvalues unchanged. */
static void balance(int n, double *a)
{
    int converged = 0;
    while (!converged) {
        converged = 1;
        for (int i = 0; i < n; i++) {
            double col = 0.0, row = 0.0;
            for (int j = 0; j < n; j++) {
                if (j == i) continue;
                col += fabs(A_(j, i));
                row += fabs(A_(i, j));
            }
            if (col == 0.0 || row == 0.0) continue;
            double total = col + row, f = 1.0;
            double lo = row / 2.0, hi = row * 2.0;
            while (col < lo) { f *= 2.0; col *= 4.0; }
            while (col >= hi) { f /= 2.0; col /= 4.0; }
            if ((col + row) / f < 0.95 * total) {
                converged = 0;
                double g = 1.0 / f;
                for (int j = 0; j < n; j++) A_(i, j) *= g;
                for (int j = 0; j < n; j++) A_(j, i) *= f;
            }
        }
    }
}

/* Orthogonal reduction to upper Hessenberg form by Householder reflectors. */
static void hessenberg(int n, double *a)
{
    double v[MG_NMAX];
    for (int k = 0; k < n - 2; k++) {
        double scale = 0.0;
        for (int i = k + 1; i < n; i++) scale += fabs(A_(i, k));
        if (scale == 0.0) continue;
        double norm2 = 0.0, inv_scale = 1.0 / scale;
        for (int i = k + 1; i < n; i++) {
            v[i] = A_(i, k) * inv_scale;
            norm2 += v[i] * v[i];
        }
        double alpha = copysign(sqrt(norm2), v[k + 1]);
        v[k + 1] += alpha;                      /* v = x + sign(x0)|x| e1 */
        double beta = alpha * v[k + 1];         /* v'v / 2 */
        if (beta == 0.0) continue;
        double inv_beta = 1.0 / beta;
        for (int j = k + 1; j < n; j++) {       /* left: rows k+1.., cols k+1.. */
            double s = 0.0;
            for (int i = k + 1; i < n; i++) s += v[i] * A_(i, j);
            s *= inv_beta;
            for (int i = k + 1; i < n; i++) A_(i, j) -= s * v[i];
        }
        for (int i = 0; i < n; i++) {           /* right: all rows, cols k+1.. */
            double s = 0.0;
            for (int j = k + 1; j < n; j++) s += A_(i, j) * v[j];
            s *= inv_beta;
            for (int j = k + 1; j < n; j++) A_(i, j) -= s * v[j];
        }
        A_(k + 1, k) = -alpha * scale;
        for (int i = k + 2; i < n; i++) A_(i, k) = 0.0;
    }
}

/* Eigenvalues of the 2x2 block [[p, q], [r, s]]. */
static void eig2(double p, double q, double r, double s, double *wr, double *wi)
{
    double scale = fabs(p) + fabs(q) + fabs(r) + fabs(s);
    if (scale == 0.0) {
        wr[0] = wr[1] = wi[0] = wi[1] = 0.0;
        return;
    }
    if (scale > 1e150 || scale < 1e-150) {  /* keep the squares below representable */
        double inv = 1.0 / scale;
        eig2(p * inv, q * inv, r * inv, s * inv, wr, wi);
        for (int k = 0; k < 2; k++) {
            wr[k] *= scale;
            wi[k] *= scale;
        }
        return;
    }
    double half = 0.5 * (p - s);
    double disc = half * half + q * r;
    if (disc >= 0.0) {
        double z = half + copysign(sqrt(disc), half);
        wr[0] = s + z;
        wr[1] = (z != 0.0) ? s - (q * r) / z : s + z;
        wi[0] = wi[1] = 0.0;
    } else {
        double mid = s + half, im = sqrt(-disc);
        wr[0] = wr[1] = mid;
        wi[0] = im;
        wi[1] = -im;
    }
}

/* Sweeps without a deflation before the QR iteration gives up (LAPACK's dlahqr: 30 per
 * row of the window, at least 300). */
#define MG_HQR_MAX_ITERATIONS(n) (30 * ((n) > 10 ? (n) : 10))

/* Francis double-shift QR on an upper Hessenberg matrix, eigenvalues only:
 * each sweep touches only the active, unreduced window [lo, hi]. */
static int hqr(int n, double *a, double *wr, double *wi)
{
    double norm = 0.0;
    for (int i = 0; i < n; i++)
        for (int j = (i > 0 ? i - 1 : 0); j < n; j++) norm += fabs(A_(i, j));
    if (!isfinite(norm)) return -1;
    if (norm == 0.0) {
        for (int i = 0; i < n; i++) wr[i] = wi[i] = 0.0;
        return 0;
    }
    const double small = DBL_MIN * (n / DBL_EPSILON);  /* below this, deflate (underflow) */
    int hi = n - 1, iterations = 0;
    while (hi >= 0) {
        int lo;
        for (lo = hi; lo > 0; lo--) {
            double s = fabs(A_(lo - 1, lo - 1)) + fabs(A_(lo, lo));
            if (s == 0.0) s = norm;
            if (fabs(A_(lo, lo - 1)) <= DBL_EPSILON * s || fabs(A_(lo, lo - 1)) <= small) {
                A_(lo, lo - 1) = 0.0;
                break;
            }
        }
        if (lo == hi) {
            wr[hi] = A_(hi, hi);
            wi[hi] = 0.0;
            hi -= 1;
            iterations = 0;
            continue;
        }
        if (lo == hi - 1) {
            eig2(A_(hi - 1, hi - 1), A_(hi - 1, hi), A_(hi, hi - 1), A_(hi, hi), wr + hi - 1, wi + hi - 1);
            hi -= 2;
            iterations = 0;
            continue;
        }
        if (iterations >= MG_HQR_MAX_ITERATIONS(n)) return -1;
        /* shifts: eigenvalues of the trailing 2x2 (sum, product); ad hoc exceptional
         * shifts break rare cycles, alternately from the window's top and its bottom (as
         * LAPACK's dlahqr: from the bottom alone, a matrix with eigenvalues -7.7 +- 1.0i
         * and 9.5 +- 1.2i cycled without deflating). Everything here is in units of the
         * matrix norm, so the squares below neither overflow nor underflow (the
         * reflector is scale-free). */
        double q = 1.0 / norm;
        double x = A_(hi, hi) * q, y = A_(hi - 1, hi - 1) * q;
        double w = (A_(hi, hi - 1) * q) * (A_(hi - 1, hi) * q);
        if (iterations > 0 && iterations % 20 == 10) {
            double e = (fabs(A_(lo + 1, lo)) + fabs(A_(lo + 2, lo + 1))) * q;
            x = y = A_(lo, lo) * q + 0.75 * e;
            w = -0.4375 * e * e;
        } else if (iterations > 0 && iterations % 20 == 0) {
            double e = (fabs(A_(hi, hi - 1)) + fabs(A_(hi - 1, hi - 2))) * q;
            x = y = A_(hi, hi) * q + 0.75 * e;
            w = -0.4375 * e * e;
        }
        iterations++;
        double sum = x + y, prod = x * y - w;
        /* first column of (H - s1 I)(H - s2 I) restricted to the window, scaled by 1/norm^2 */
        double h00 = A_(lo, lo) * q, h10 = A_(lo + 1, lo) * q;
        double c0 = h00 * h00 + (A_(lo, lo + 1) * q) * h10 - sum * h00 + prod;
        double c1 = h10 * (h00 + A_(lo + 1, lo + 1) * q - sum);
        double c2 = h10 * (A_(lo + 2, lo + 1) * q);
        for (int k = lo; k < hi; k++) {
            int size = (k < hi - 1) ? 3 : 2;
            if (k > lo) {
                c0 = A_(k, k - 1);
                c1 = A_(k + 1, k - 1);
                c2 = (size == 3) ? A_(k + 2, k - 1) : 0.0;
            }
            double scale = 1.0;
            double norm2 = c0 * c0 + c1 * c1 + c2 * c2;
            if (!(norm2 > 1e-290 && norm2 < 1e290)) {  /* rescale only when squares could
                                                         under- or overflow */
                scale = fabs(c0) + fabs(c1) + fabs(c2);
                if (scale == 0.0) continue;
                double inv_scale = 1.0 / scale;
                c0 *= inv_scale; c1 *= inv_scale; c2 *= inv_scale;
                norm2 = c0 * c0 + c1 * c1 + c2 * c2;
            }
            double alpha = copysign(sqrt(norm2), c0);
            double v0 = c0 + alpha;
            if (k > lo) {
                A_(k, k - 1) = -alpha * scale;
                A_(k + 1, k - 1) = 0.0;
                if (size == 3) A_(k + 2, k - 1) = 0.0;
            }
            /* H = I - t u u' with u = (1, v1/v0, v2/v0), t = v0^2 / beta */
            double r = 1.0 / (v0 * alpha);
            double t = v0 * v0 * r, u1 = c1 * alpha * r, u2 = c2 * alpha * r;
            if (size == 3) {
                for (int j = k; j <= hi; j++) {
                    double s = t * (A_(k, j) + u1 * A_(k + 1, j) + u2 * A_(k + 2, j));
                    A_(k, j) -= s;
                    A_(k + 1, j) -= s * u1;
                    A_(k + 2, j) -= s * u2;
                }
                int last = (k + 3 < hi) ? k + 3 : hi;
                for (int i = lo; i <= last; i++) {
                    double s = t * (A_(i, k) + u1 * A_(i, k + 1) + u2 * A_(i, k + 2));
                    A_(i, k) -= s;
                    A_(i, k + 1) -= s * u1;
                    A_(i, k + 2) -= s * u2;
                }
            } else {
                for (int j = k; j <= hi; j++) {
                    double s = t * (A_(k, j) + u1 * A_(k + 1, j));
                    A_(k, j) -= s;
                    A_(k + 1, j) -= s * u1;
                }
                for (int i = lo; i <= hi; i++) {
                    double s = t * (A_(i, k) + u1 * A_(i, k + 1));
                    A_(i, k) -= s;
                    A_(i, k + 1) -= s * u1;
                }
            }
        }
    }
    return 0;
}

static void sort_desc(int n, double *wr, double *wi)
{
    for (int i = 1; i < n; i++) {
        double r = wr[i], m = wi[i];
        int j = i - 1;
        while (j >= 0 && (wr[j] < r || (wr[j] == r && wi[j] < m))) {
            wr[j + 1] = wr[j];
            wi[j + 1] = wi[j];
            j--;
        }
        wr[j + 1] = r;
        wi[j + 1] = m;
    }
}

int mg_eigvals(int n, double *a, double *wr, double *wi)
{
    if (n < 1 || n > MG_NMAX) return -1;
    /* bring the largest entry near 1 by an exact power of two when it is extreme, so
     * that the deflation threshold and the squares in the shifts stay meaningful */
    double amax = 0.0;
    for (int i = 0; i < n * n; i++) amax = fmax(amax, fabs(a[i]));
    double unscale = 1.0;
    if (amax > 0.0 && (amax < 1e-100 || amax > 1e100)) {
        int e = ilogb(amax);   /* below -1022 for a subnormal amax: 2^-e itself would overflow */
        unscale = ldexp(1.0, e);
        for (int i = 0; i < n * n; i++) a[i] = ldexp(a[i], -e);
    }
    balance(n, a);
    hessenberg(n, a);
    if (hqr(n, a, wr, wi) != 0) {
        for (int i = 0; i < n; i++) wr[i] = wi[i] = NAN;
        return -1;
    }
    if (unscale != 1.0)
        for (int i = 0; i < n; i++) {
            wr[i] *= unscale;
            wi[i] *= unscale;
        }
    sort_desc(n, wr, wi);
    return 0;
}

double mg_max_real(int n, double *a)
{
    double wr[MG_NMAX], wi[MG_NMAX];
    if (mg_eigvals(n, a, wr, wi) != 0) return NAN;
    return wr[0];
}

/* Power-of-two prescaling of mg_eigvals; returns the factor to undo it. */
static double prescale(int n, double *a)
{
    double amax = 0.0;
    for (int i = 0; i < n * n; i++) {
        double v = fabs(a[i]);
        if (v > amax) amax = v;   /* NaN never counts, as with fmax */
    }
    if (amax > 0.0 && (amax < 1e-100 || amax > 1e100)) {
        int e = ilogb(amax);   /* as mg_eigvals: exact, also for a subnormal amax */
        for (int i = 0; i < n * n; i++) a[i] = ldexp(a[i], -e);
        return ldexp(1.0, e);
    }
    return 1.0;
}

/* Lockstep paths (mg_eig_lanes.h): several matrices per vector instruction, bitwise the
 * results of mg_max_real one matrix at a time. */
#if defined(__GNUC__) && defined(__SSE2__)
#define MG_LANES_SSE2 1
#endif
#if defined(MG_LANES_SSE2) && defined(__x86_64__) && !defined(__clang__) && !defined(MG_NO_AVX2)
#define MG_LANES_AVX2 1
#endif

#ifdef MG_LANES_SSE2
enum { LANE_SWEEP, LANE_DONE, LANE_FAILED };

struct lane {
    int state, lo, hi, iterations;
    double norm, max_real, c0, c1, c2;
};

#define LANES 2
#define SFX(name) name##_x2
#include "mg_eig_lanes.h"
#undef LANES
#undef SFX
#endif

#ifdef MG_LANES_AVX2
#pragma GCC push_options
#pragma GCC target("avx2")
#define LANES 4
#define SFX(name) name##_x4
#include "mg_eig_lanes.h"
#undef LANES
#undef SFX
#pragma GCC pop_options

#pragma GCC push_options
#pragma GCC target("avx512f")
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wpsabi"
#define LANES 8
#define SFX(name) name##_x8
#include "mg_eig_lanes.h"
#undef LANES
#undef SFX
#pragma GCC diagnostic pop
#pragma GCC pop_options

/* The widest lockstep path the CPU running this process has: 8 (AVX-512F), 4 (AVX2) or 2
 * (SSE2). Decided once; every thread computes the same value, so the race is benign. */
static int cpu_lanes(void)
{
    static int known = 0;
    if (!known) {
        __builtin_cpu_init();
        known = __builtin_cpu_supports("avx512f") ? 8 : __builtin_cpu_supports("avx2") ? 4 : 2;
    }
    return known;
}
static int have_avx2(void) { return cpu_lanes() >= 4; }
#endif

void mg_max_real2(int n, double *a0, double *a1, double *out)
{
    if (n < 1 || n > MG_NMAX) {
        out[0] = out[1] = NAN;
        return;
    }
#ifdef MG_LANES_SSE2
    double *a[2] = {a0, a1};
    max_real_sized_x2(n, a, out);
#else
    out[0] = mg_max_real(n, a0);
    out[1] = mg_max_real(n, a1);
#endif
}

void mg_max_real4(int n, double *const *a, double *out)
{
    if (n < 1 || n > MG_NMAX) {
        out[0] = out[1] = out[2] = out[3] = NAN;
        return;
    }
#ifdef MG_LANES_AVX2
    if (have_avx2()) {
        max_real_sized_x4(n, a, out);
        return;
    }
#endif
    mg_max_real2(n, a[0], a[1], out);
    mg_max_real2(n, a[2], a[3], out + 2);
}

void mg_max_real8(int n, double *const *a, double *out)
{
    if (n < 1 || n > MG_NMAX) {
        for (int l = 0; l < 8; l++) out[l] = NAN;
        return;
    }
#ifdef MG_LANES_AVX2
    if (cpu_lanes() >= 8) {
        max_real_sized_x8(n, a, out);
        return;
    }
#endif
    mg_max_real4(n, a, out);
    mg_max_real4(n, a + 4, out + 4);
}

int mg_lanes(void)
{
#ifdef MG_LANES_AVX2
    return cpu_lanes();
#endif
#ifdef MG_LANES_SSE2
    return 2;
#else
    return 1;
#endif
}

int mg_hurwitz_stable(int n, const double *c)
{
    double row0[MG_NMAX + 2], row1[MG_NMAX + 2];
    for (int i = 0; i <= n; i++)
        if (isnan(c[i])) return -1;
    double sgn = c[0] > 0.0 ? 1.0 : -1.0;
    if (c[0] == 0.0) return 0;
    /* Lienard-Chipart: all coefficients of one sign is necessary */
    for (int i = 1; i <= n; i++)
        if (!(sgn * c[i] > 0.0)) return 0;
    /* Routh array, two rows at a time; first column must stay positive */
    int w = n / 2 + 1;
    for (int j = 0; j < w + 1; j++) {
        row0[j] = (2 * j <= n) ? sgn * c[2 * j] : 0.0;
        row1[j] = (2 * j + 1 <= n) ? sgn * c[2 * j + 1] : 0.0;
    }
    for (int k = 2; k <= n; k++) {
        double pivot = row1[0];
        if (!(pivot > 0.0)) return 0;
        double next[MG_NMAX + 2];
        for (int j = 0; j < w; j++) next[j] = row0[j + 1] - row0[0] * row1[j + 1] / pivot;
        next[w] = 0.0;
        memcpy(row0, row1, sizeof(double) * (w + 1));
        memcpy(row1, next, sizeof(double) * (w + 1));
    }
    return row1[0] > 0.0 ? 1 : 0;
}

int mg_poly_roots(int n, const double *c, double *wr, double *wi)
{
    double complex z[MG_NMAX];
    double b[MG_NMAX + 1];
    for (int i = 0; i <= n; i++) b[i] = c[i] / c[0];
    /* start on a circle of radius max|b_i|^(1/i), slightly rotated */
    double radius = 0.0;
    for (int i = 1; i <= n; i++) {
        double r = pow(fabs(b[i]), 1.0 / i);
        if (r > radius) radius = r;
    }
    if (radius == 0.0) radius = 1.0;
    for (int k = 0; k < n; k++) z[k] = radius * cexp(I * (2.0 * M_PI * k / n + 0.4));
    int it;
    for (it = 1; it <= 100; it++) {
        double change = 0.0;
        for (int k = 0; k < n; k++) {
            double complex p = 1.0, dp = 0.0;
            for (int i = 1; i <= n; i++) {
                dp = dp * z[k] + p;
                p = p * z[k] + b[i];
            }
            if (p == 0.0) continue;
            double complex ratio = p / dp, repulsion = 0.0;
            for (int j = 0; j < n; j++)
                if (j != k) repulsion += 1.0 / (z[k] - z[j]);
            double complex step = ratio / (1.0 - ratio * repulsion);
            z[k] -= step;
            double rel = cabs(step) / (cabs(z[k]) + DBL_MIN);
            if (rel > change) change = rel;
        }
        if (change < 4.0 * DBL_EPSILON) break;
    }
    for (int k = 0; k < n; k++) {          /* one Newton polish */
        double complex p = 1.0, dp = 0.0;
        for (int i = 1; i <= n; i++) {
            dp = dp * z[k] + p;
            p = p * z[k] + b[i];
        }
        if (dp != 0.0) z[k] -= p / dp;
        wr[k] = creal(z[k]);
        wi[k] = cimag(z[k]);
    }
    sort_desc(n, wr, wi);
    return it > 100 ? -1 : it;
}

int mg_solve(int n, double *a, double *b)
{
    for (int k = 0; k < n; k++) {
        int pivot = k;
        for (int i = k + 1; i < n; i++)
            if (fabs(A_(i, k)) > fabs(A_(pivot, k))) pivot = i;
        if (!(fabs(A_(pivot, k)) > 0.0)) return -1;
        if (pivot != k) {
            for (int j = 0; j < n; j++) {
                double t = A_(k, j);
                A_(k, j) = A_(pivot, j);
                A_(pivot, j) = t;
            }
            double t = b[k];
            b[k] = b[pivot];
            b[pivot] = t;
        }
        for (int i = k + 1; i < n; i++) {
            double f = A_(i, k) / A_(k, k);
            for (int j = k; j < n; j++) A_(i, j) -= f * A_(k, j);
            b[i] -= f * b[k];
        }
    }
    for (int k = n - 1; k >= 0; k--) {
        double s = b[k];
        for (int j = k + 1; j < n; j++) s -= A_(k, j) * b[j];
        b[k] = s / A_(k, k);
    }
    return 0;
}

static int n_threads_requested = 0;

void mg_set_threads(int n_threads) { n_threads_requested = n_threads; }

int mg_get_threads(void)
{
#ifdef _OPENMP
    return n_threads_requested > 0 ? n_threads_requested : omp_get_max_threads();
#else
    return 1;
#endif
}

void mg_eigvals_batch(long n_mat, int n, const double *a, double *wr, double *wi)
{
    int nt = mg_get_threads();
    (void)nt;
#pragma omp parallel for schedule(dynamic, 512) num_threads(nt)
    for (long k = 0; k < n_mat; k++) {
        double work[MG_NMAX * MG_NMAX];
        memcpy(work, a + k * n * n, sizeof(double) * n * n);
        mg_eigvals(n, work, wr + k * n, wi + k * n);
    }
}

void mg_max_real_batch(long n_mat, int n, const double *a, double *out)
{
    int nt = mg_get_threads();
    (void)nt;
#pragma omp parallel for schedule(dynamic, 512) num_threads(nt)
    for (long k = 0; k < n_mat; k++) {
        double work[MG_NMAX * MG_NMAX];
        memcpy(work, a + k * n * n, sizeof(double) * n * n);
        out[k] = mg_max_real(n, work);
    }
}

void mg_max_real2_batch(long n_mat, int n, const double *a, double *out)
{
    int nt = mg_get_threads();
    (void)nt;
#pragma omp parallel for schedule(dynamic, 256) num_threads(nt)
    for (long k = 0; k < n_mat / 2; k++) {
        double w0[MG_NMAX * MG_NMAX], w1[MG_NMAX * MG_NMAX];
        memcpy(w0, a + 2 * k * n * n, sizeof(double) * n * n);
        memcpy(w1, a + (2 * k + 1) * n * n, sizeof(double) * n * n);
        mg_max_real2(n, w0, w1, out + 2 * k);
    }
    if (n_mat % 2) {
        double w[MG_NMAX * MG_NMAX];
        memcpy(w, a + (n_mat - 1) * n * n, sizeof(double) * n * n);
        out[n_mat - 1] = mg_max_real(n, w);
    }
}

void mg_max_real4_batch(long n_mat, int n, const double *a, double *out)
{
    int nt = mg_get_threads();
    (void)nt;
#pragma omp parallel for schedule(dynamic, 128) num_threads(nt)
    for (long k = 0; k < n_mat / 4; k++) {
        double w[4][MG_NMAX * MG_NMAX];
        double *p[4] = {w[0], w[1], w[2], w[3]};
        for (int l = 0; l < 4; l++) memcpy(w[l], a + (4 * k + l) * n * n, sizeof(double) * n * n);
        mg_max_real4(n, p, out + 4 * k);
    }
    for (long k = n_mat - n_mat % 4; k < n_mat; k++) {
        double w[MG_NMAX * MG_NMAX];
        memcpy(w, a + k * n * n, sizeof(double) * n * n);
        out[k] = mg_max_real(n, w);
    }
}

void mg_max_real8_batch(long n_mat, int n, const double *a, double *out)
{
    int nt = mg_get_threads();
    (void)nt;
#pragma omp parallel for schedule(dynamic, 64) num_threads(nt)
    for (long k = 0; k < n_mat / 8; k++) {
        double w[8][MG_NMAX * MG_NMAX];
        double *p[8];
        for (int l = 0; l < 8; l++) {
            p[l] = w[l];
            memcpy(w[l], a + (8 * k + l) * n * n, sizeof(double) * n * n);
        }
        mg_max_real8(n, p, out + 8 * k);
    }
    for (long k = n_mat - n_mat % 8; k < n_mat; k++) {
        double w[MG_NMAX * MG_NMAX];
        memcpy(w, a + k * n * n, sizeof(double) * n * n);
        out[k] = mg_max_real(n, w);
    }
}

void mg_hurwitz_batch(long n_poly, int n, const double *c, signed char *out)
{
    int nt = mg_get_threads();
    (void)nt;
#pragma omp parallel for schedule(dynamic, 512) num_threads(nt)
    for (long k = 0; k < n_poly; k++) out[k] = (signed char)mg_hurwitz_stable(n, c + k * (n + 1));
}

void mg_poly_roots_batch(long n_poly, int n, const double *c, double *wr, double *wi)
{
    int nt = mg_get_threads();
    (void)nt;
#pragma omp parallel for schedule(dynamic, 512) num_threads(nt)
    for (long k = 0; k < n_poly; k++) mg_poly_roots(n, c + k * (n + 1), wr + k * n, wi + k * n);
}
