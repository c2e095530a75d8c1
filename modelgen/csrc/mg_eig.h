/* Small dense eigenvalue kernel and polynomial stability tests.
 *
 * All matrices are real, square, row-major, n <= MG_NMAX. The routines are
 * re-entrant (no global state) so batch loops may call them from any thread.
 */
#ifndef MG_EIG_H
#define MG_EIG_H

#define MG_NMAX 16

/* Eigenvalues of the n x n matrix a (row-major, destroyed on return).
 * wr, wi: real and imaginary parts, length n, sorted by descending real part
 * (ties: descending imaginary part). Returns 0, or -1 if the QR iteration did
 * not converge (then wr, wi are NaN). NaN/Inf in a gives NaN output and -1. */
int mg_eigvals(int n, double *a, double *wr, double *wi);

/* Largest real part of the eigenvalues of a (destroyed); NaN on failure. */
double mg_max_real(int n, double *a);

/* Largest real parts of two matrices at once (both destroyed): out[0] for a0, out[1]
 * for a1, each equal to mg_max_real of that matrix alone. The matrices are processed in
 * lockstep, two doubles per instruction where SSE2 is available. */
void mg_max_real2(int n, double *a0, double *a1, double *out);

/* Largest real parts of four matrices at once (all destroyed): out[l] for a[l], each
 * equal to mg_max_real of that matrix alone. Four doubles per instruction when the CPU
 * has AVX2 (checked at run time), else two mg_max_real2 calls. */
void mg_max_real4(int n, double *const *a, double *out);

/* The same for eight matrices: one AVX-512F pass where the CPU has it, else two
 * mg_max_real4 calls. */
void mg_max_real8(int n, double *const *a, double *out);

/* Matrices per vector instruction in the widest lockstep path this CPU runs (1, 2, 4, 8). */
int mg_lanes(void);

/* Sign-only stability of the real polynomial
 *   c[0] s^n + c[1] s^(n-1) + ... + c[n],  c[0] != 0.
 * Returns 1 if every root has negative real part (Routh-Hurwitz: Lienard-Chipart
 * coefficient test, then the Routh first column), 0 otherwise, -1 for NaN input. */
int mg_hurwitz_stable(int n, const double *c);

/* Roots of the same polynomial by Aberth-Ehrlich iteration with a final Newton
 * polish (the alternative measured against QR; kept for benchmarks).
 * Returns the number of iterations used, or -1 if not converged. */
int mg_poly_roots(int n, const double *c, double *wr, double *wi);

/* Solve a x = b in place (a: n x n row-major, destroyed; b: overwritten by x) by
 * Gaussian elimination with partial pivoting. Returns 0, or -1 if a is singular. */
int mg_solve(int n, double *a, double *b);

/* Batched forms over n_mat matrices stored contiguously (a[k*n*n ...]),
 * threaded with OpenMP when compiled with it. a is not modified. */
void mg_eigvals_batch(long n_mat, int n, const double *a, double *wr, double *wi);
void mg_max_real_batch(long n_mat, int n, const double *a, double *out);
/* Same results as mg_max_real_batch; matrices 2k and 2k+1 go through mg_max_real2. */
void mg_max_real2_batch(long n_mat, int n, const double *a, double *out);
/* Same results again; matrices 4k..4k+3 go through mg_max_real4. */
void mg_max_real4_batch(long n_mat, int n, const double *a, double *out);
void mg_max_real8_batch(long n_mat, int n, const double *a, double *out);
void mg_hurwitz_batch(long n_poly, int n, const double *c, signed char *out);
void mg_poly_roots_batch(long n_poly, int n, const double *c, double *wr, double *wi);

/* Number of threads for the batch loops (<= 0: the OpenMP default). */
void mg_set_threads(int n_threads);
int mg_get_threads(void);

#endif
