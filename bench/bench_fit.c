/* bench_fit.c - `make bench` for the reconstruction: fit time against
 * parameter error.
 *
 * Synthetic plate data of the standard scene's plan (6 incidences x 179
 * angles, T only or T and R) from each model with 1 % relative noise and
 * its std, made by the engine at x3 resolution (not the fit's own engine:
 * data the fit's engine made would hide its error); each fit is timed
 * (median of repeats, the work is deterministic so repeats differ only by
 * the machine's noise) with its count of forward evaluations and its
 * parameter error in units of its std. Then the full auto fit (every
 * family, the screenings, hybrid refinement) of each family's data and of
 * a gauss with a near-specular bump, the goal being under 1 s. */
#define _XOPEN_SOURCE 700
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "benchutil.h"
#include "family.h"
#include "fit.h"

#define DEG (M_PI / 180.0)
#define NI 6
#define NA 179
#define REPS 3

static double normal(unsigned long long *x)
{
    double u[2];
    for (int k = 0; k < 2; k++) {
        *x = *x * 6364136223846793005ull + 1442695040888963407ull;
        u[k] = ((*x >> 11) + 0.5) * (1.0 / 9007199254740992.0);
    }
    return sqrt(-2.0 * log(u[0])) * cos(2.0 * M_PI * u[1]);
}

static size_t make_data(const sim_scene *s, int both, fit_obs *obs)
{
    static sim_point pts[NI * 2 * NA];
    size_t n = 0;
    for (int i = 0; i < NI; i++)
        for (int side = 0; side < (both ? 2 : 1); side++)
            for (int a = 0; a < NA; a++)
                pts[n++] = (sim_point){(sim_side)side, 15.0 * i * DEG, (-89 + a) * DEG, 0.0};
    sim_opts o = {0};
    o.fast.scale = 3;
    sim_result r;
    char err[SIM_ERRLEN];
    if (sim_run(s, &o, pts, n, &r, err, sizeof err)) {
        fprintf(stderr, "bench: %s\n", err);
        exit(1);
    }
    double peak = 0.0;
    for (size_t k = 0; k < n; k++)
        if (pts[k].side == SIM_SIDE_T)
            peak = fmax(peak, r.bsdf[k]);
    unsigned long long x = 42;
    for (size_t k = 0; k < n; k++) {
        obs[k].p = pts[k];
        obs[k].std = 0.01 * r.bsdf[k] + 1e-5 * peak;
        obs[k].value = fmax(0.0, r.bsdf[k] * (1.0 + 0.01 * normal(&x)));
    }
    sim_result_free(&r);
    return n;
}

/* Median time of REPS fits; res keeps the last. */
static double timed_fit(const sim_scene *s, const fit_obs *obs, size_t n, const fit_opts *o, fit_result *res)
{
    double t[REPS];
    char err[FIT_ERRLEN];
    for (int k = 0; k < REPS; k++) {
        if (k)
            fit_result_free(res);
        double t0 = bench_now();
        if (fit_run(s, obs, n, o, res, err, sizeof err)) {
            fprintf(stderr, "bench: %s\n", err);
            exit(1);
        }
        t[k] = bench_now() - t0;
    }
    qsort(t, REPS, sizeof t[0], bench_cmp);
    return t[REPS / 2];
}

int main(void)
{
    static fit_obs obs[NI * 2 * NA];
    static const char *truth[] = {"gauss:sigma=10", "cauchy:gamma=6", "beckmann:alpha=0.15", "ggx:alpha=0.1"};
    printf("\nfit: standard plan, 1 %% noise, median of %d fits (fast engine)\n", REPS);
    printf("  %-20s %-4s %10s %7s %12s %10s   %s\n", "truth", "data", "time", "evals", "param error", "error/std",
           "status");
    for (int t = 0; t < 4; t++)
        for (int both = 0; both < 2; both++) {
            sim_scene s;
            sim_scene_default(&s);
            s.divergence = 0.1 * DEG;
            char err[SIM_ERRLEN];
            if (sim_ndf_parse(truth[t], &s.ndf, err, sizeof err))
                return 1;
            size_t n = make_data(&s, both, obs);
            fit_opts o = {0};
            o.model = s.ndf.family;
            o.hybrid = 0;
            fit_result r;
            double tm = timed_fit(&s, obs, n, &o, &r);
            double w = sim_family_of(s.ndf.family)->unit == SIM_WIDTH_ANGLE ? s.ndf.width / DEG : s.ndf.width;
            double e = r.params[0].value - w;
            printf("  %-20s %-4s %8.0f ms %7d %11.3f%% %10.2f   %s\n", truth[t], both ? "T,R" : "T", 1e3 * tm,
                   r.evaluations, 100.0 * e / w, fabs(e) / r.params[0].std, fit_status_name(r.status));
            fit_result_free(&r);
        }
    /* the full auto fit: every family, then hybrid refinement, of each
     * family's data and of a gauss with a near-specular bump */
    static const char *autos[] = {"gauss:sigma=10", "cauchy:gamma=6", "beckmann:alpha=0.15", "ggx:alpha=0.1",
                                  "hybrid:gauss:sigma=10;0:1.2,2.5:0.6,5:0"};
    for (size_t h = 0; h < sizeof autos / sizeof autos[0]; h++) {
        sim_scene s;
        sim_scene_default(&s);
        s.divergence = 0.1 * DEG;
        const char *spec = autos[h];
        char err[SIM_ERRLEN], got[512];
        if (sim_ndf_parse(spec, &s.ndf, err, sizeof err))
            return 1;
        size_t n = make_data(&s, 1, obs);
        fit_opts o = {0};
        o.model = FIT_MODEL_AUTO;
        o.hybrid = FIT_HYBRID_AUTO;
        fit_result r;
        double tm = timed_fit(&s, obs, n, &o, &r);
        sim_ndf_format(&r.ndf, got, sizeof got);
        printf("  auto fit of %s (T,R): %.0f ms, %d evals, %d nodes, rms %.3f, %s\n    -> %s\n    %s\n    %s\n",
               spec, 1e3 * tm, r.evaluations, r.hybrid_nodes, r.rms, fit_status_name(r.status), got, r.model_reason,
               r.hybrid_reason);
        fit_result_free(&r);
    }
    return 0;
}
