/* Lockstep max-real kernel over LANES matrices at once: lane l of every vector element
 * belongs to matrix l. Private to mg_eig.c, which includes this file once per lane
 * width (LANES = 2 with SSE2, LANES = 4 compiled for AVX2 and chosen at run time), with
 * SFX(name) giving each copy its own names.
 *
 * Balancing, the Householder reduction and the QR sweeps act on all lanes at once.
 * Each lane keeps its own active window and iteration count; a sweep runs over the
 * union of the windows, and where a lane has no reflector of its own (outside its
 * window, deflated, converged or failed) it gets the identity (t = u = 0). Outside its
 * window the union only touches entries that are exact zeros or blocks the eigenvalues
 * no longer depend on, so each lane's window sees exactly the scalar operations of
 * mg_max_real (no contraction to FMA: the file is compiled as ISO C), and the results are
 * bitwise those of one matrix at a time. */

typedef double SFX(vd) __attribute__((vector_size(8 * LANES)));
typedef long long SFX(vi) __attribute__((vector_size(8 * LANES)));
#define VD SFX(vd)
#define VI SFX(vi)
#define B_(i, j) b[(i) * m + (j)]
#define L_(i, j) b[(i) * m + (j)][l]

static inline __attribute__((always_inline)) VD SFX(splat)(double x)
{
    VD r;
    for (int l = 0; l < LANES; l++) r[l] = x;
    return r;
}
static inline __attribute__((always_inline)) int SFX(any)(VI mask)
{
    long long r = 0;
    for (int l = 0; l < LANES; l++) r |= mask[l];
    return r != 0;
}
static inline __attribute__((always_inline)) VD SFX(vsel)(VI mask, VD x, VD y)
{
    return (VD)((mask & (VI)x) | (~mask & (VI)y));
}
static inline __attribute__((always_inline)) VD SFX(vabs)(VD x)
{
    return (VD)((VI)x & ~(VI)SFX(splat)(-0.0));
}
static inline __attribute__((always_inline)) VD SFX(vsqrt)(VD x)
{
    VD r;
    for (int l = 0; l < LANES; l++) r[l] = sqrt(x[l]);
    return r;
}
static inline __attribute__((always_inline)) VD SFX(vcopysign)(VD mag, VD sgn)
{
    VI bit = (VI)SFX(splat)(-0.0);
    return (VD)(((VI)mag & ~bit) | ((VI)sgn & bit));
}

static inline __attribute__((always_inline)) void SFX(balance)(int n, int m, VD *b)
{
    const VD zero = SFX(splat)(0.0), one = SFX(splat)(1.0);
    int converged = 0;
    while (!converged) {
        converged = 1;
        for (int i = 0; i < n; i++) {
            VD col = zero, row = zero;
            for (int j = 0; j < i; j++) {
                col += SFX(vabs)(B_(j, i));
                row += SFX(vabs)(B_(i, j));
            }
            for (int j = i + 1; j < n; j++) {
                col += SFX(vabs)(B_(j, i));
                row += SFX(vabs)(B_(i, j));
            }
            VI live = (col != zero) & (row != zero);
            VD total = col + row, f = one, lo = row / 2.0, hi = row * 2.0;
            for (VI up; SFX(any)(up = live & (col < lo));) {
                f = SFX(vsel)(up, f * 2.0, f);
                col = SFX(vsel)(up, col * 4.0, col);
            }
            for (VI down; SFX(any)(down = live & (col >= hi));) {
                f = SFX(vsel)(down, f / 2.0, f);
                col = SFX(vsel)(down, col / 4.0, col);
            }
            VI change = live & ((col + row) / f < 0.95 * total);
            if (!SFX(any)(change)) continue;
            f = SFX(vsel)(change, f, one);
            converged = 0;
            VD g = 1.0 / f;
            for (int j = 0; j < n; j++) B_(i, j) *= g;
            for (int j = 0; j < n; j++) B_(j, i) *= f;
        }
    }
}

static inline __attribute__((always_inline)) void SFX(hessenberg)(int n, int m, VD *b)
{
    const VD zero = SFX(splat)(0.0);
    VD v[MG_NMAX];
    for (int k = 0; k < n - 2; k++) {
        VD scale = zero;
        for (int i = k + 1; i < n; i++) scale += SFX(vabs)(B_(i, k));
        VI ok = scale != zero;
        VD inv_scale = SFX(vsel)(ok, 1.0 / scale, zero), norm2 = zero;
        for (int i = k + 1; i < n; i++) {
            v[i] = B_(i, k) * inv_scale;
            norm2 += v[i] * v[i];
        }
        VD alpha = SFX(vcopysign)(SFX(vsqrt)(norm2), v[k + 1]);
        v[k + 1] += alpha;
        VD beta = alpha * v[k + 1];
        ok &= beta != zero;
        if (!SFX(any)(ok)) continue;
        VD inv_beta = SFX(vsel)(ok, 1.0 / beta, zero);
        for (int j = k + 1; j < n; j++) {
            VD s = zero;
            for (int i = k + 1; i < n; i++) s += v[i] * B_(i, j);
            s *= inv_beta;
            for (int i = k + 1; i < n; i++) B_(i, j) -= s * v[i];
        }
        for (int i = 0; i < n; i++) {
            VD s = zero;
            for (int j = k + 1; j < n; j++) s += B_(i, j) * v[j];
            s *= inv_beta;
            for (int j = k + 1; j < n; j++) B_(i, j) -= s * v[j];
        }
        B_(k + 1, k) = SFX(vsel)(ok, -alpha * scale, B_(k + 1, k));
        for (int i = k + 2; i < n; i++) B_(i, k) = SFX(vsel)(ok, zero, B_(i, k));
    }
}

