/* bench_sim.c - `make bench` for the simulator: speed against error.
 *
 * For the standard scene and a near-specular variant, every engine and
 * resolution setting is timed (median of repeated full evaluations: 6
 * incidences x T and R x 179 angles) and compared with a converged
 * reference (the fast engine at a resolution far above any default, itself
 * checked against the Monte Carlo engine by the tests). Errors are relative
 * to each curve's diffuse peak: points within the detector and beam radius
 * of the polished face's delta are left out of both, since there the
 * analytic delta, identical in every setting, dominates. */
#define _XOPEN_SOURCE 700
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "benchutil.h"
#include "sim.h"

#define DEG (M_PI / 180.0)
#define NI 6
#define NA 179

static sim_point pts[NI * 2 * NA];

static size_t build_plan(void)
{
    size_t k = 0;
    for (int i = 0; i < NI; i++)
        for (int s = 0; s < 2; s++)
            for (int a = 0; a < NA; a++)
                pts[k++] = (sim_point){(sim_side)s, 15.0 * i * DEG, (-89 + a) * DEG, 0.0};
    return k;
}

/* Median wall time of reps evaluations; the last result is kept. */
static double timed(const sim_scene *s, const sim_opts *o, int reps, sim_result *keep)
{
    double t[64];
    char err[SIM_ERRLEN];
    for (int r = 0; r < reps; r++) {
        sim_result res;
        double t0 = bench_now();
        if (sim_run(s, o, pts, NI * 2 * NA, &res, err, sizeof err)) {
            fprintf(stderr, "bench: %s\n", err);
            exit(1);
        }
        t[r] = bench_now() - t0;
        if (r == reps - 1)
            *keep = res;
        else
            sim_result_free(&res);
    }
    qsort(t, (size_t)reps, sizeof t[0], bench_cmp);
    return t[reps / 2];
}

static void errors(const sim_scene *s, const double *ref, const double *v, double *emax, double *erms, int *worst)
{
    double excl = s->detector + s->divergence + 1e-9;
    *emax = 0.0;
    double sum = 0.0;
    int cnt = 0;
    for (int c = 0; c < NI * 2; c++) {
        const sim_point *p = &pts[c * NA];
        int delta_side = (s->rough == SIM_ROUGH_BACK) == (p->side == SIM_SIDE_R);
        double peak = 0.0;
        for (int a = 0; a < NA; a++)
            if (!(delta_side && fabs(p[a].theta_s - p[a].theta_i) <= excl))
                peak = fmax(peak, ref[c * NA + a]);
        for (int a = 0; a < NA; a++) {
            if (delta_side && fabs(p[a].theta_s - p[a].theta_i) <= excl)
                continue;
            double e = fabs(v[c * NA + a] - ref[c * NA + a]) / peak;
            if (e > *emax) {
                *emax = e;
                *worst = c * NA + a;
            }
            sum += e * e;
            cnt++;
        }
    }
    *erms = sqrt(sum / cnt);
}

static void row(const char *name, const sim_scene *s, const sim_opts *o, int reps, const double *ref)
{
    sim_result r;
    double t = timed(s, o, reps, &r), emax, erms;
    int w = 0;
    errors(s, ref, r.bsdf, &emax, &erms, &w);
    printf("  %-26s %10.2f ms %10.3f %% %10.3f %%   worst: %c %2.0f/%3.0f\n", name, 1e3 * t, 100 * emax, 100 * erms,
           pts[w].side == SIM_SIDE_T ? 'T' : 'R', pts[w].theta_i / DEG, pts[w].theta_s / DEG);
    sim_result_free(&r);
}

static void bench_scene(const char *title, const sim_scene *s)
{
    sim_opts ref_o = {0};
    ref_o.fast = (sim_fast_opts){48, 96, 91, 12, 50, 30, 1e-9, 0};
    sim_result ref;
    double tref = timed(s, &ref_o, 1, &ref);
    sim_fast_opts d = sim_fast_defaults(s);
    printf("\n%s\n  reference: fast n_mu=48 n_phi=96 n_out=91 n_tilt=12 det=50 beam=30 (%.0f ms)\n", title, 1e3 * tref);
    printf("  defaults here: n_mu=%d n_phi=%d n_out=%d n_tilt=%d det=%d beam=%d\n", d.n_mu, d.n_phi, d.n_out,
           d.n_tilt, d.det_rule, d.beam_rule);
    printf("  %-26s %13s %12s %12s   %s\n", "setting", "median time", "max err", "rms err", "worst point (side ti/ts)");
    static const double scale[] = {0.5, 1.0, 1.5};
    for (size_t k = 0; k < sizeof scale / sizeof scale[0]; k++) {
        sim_opts o = {0};
        o.fast = d;
        o.fast.n_mu = (int)ceil(d.n_mu * scale[k]);
        o.fast.n_phi = (int)ceil(d.n_phi * scale[k]);
        o.fast.n_out = (int)ceil(d.n_out * scale[k]);
        o.fast.n_tilt = (int)ceil(d.n_tilt * scale[k]);
        char name[64];
        snprintf(name, sizeof name, "fast x%.1f%s", scale[k], scale[k] == 1.0 ? " (default)" : "");
        row(name, s, &o, 5, ref.bsdf);
    }
    static const long samples[] = {2000, 10000};
    for (size_t k = 0; k < sizeof samples / sizeof samples[0]; k++) {
        sim_opts o = {0};
        o.engine = SIM_ENGINE_MC;
        o.samples = samples[k];
        o.seed = 7;
        char name[64];
        snprintf(name, sizeof name, "mc %ld photons/inc", samples[k]);
        row(name, s, &o, 1, ref.bsdf);
    }
    sim_result_free(&ref);
}

int main(void)
{
    setvbuf(stdout, NULL, _IOLBF, 0);
    build_plan();
    sim_scene s;
    sim_scene_default(&s);
    s.divergence = 0.1 * DEG;
    printf("gonio sim bench: %d incidences x T,R x %d angles = %d points per evaluation\n", NI, NA, NI * 2 * NA);
    bench_scene("standard scene (n 1.5, 2 mm, back rough, gauss sigma 10, shadowing, det 0.5, div 0.1)", &s);
    s.ndf.width = 1.0 * DEG;
    bench_scene("near-specular variant (gauss sigma 1)", &s);
    return 0;
}
