/* Steps of the Kalman filter of modelgen.uq.longrun._reml_filter: for G models at once, the
 * two AR(1) components' filtered states of every column of [u, X], in the order of the NumPy
 * steps it replaces (each operation rounded as NumPy rounds it; no contraction into fused
 * multiply-adds), so the numbers are the same to the last bit.
 *
 * Y:      (n, m) row-major, the columns [u, X] at every step; steps t0 .. t0 + steps - 1 here;
 * c:      (10, G): phi1, phi2, r, q1, q2, f11, f22, f12 (and two unused rows) per model;
 * P:      (3, G): P11, P22, P12, updated in place;
 * a1, a2: (G, m), the components' predicted states, updated in place;
 * V:      (G, block, m): the whitened innovations of the steps, V[g, j, :] for step t0 + j;
 * F:      (steps, G): the innovations' variances (their logarithms are taken by the caller). */

#pragma STDC FP_CONTRACT OFF

#include <math.h>

void mg_reml_steps(long G, long m, long t0, long steps, long block, const double *Y, const double *c,
                   double *P, double *a1, double *a2, double *V, double *F)
{
    const double *phi1 = c, *phi2 = c + G, *r = c + 2 * G, *q1 = c + 3 * G, *q2 = c + 4 * G;
    const double *f11 = c + 5 * G, *f22 = c + 6 * G, *f12 = c + 7 * G;
    double *P11 = P, *P22 = P + G, *P12 = P + 2 * G;
    for (long g = 0; g < G; g++) {
        double p11 = P11[g], p22 = P22[g], p12 = P12[g];
        double *x1 = a1 + g * m, *x2 = a2 + g * m;
        for (long j = 0; j < steps; j++) {
            const double *y = Y + (t0 + j) * m;
            double *w = V + (g * block + j) * m;
            double f = p11 + p22 + 2.0 * p12 + r[g];
            double root = sqrt(f);
            double k1 = (p11 + p12) / f, k2 = (p12 + p22) / f;
            F[j * G + g] = f;
            for (long i = 0; i < m; i++) {
                double v = y[i] - x1[i];
                v -= x2[i];
                w[i] = v / root;
                double t1 = k1 * v;
                x1[i] += t1;
                x1[i] *= phi1[g];
                double t2 = k2 * v;
                x2[i] += t2;
                x2[i] *= phi2[g];
            }
            double u11 = p11 - k1 * k1 * f, u22 = p22 - k2 * k2 * f, u12 = p12 - k1 * k2 * f;
            p11 = f11[g] * u11 + q1[g];
            p22 = f22[g] * u22 + q2[g];
            p12 = f12[g] * u12;
        }
        P11[g] = p11;
        P22[g] = p22;
        P12[g] = p12;
    }
}