/* Deflate lane l as far as possible (recording eigenvalues), then either leave it ready
 * for a sweep on [lo, hi] with the first column of the shift polynomial, or finished. */
static void SFX(lane_next)(int n, int m, VD *b, int l, struct lane *s)
{
    const double small = DBL_MIN * (n / DBL_EPSILON);
    const double norm = s->norm;
    while (s->hi >= 0) {
        int hi = s->hi, lo;
        for (lo = hi; lo > 0; lo--) {
            double d = fabs(L_(lo - 1, lo - 1)) + fabs(L_(lo, lo));
            if (d == 0.0) d = norm;
            if (fabs(L_(lo, lo - 1)) <= DBL_EPSILON * d || fabs(L_(lo, lo - 1)) <= small) {
                L_(lo, lo - 1) = 0.0;
                break;
            }
        }
        if (lo == hi) {
            if (L_(hi, hi) > s->max_real) s->max_real = L_(hi, hi);
            s->hi -= 1;
            s->iterations = 0;
            continue;
        }
        if (lo == hi - 1) {
            double wr[2], wi[2];
            eig2(L_(hi - 1, hi - 1), L_(hi - 1, hi), L_(hi, hi - 1), L_(hi, hi), wr, wi);
            for (int k = 0; k < 2; k++)
                if (wr[k] > s->max_real) s->max_real = wr[k];
            s->hi -= 2;
            s->iterations = 0;
            continue;
        }
        if (s->iterations >= MG_HQR_MAX_ITERATIONS(n)) {
            s->state = LANE_FAILED;
            return;
        }
        double q = 1.0 / norm;
        double x = L_(hi, hi) * q, y = L_(hi - 1, hi - 1) * q;
        double w = (L_(hi, hi - 1) * q) * (L_(hi - 1, hi) * q);
        if (s->iterations > 0 && s->iterations % 20 == 10) {     /* as hqr in mg_eig.c */
            double e = (fabs(L_(lo + 1, lo)) + fabs(L_(lo + 2, lo + 1))) * q;
            x = y = L_(lo, lo) * q + 0.75 * e;
            w = -0.4375 * e * e;
        } else if (s->iterations > 0 && s->iterations % 20 == 0) {
            double e = (fabs(L_(hi, hi - 1)) + fabs(L_(hi - 1, hi - 2))) * q;
            x = y = L_(hi, hi) * q + 0.75 * e;
            w = -0.4375 * e * e;
        }
        s->iterations++;
        double sum = x + y, prod = x * y - w;
        double h00 = L_(lo, lo) * q, h10 = L_(lo + 1, lo) * q;
        s->c0 = h00 * h00 + (L_(lo, lo + 1) * q) * h10 - sum * h00 + prod;
        s->c1 = h10 * (h00 + L_(lo + 1, lo + 1) * q - sum);
        s->c2 = h10 * (L_(lo + 2, lo + 1) * q);
        s->lo = lo;
        return;
    }
    s->state = LANE_DONE;
}

/* One Francis double-shift sweep for every lane in LANE_SWEEP; b has a zero row and
 * column n so that three-row reflectors reach one past the last window. */
