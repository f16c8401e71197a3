/* hybrid.c - the statistics behind hybrid refinement.
 *
 * A runs test asks whether the residuals in the lobes' cores are structured
 * (long runs of one sign) rather than noise, and the Bayesian information
 * criterion decides whether more table nodes pay for their parameters:
 * BIC penalises each parameter by ln n, stricter than AIC for the thousands
 * of points a scan gives, so noise alone does not buy nodes. */
#include <math.h>

#include "hybrid.h"

/* Adds one curve's runs and their expectation and variance under noise. */
static void close_curve(double np, double nm, double runs, double *tot)
{
    double N = np + nm;
    tot[0] += np + nm;
    tot[1] += runs;
    tot[4] += (np > 0) != (nm > 0); /* a curve of one sign */
    if (np == 0 || nm == 0) {
        tot[2] += N > 0 ? 1.0 : 0.0;
        return;
    }
    tot[2] += 2.0 * np * nm / N + 1.0;
    tot[3] += 2.0 * np * nm * (2.0 * np * nm - N) / (N * N * (N - 1.0));
}

double fit_runs_z(const double *r, const int *core, const int *newcurve, size_t n)
{
    double tot[5] = {0, 0, 0, 0, 0}; /* points, runs, expected runs, variance, one-sign curves */
    double np = 0, nm = 0, runs = 0;
    int prev = 0;
    for (size_t i = 0; i < n; i++) {
        if (newcurve[i] && i > 0) {
            close_curve(np, nm, runs, tot);
            np = nm = runs = 0;
            prev = 0;
        }
        if (!core[i] || r[i] == 0.0)
            continue;
        int sg = r[i] > 0 ? 1 : -1;
        if (sg > 0)
            np++;
        else
            nm++;
        if (sg != prev)
            runs++;
        prev = sg;
    }
    close_curve(np, nm, runs, tot);
    if (tot[0] < 10)
        return 0.0;
    if (tot[3] <= 0)
        return tot[4] > 0 ? -INFINITY : 0.0; /* every curve of one sign over many points */
    return (tot[1] - tot[2]) / sqrt(tot[3]);
}

double fit_bic(double chi2, size_t n, int k)
{
    double dn = (double)n;
    return dn * log(fmax(chi2, 1e-300) / dn) + k * log(dn);
}
