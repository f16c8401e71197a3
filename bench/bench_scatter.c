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
 * fast difference alone does; the rest is the model's. The random walk's
 * data are fitted a second time with the fast engine's multiple
 * scattering (sim/ms.h), side by side.
 *
 * Then the fast engine's multiple scattering against the walk itself (made
 * again at 5x the photons, argv[2] sets them; its values without noise):
 * the largest difference per curve in % of its peak (the rough back's
 * delta left out), beside single scattering's and the walk's own largest
 * standard error (the R curves' peaks are small: at 40000 photons their
 * noise was 1 to 2.5 % of peak, more than the model's error),
 * and what it costs: the median of 9 evaluations of a plan of these points
 * with it over the median without it, in the same run, on one thread and
 * on two (the fit's threads here). */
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
static double raw[N_PTS], raw_std[N_PTS]; /* the last data's mc values and errors, without the noise */

static size_t make_data(const sim_scene *s, long samples, unsigned long seed, fit_obs *obs, double *rt, double *secs)
{
    static sim_point pts[N_PTS];
    size_t n = 0;
    for (int i = 0; i < NI; i++)
        for (int side = 0; side < 2; side++)
            for (int a = 0; a < NA; a++)
                pts[n++] = (sim_point){(sim_side)side, 30.0 * i * DEG, (-85 + 5 * a) * DEG, 0.0};
    sim_opts o = {.engine = SIM_ENGINE_MC, .samples = samples, .seed = seed};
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
        raw[k] = r.bsdf[k];
        raw_std[k] = r.std[k];
        obs[k].p = pts[k];
        obs[k].std = hypot(0.01 * r.bsdf[k], r.std[k]) + 1e-5 * peak;
        obs[k].value = fmax(0.0, r.bsdf[k] + obs[k].std * normal(&x));
    }
    for (size_t i = 0; i < r.n_energy && i < NI; i++)
        rt[i] = r.energy[i].r + r.energy[i].t;
    sim_result_free(&r);
    return n;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* alpha fitted to obs by scene f's face model (family known, no nodes),
 * printed as a row's tail: alpha, bias, error/std, rms, the fit's wall
 * seconds and model evaluations. Exits on a fit error. */
static void fit_and_print(const sim_scene *f, double truth, const fit_obs *obs, size_t n)
{
    fit_opts o = {0};
    o.model = f->ndf.family;
    o.hybrid = 0;
    fit_result r;
    char ferr[FIT_ERRLEN];
    double t0 = bench_now();
    if (fit_run(f, obs, n, &o, &r, ferr, sizeof ferr)) {
        fprintf(stderr, "bench: %s\n", ferr);
        exit(1);
    }
    double a = r.params[0].value, e = a - truth, secs = bench_now() - t0;
    printf(" %9.4f %8.1f%% %9.1f %7.2f %5.2f %4d", a, 100.0 * e / truth, fabs(e) / r.params[0].std, r.rms, secs,
           r.evaluations);
    fit_result_free(&r);
}

/* Fast engine, multiple or single scattering, on the data's points: the
 * worst difference from the walk (the last make_data's values) per curve
 * and the walk's own largest standard error there (% of the curve's
 * peak), and the evaluation's median seconds on one thread and on two.
 * Exits on an engine error. */
static void engine_errors(const sim_scene *s, const fit_obs *obs, size_t n, double worst[NI][2], double noise[NI][2],
                          double secs[2])
{
    static sim_point pts[N_PTS];
    static double v[N_PTS];
    char err[SIM_ERRLEN];
    for (size_t k = 0; k < n; k++)
        pts[k] = obs[k].p;
    sim_fast_opts fo = {0};
    sim_plan *plan;
    if (sim_plan_new(s, pts, n, &fo, &plan, err, sizeof err)) {
        fprintf(stderr, "bench: %s\n", err);
        exit(1);
    }
    for (int th = 0; th < 2; th++) { /* one thread, two */
        double t[9];
        for (int r = 0; r < 9; r++) {
            double t0 = bench_now();
            if (sim_plan_eval_on(plan, th + 1, &s->ndf, v, NULL, err, sizeof err)) {
                fprintf(stderr, "bench: %s\n", err);
                exit(1);
            }
            t[r] = bench_now() - t0;
        }
        qsort(t, 9, sizeof t[0], cmp_double);
        secs[th] = t[4];
    }
    sim_plan_free(plan);
    for (int i = 0; i < NI; i++)
        for (int side = 0; side < 2; side++) {
            double peak = 0.0, most = 0.0, se = 0.0;
            for (size_t k = 0; k < n; k++) {
                const sim_point *p = &pts[k];
                int delta = s->rough == SIM_ROUGH_BACK && p->side == SIM_SIDE_R && fabs(p->theta_s - p->theta_i) < 1e-9;
                if ((int)p->side != side || fabs(p->theta_i - 30.0 * i * DEG) > 1e-9 || delta)
                    continue;
                peak = fmax(peak, raw[k]);
                most = fmax(most, fabs(v[k] - raw[k]));
                se = fmax(se, raw_std[k]);
            }
            worst[i][side] = peak > 0.0 ? 100.0 * most / peak : 0.0;
            noise[i][side] = peak > 0.0 ? 100.0 * se / peak : 0.0;
        }
}

int main(int argc, char **argv)
{
    long samples = argc > 1 ? atol(argv[1]) : 40000, ref = argc > 2 ? atol(argv[2]) : 5 * samples;
    static const char *truth[] = {"beckmann:alpha=0.3", "beckmann:alpha=0.6", "ggx:alpha=0.3", "ggx:alpha=0.6"};
    enum { NT = sizeof truth / sizeof *truth };
    static fit_obs obs[N_PTS];
    static fit_obs ref_obs[N_PTS];
    double worst[NT][2][NI][2], noise[NT][NI][2], cost[NT][2][2];
    printf("\nmultiple scattering: mc data (%ld photons per incidence; every order by the random walk, single scattering\n"
           "with its correlated shadowing, or with the fit's separable one as the control) fitted by today's fit (fast\n"
           "engine, single scattering, separable shadowing, family known, no nodes); the walk's data also by the fast\n"
           "engine's multiple scattering (correlated shadowing)\n",
           samples);
    printf("  %-20s %-10s %-20s %8s | %9s %9s %9s %7s %5s %4s | %9s %9s %9s %7s %5s %4s\n", "truth", "data",
           "R + T at 0/30/60", "mc s", "alpha", "bias", "error/std", "rms", "fit s", "eval", "multiple", "bias",
           "error/std", "rms", "fit s", "eval");
    for (size_t t = 0; t < NT; t++)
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
            size_t n = make_data(&s, samples, 7, obs, rt, &secs);
            char energy[32];
            snprintf(energy, sizeof energy, "%.3f/%.3f/%.3f", rt[0], rt[1], rt[2]);
            printf("  %-20s %-10s %-20s %8.1f |", truth[t], kind == 2 ? "multiple" : kind ? "single-cor" : "single-sep",
                   energy, secs);
            sim_scene f = s;
            f.scattering = SIM_SCATTER_SINGLE;
            f.shadowing = SIM_SHADOW_SEPARABLE;
            fit_and_print(&f, s.ndf.width, obs, n);
            if (multiple) {
                printf(" |");
                fit_and_print(&s, s.ndf.width, obs, n);
                double ref_rt[NI], ref_secs;
                make_data(&s, ref, 11, ref_obs, ref_rt, &ref_secs); /* the walk itself, more photons, its own seed */
                for (int m = 0; m < 2; m++) { /* against it: multiple, then single (correlated) */
                    f = s;
                    f.scattering = m ? SIM_SCATTER_SINGLE : SIM_SCATTER_MULTIPLE;
                    engine_errors(&f, ref_obs, n, worst[t][m], noise[t], cost[t][m]);
                }
            }
            printf("\n");
            fflush(stdout);
        }
    printf("\nthe fast engine against the random walk (%ld photons per incidence, without noise): the largest difference\n"
           "per curve, %% of its peak, with multiple scattering / with single scattering (in brackets: the walk's own\n"
           "largest standard error there, %% of peak); the evaluation with multiple scattering over without (medians\n"
           "of 9, %zu points; one thread, then two: the fit's)\n", ref, (size_t)N_PTS);
    printf("  %-20s %-22s %-22s %-22s %-22s %-22s %-22s %s\n", "truth", "T 0", "T 30", "T 60", "R 0", "R 30", "R 60",
           "cost");
    for (size_t t = 0; t < NT; t++) {
        printf("  %-20s", truth[t]);
        for (int side = 0; side < 2; side++)
            for (int i = 0; i < NI; i++) {
                char cell[48];
                snprintf(cell, sizeof cell, "%.2f / %.2f (%.2f)", worst[t][0][i][side], worst[t][1][i][side],
                         noise[t][i][side]);
                printf(" %-22s", cell);
            }
        printf(" %.2fx (%.1f / %.1f ms), %.2fx on 2 threads\n", cost[t][0][0] / cost[t][1][0], 1e3 * cost[t][0][0],
               1e3 * cost[t][1][0], cost[t][0][1] / cost[t][1][1]);
    }
    return 0;
}