static inline __attribute__((always_inline)) void SFX(sweep)(int m, VD *b, const struct lane *s)
{
    const VD zero = SFX(splat)(0.0);
    int from = MG_NMAX, to = -1;
    VI lo, hi;
    VD f0 = zero, f1 = zero, f2 = zero;
    for (int l = 0; l < LANES; l++) {
        lo[l] = hi[l] = -1;                        /* not sweeping: never on */
        if (s[l].state != LANE_SWEEP) continue;
        lo[l] = s[l].lo;
        hi[l] = s[l].hi;
        f0[l] = s[l].c0;
        f1[l] = s[l].c1;
        f2[l] = s[l].c2;
        if (s[l].lo < from) from = s[l].lo;
        if (s[l].hi > to) to = s[l].hi;
    }
    for (int k = from; k < to; k++) {
        VI kk = lo - lo + k;
        VI on = (kk >= lo) & (kk < hi), first = on & (kk == lo), three = kk < hi - 1;
        VD c0 = zero, c1 = zero, c2 = zero, scale = SFX(splat)(1.0);
        if (k > 0) {
            c0 = B_(k, k - 1);
            c1 = B_(k + 1, k - 1);
            c2 = B_(k + 2, k - 1);
        }
        c0 = SFX(vsel)(first, f0, c0);
        c1 = SFX(vsel)(first, f1, c1);
        c2 = SFX(vsel)(three, SFX(vsel)(first, f2, c2), zero);
        VD norm2 = c0 * c0 + c1 * c1 + c2 * c2;
        VI fine = (norm2 > 1e-290) & (norm2 < 1e290);
        if (SFX(any)(on & ~fine)) {
            for (int l = 0; l < LANES; l++) {
                if (!on[l] || fine[l]) continue;
                double sc = fabs(c0[l]) + fabs(c1[l]) + fabs(c2[l]);
                if (sc == 0.0) {
                    on[l] = 0;
                    first[l] = 0;
                    continue;
                }
                double inv = 1.0 / sc;
                c0[l] *= inv;
                c1[l] *= inv;
                c2[l] *= inv;
                norm2[l] = c0[l] * c0[l] + c1[l] * c1[l] + c2[l] * c2[l];
                scale[l] = sc;
            }
        }
        if (!SFX(any)(on)) continue;
        VD alpha = SFX(vcopysign)(SFX(vsqrt)(norm2), c0);
        VD v0 = c0 + alpha;
        if (k > 0) {
            VI put = on & ~first;
            B_(k, k - 1) = SFX(vsel)(put, -alpha * scale, B_(k, k - 1));
            B_(k + 1, k - 1) = SFX(vsel)(put, zero, B_(k + 1, k - 1));
            B_(k + 2, k - 1) = SFX(vsel)(put & three, zero, B_(k + 2, k - 1));
        }
        VD r = 1.0 / (v0 * alpha);
        VD t = SFX(vsel)(on, v0 * v0 * r, zero);
        VD u1 = SFX(vsel)(on, c1 * alpha * r, zero), u2 = SFX(vsel)(on, c2 * alpha * r, zero);
        for (int j = k; j <= to; j++) {
            VD x0 = B_(k, j), x1 = B_(k + 1, j), x2 = B_(k + 2, j);
            VD p = t * (x0 + u1 * x1 + u2 * x2);
            B_(k, j) = x0 - p;
            B_(k + 1, j) = x1 - p * u1;
            B_(k + 2, j) = x2 - p * u2;
        }
        int last = (k + 3 < to) ? k + 3 : to;
        for (int i = from; i <= last; i++) {
            VD x0 = B_(i, k), x1 = B_(i, k + 1), x2 = B_(i, k + 2);
            VD p = t * (x0 + u1 * x1 + u2 * x2);
            B_(i, k) = x0 - p;
            B_(i, k + 1) = x1 - p * u1;
            B_(i, k + 2) = x2 - p * u2;
        }
    }
}

/* a[l]: the n x n row-major matrix of lane l (destroyed); out[l]: its largest real part. */
static inline __attribute__((always_inline)) void SFX(max_real)(int n, double *const *a, double *out)
{
    const int m = n + 1;
    const VD zero = SFX(splat)(0.0);
    double unscale[LANES];
    VD b[(MG_NMAX + 1) * (MG_NMAX + 1)];
    for (int l = 0; l < LANES; l++) unscale[l] = prescale(n, a[l]);
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++)
            for (int l = 0; l < LANES; l++) B_(i, j)[l] = a[l][i * n + j];
        B_(i, n) = zero;
    }
    for (int j = 0; j <= n; j++) B_(n, j) = zero;
    SFX(balance)(n, m, b);
    SFX(hessenberg)(n, m, b);
    VD norm = zero;
    for (int i = 0; i < n; i++)
        for (int j = (i > 0 ? i - 1 : 0); j < n; j++) norm += SFX(vabs)(B_(i, j));
    struct lane s[LANES];
    int sweeping = 0;
    for (int l = 0; l < LANES; l++) {
        s[l].norm = norm[l];
        s[l].hi = n - 1;
        s[l].iterations = 0;
        s[l].max_real = -INFINITY;
        if (!isfinite(norm[l])) s[l].state = LANE_FAILED;
        else if (norm[l] == 0.0) {
            s[l].state = LANE_DONE;
            s[l].max_real = 0.0;
        } else {
            s[l].state = LANE_SWEEP;
            SFX(lane_next)(n, m, b, l, &s[l]);
        }
        sweeping |= s[l].state == LANE_SWEEP;
    }
    while (sweeping) {
        SFX(sweep)(m, b, s);
        sweeping = 0;
        for (int l = 0; l < LANES; l++)
            if (s[l].state == LANE_SWEEP) {
                SFX(lane_next)(n, m, b, l, &s[l]);
                sweeping |= s[l].state == LANE_SWEEP;
            }
    }
    for (int l = 0; l < LANES; l++) out[l] = s[l].state == LANE_FAILED ? NAN : s[l].max_real * unscale[l];
}

/* The sizes of the shipped models get their own compiled copies (constant loop bounds). */
static void SFX(max_real_sized)(int n, double *const *a, double *out)
{
    switch (n) {
    case 4: SFX(max_real)(4, a, out); break;
    case 6: SFX(max_real)(6, a, out); break;
    default: SFX(max_real)(n, a, out);
    }
}

#undef VD
#undef VI
#undef B_
#undef L_
