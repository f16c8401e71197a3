/* bench_scatter.c - `make bench` for multiple scattering (issue 16's
 * measurement first): how far a fit that models single scattering only
 * lands from the truth on data of a face that scatters between its
 * facets.
 *
 * Data: the standard scene's plate with a rough back face (Beckmann and
 * GGX, alpha 0.3 and 0.6), incidences 0, 30, 60, T and R from -85 to 85
 * deg by 5, made by the mc engine with the microsurface random walk
 * (every order, whose first order has height-correlated shadowing), with
 * single scattering and that correlated shadowing (what the walk's first
 * order alone gives), and, as the control, with single scattering and the
 * fit's separable shadowing (the same photon code, only the face's model
 * differs), 1 % relative noise on top of the mc's own error. Each is fitted by the fast
 * engine (single scattering, separable shadowing: today's fit) with the
 * family known and no table nodes. The control shows what the mc-against-
 * fast difference alone does; the rest is the model's. */
#define _XOPEN_SOURCE 700
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "benchutil.h"
#include "fit.h"

#define DEG (M_PI / 180.0)
#define NI 3
#define NA 35
#define N_PTS (NI * 2 * NA)

static double normal(unsigned long long *x)
{
    double u[2];
    for (int k = 0; k < 2; k++) {
        *x = *x * 6364136223846793005ull + 1442695040888963407ull;
        u[k] = ((*x >> 11) + 0.5) * (1.0 / 9007199254740992.0);
    }
    return sqrt(-2.0 * log(u[0])) * cos(2.0 * M_PI * u[1]);
}

/* The mc engine's data of scene s with 1 % noise; its R + T at each
 * incidence into rt. Exits on an engine error (a bench, not a library). */
static size_t make_data(const sim_scene *s, long samples, fit_obs *obs, double *rt, double *secs)
{
    static sim_point pts[N_PTS];
    size_t n = 0;
    for (int i = 0; i < NI; i++)
        for (int side = 0; side < 2; side++)
            for (int a = 0; a < NA; a++)
                pts[n++] = (sim_point){(sim_side)side, 30.0 * i * DEG, (-85 + 5 * a) * DEG, 0.0};
    sim_opts o = {.engine = SIM_ENGINE_MC, .samples = samples, .seed = 7};
    sim_result r;
    char err[SIM_ERRLEN];
    double t0 = bench_now();
    if (sim_run(s, &o, pts, n, &r, err, sizeof err)) {
        fprintf(stderr, "bench: %s\n", err);
        exit(1);
    }
    *secs = bench_now() - t0;
    double peak = 0.0;
    for (size_t k = 0; k < n; k++)
        peak = fmax(peak, pts[k].side == SIM_SIDE_T ? r.bsdf[k] : 0.0);
    unsigned long long x = 42;
    for (size_t k = 0; k < n; k++) {
        obs[k].p = pts[k];
        obs[k].std = hypot(0.01 * r.bsdf[k], r.std[k]) + 1e-5 * peak;
        obs[k].value = fmax(0.0, r.bsdf[k] + obs[k].std * normal(&x));
    }
    for (size_t i = 0; i < r.n_energy && i < NI; i++)
        rt[i] = r.energy[i].r + r.energy[i].t;
    sim_result_free(&r);
    return n;
}

int main(int argc, char **argv)
{
    long samples = argc > 1 ? atol(argv[1]) : 40000;
    static const char *truth[] = {"beckmann:alpha=0.3", "beckmann:alpha=0.6", "ggx:alpha=0.3", "ggx:alpha=0.6"};
    static fit_obs obs[N_PTS];
    printf("\nmultiple scattering: mc data (%ld photons per incidence; every order by the random walk, single scattering\n"
           "with its correlated shadowing, or with the fit's separable one as the control) fitted by today's fit (fast\n"
           "engine, single scattering, separable shadowing, family known, no nodes)\n",
           samples);
    printf("  %-20s %-10s %-20s %9s %9s %9s %7s %8s\n", "truth", "data", "R + T at 0/30/60", "alpha", "bias",
           "error/std", "rms", "mc s");
    for (size_t t = 0; t < sizeof truth / sizeof *truth; t++)
        for (int kind = 2; kind >= 0; kind--) { /* 2 multiple, 1 single correlated, 0 single separable */
            int multiple = kind == 2;
            sim_scene s;
            sim_scene_default(&s);
            char err[SIM_ERRLEN];
            if (sim_ndf_parse(truth[t], &s.ndf, err, sizeof err))
                return 1;
            s.scattering = multiple ? SIM_SCATTER_MULTIPLE : SIM_SCATTER_SINGLE;
            s.shadowing = kind ? SIM_SHADOW_CORRELATED : SIM_SHADOW_SEPARABLE;
            double rt[NI] = {0}, secs;
            size_t n = make_data(&s, samples, obs, rt, &secs);
            sim_scene f = s;
            f.scattering = SIM_SCATTER_SINGLE;
            f.shadowing = SIM_SHADOW_SEPARABLE;
            fit_opts o = {0};
            o.model = s.ndf.family;
            o.hybrid = 0;
            fit_result r;
            char ferr[FIT_ERRLEN];
            if (fit_run(&f, obs, n, &o, &r, ferr, sizeof ferr)) {
                fprintf(stderr, "bench: %s\n", ferr);
                return 1;
            }
            double a = r.params[0].value, e = a - s.ndf.width;
            char energy[32];
            snprintf(energy, sizeof energy, "%.3f/%.3f/%.3f", rt[0], rt[1], rt[2]);
            printf("  %-20s %-10s %-20s %9.4f %8.1f%% %9.1f %7.2f %8.1f\n", truth[t],
                   kind == 2 ? "multiple" : kind ? "single-cor" : "single-sep",
                   energy, a, 100.0 * e / s.ndf.width, fabs(e) / r.params[0].std, r.rms, secs);
            fit_result_free(&r);
        }
    return 0;
}
