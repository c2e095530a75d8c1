/* The exact steps of a friction law linear in its states, composed in time
 * (modelgen.lawsim.exponential.integrate): y_{k+1} = E_k y_k + F_k for every application
 * of a batch, in the order of the sequential sweep of modelgen.lawsim.exponential.Integrator
 * (each state: its row of E times the states, then F).
 *
 * E:   (steps - 1, batch, n, n) row-major, the step matrices e^{h A_k};
 * F:   (steps - 1, batch, n), the input terms h phi1(h A_k) b_k;
 * x0:  (batch, n), the start states;
 * out: (batch, n, steps), out[b][i][0] = x0[b][i]. */

void mg_affine_sweep(long batch, long n, long steps, const double *E, const double *F, const double *x0,
                     double *out)
{
    for (long b = 0; b < batch; b++) {
        double y[n], z[n];
        double *ob = out + b * n * steps;
        for (long i = 0; i < n; i++) {
            y[i] = x0[b * n + i];
            ob[i * steps] = y[i];
        }
        for (long k = 0; k + 1 < steps; k++) {
            const double *e = E + (k * batch + b) * n * n;
            const double *f = F + (k * batch + b) * n;
            for (long i = 0; i < n; i++) {
                double acc = e[i * n] * y[0];
                for (long j = 1; j < n; j++)
                    acc += e[i * n + j] * y[j];
                z[i] = acc + f[i];
            }
            for (long i = 0; i < n; i++) {
                y[i] = z[i];
                ob[i * steps + k + 1] = y[i];
            }
        }
    }
}
