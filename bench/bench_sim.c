/* bench_sim.c - `make bench` for the simulator: speed against error.
 *
 * For each scene of issue 12's list (the standard scene, its near-specular
 * variant, and rough-back and rough-front plates of Beckmann and GGX
 * densities at alpha 0.1 and 0.3 with a point detector) on the standard
 * plan (6 incidences x T and R x 179 angles, -89 to 89 deg):
 *
 * - a resolution ladder x1 to x4 (every count of the defaults scaled,
 *   sim_fast_opts.scale), each step compared with the next; the finest is
 *   the reference and its own error is estimated by its difference from
 *   the step below (on a converging ladder the last step bounds what is
 *   left);
 * - a table of settings (coarser and finer than the default) against that
 *   reference: the median time of repeated runs of sim_run (plan and
 *   evaluation) and of the evaluation alone on a kept plan (what a fit pays
 *   per call; one thread, and two as a one-parameter fit here evaluates),
 *   the one-thread time as a ratio to the default's in the same run, the
 *   max and rms error in percent of each curve's peak and the worst point;
 * - on point-detector scenes, the default and the ladder's top against the
 *   independent reference solver (tests/ref, level 3: a different method,
 *   adaptive cubature on its own grid), which shows that the ladder
 *   converges to the right answer and not only to its own;
 * - last, the default engine against the Monte Carlo engine at many photons
 *   on R curves near the escape cone, where the old engine erred most.
 *
 * Points within the detector and beam radius of a rough back's delta are
 * left out of every comparison (there the analytic delta, identical in all
 * settings, dominates). Speeds are medians on a shared machine: read the
 * ratios, not the milliseconds. `bench_sim --quick` does two scenes. */
#define _XOPEN_SOURCE 700
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "benchutil.h"
#include "plate_ref.h"
#include "sim.h"

#define DEG (M_PI / 180.0)
#define NI 6
#define NA 179
#define NP (NI * 2 * NA)
#define REPS 5

static sim_point pts[NP];

static void build_points(void)
{
    size_t k = 0;
    for (int i = 0; i < NI; i++)
        for (int s = 0; s < 2; s++)
            for (int a = 0; a < NA; a++)
                pts[k++] = (sim_point){(sim_side)s, 15.0 * i * DEG, (-89 + a) * DEG, 0.0};
}

static void die(const char *err)
{
    fprintf(stderr, "bench: %s\n", err);
    exit(1);
}

/* One sim_run into out (may be NULL); its wall time. */
static double run(const sim_scene *s, const sim_opts *o, double *out)
{
    char err[SIM_ERRLEN];
    sim_result r;
    double t0 = bench_now();
    if (sim_run(s, o, pts, NP, &r, err, sizeof err))
        die(err);
    double t = bench_now() - t0;
    if (out)
        memcpy(out, r.bsdf, sizeof(double) * NP);
    sim_result_free(&r);
    return t;
}

static double median(double *t, int n)
{
    qsort(t, (size_t)n, sizeof t[0], bench_cmp);
    return t[n / 2];
}

static double median_run(const sim_scene *s, const sim_opts *o, double *out)
{
    double t[REPS];
    for (int r = 0; r < REPS; r++)
        t[r] = run(s, o, r == REPS - 1 ? out : NULL);
    return median(t, REPS);
}

/* The median time of REPS evaluations of plan p on this many threads. */
static double median_eval_on(const sim_plan *p, const sim_scene *s, int threads)
{
    char err[SIM_ERRLEN];
    static double v[NP];
    double t[REPS];
    for (int r = 0; r < REPS; r++) {
        double t0 = bench_now();
        if (sim_plan_eval_on(p, threads, &s->ndf, v, NULL, err, sizeof err))
            die(err);
        t[r] = bench_now() - t0;
    }
    return median(t, REPS);
}

/* The evaluation alone on a kept plan, on one thread; *two gets its time
 * on two (sim_plan_eval_on, what a one-parameter fit uses here). */
static double median_eval(const sim_scene *s, const sim_fast_opts *f, double *two)
{
    char err[SIM_ERRLEN];
    sim_plan *p;
    if (sim_plan_new(s, pts, NP, f, &p, err, sizeof err))
        die(err);
    *two = median_eval_on(p, s, 2);
    double one = median_eval_on(p, s, 1);
    sim_plan_free(p);
    return one;
}

typedef struct {
    double max, rms;
    int worst;
} errs;

static int near_delta(const sim_scene *s, const sim_point *p)
{
    return s->rough == SIM_ROUGH_BACK && p->side == SIM_SIDE_R && s->detector > 0 &&
           fabs(p->theta_s - p->theta_i) <= s->detector + s->divergence + 1e-9;
}

/* v against ref, in units of each curve's peak. */
static errs compare(const sim_scene *s, const double *ref, const double *v)
{
    errs e = {0, 0, 0};
    double sum = 0.0;
    int cnt = 0;
    for (int c = 0; c < NI * 2; c++) {
        const sim_point *p = &pts[c * NA];
        double peak = 0.0;
        for (int a = 0; a < NA; a++)
            if (!near_delta(s, &p[a]))
                peak = fmax(peak, ref[c * NA + a]);
        for (int a = 0; a < NA; a++) {
            if (near_delta(s, &p[a]) || !(peak > 0))
                continue;
            double d = fabs(v[c * NA + a] - ref[c * NA + a]) / peak;
            if (d > e.max) {
                e.max = d;
                e.worst = c * NA + a;
            }
            sum += d * d;
            cnt++;
        }
    }
    e.rms = cnt ? sqrt(sum / cnt) : 0.0;
    return e;
}

static const char *where(int w)
{
    static char buf[32];
    snprintf(buf, sizeof buf, "%c %2.0f/%3.0f", pts[w].side == SIM_SIDE_T ? 'T' : 'R', pts[w].theta_i / DEG,
             pts[w].theta_s / DEG);
    return buf;
}

static void scene_bench(const char *title, const sim_scene *s, int rungs)
{
    static double lad[4][NP], v[NP];
    double tl[4];
    sim_fast_opts d = sim_fast_resolve(s, &(sim_fast_opts){0});
    printf("\n%s\n  default: n_mu %d n_phi %d n_out %d n_tilt %d n_psi %d det %d beam %d\n", title, d.n_mu, d.n_phi,
           d.n_out, d.n_tilt, d.n_psi, d.det_rule, d.beam_rule);
    for (int k = 0; k < rungs; k++) {
        sim_opts o = {0};
        o.fast.scale = k + 1;
        tl[k] = run(s, &o, lad[k]);
    }
    printf("  ladder (each step against the next):\n");
    for (int k = 0; k + 1 < rungs; k++) {
        errs e = compare(s, lad[k + 1], lad[k]);
        printf("    x%d vs x%d: max %.3f %%, rms %.4f %% (worst %s); x%d took %.2f s\n", k + 1, k + 2, 100 * e.max,
               100 * e.rms, where(e.worst), k + 1, tl[k]);
    }
    const double *ref = lad[rungs - 1];
    errs er = compare(s, ref, lad[rungs - 2]);
    printf("    reference x%d (%.1f s), its error estimated by x%d against x%d: max %.3f %% of peak\n", rungs,
           tl[rungs - 1], rungs, rungs - 1, 100 * er.max);
    if (s->detector == 0.0 && s->divergence == 0.0) {
        static double rv[NP];
        ref_opts ro = {0};
        ro.level = 3;
        char err[SIM_ERRLEN];
        double t0 = bench_now();
        if (ref_plate_run(s, pts, NP, &ro, rv, err, sizeof err))
            die(err);
        double tr = bench_now() - t0;
        errs e1 = compare(s, rv, lad[0]), e4 = compare(s, rv, ref);
        printf("    against the independent reference (tests/ref, level 3, %.0f s): default max %.3f %% rms %.4f %% "
               "(worst %s), x%d max %.3f %%\n", tr, 100 * e1.max, 100 * e1.rms, where(e1.worst), rungs,
               100 * e4.max);
    }
    printf("  %-18s %10s %11s %7s %12s %9s %10s   %s\n", "setting", "sim_run", "eval alone", "ratio",
           "on 2 threads", "max err", "rms err", "worst point");
    static const double sc[] = {0.5, 0.75, 1.0, 1.5, 2.0};
    double t_default = 0.0;
    for (size_t k = 0; k < sizeof sc / sizeof sc[0]; k++) { /* the default first: the ratios' base */
        size_t i = k == 0 ? 2 : k <= 2 ? k - 1 : k;
        sim_opts o = {0};
        o.fast.scale = sc[i];
        double t2, t = median_run(s, &o, v), te = median_eval(s, &o.fast, &t2);
        if (i == 2)
            t_default = te;
        errs e = compare(s, ref, v);
        char name[32];
        snprintf(name, sizeof name, "fast x%.2g%s", sc[i], sc[i] == 1.0 ? " (default)" : "");
        printf("  %-18s %7.1f ms %8.2f ms %7.2f %9.2f ms %7.3f %% %8.4f %%   %s\n", name, 1e3 * t, 1e3 * te,
               te / t_default, 1e3 * t2, 100 * e.max, 100 * e.rms, where(e.worst));
    }
    sim_opts o = {0};
    o.fast.orders = 1;
    double t = median_run(s, &o, v);
    errs e = compare(s, ref, v);
    printf("  %-18s %7.1f ms %11s %7s %12s %7.3f %% %8.4f %%   %s\n", "first order only", 1e3 * t, "", "", "",
           100 * e.max, 100 * e.rms, where(e.worst));
}

/* The default engine against mc at many photons on R near the escape
 * cone: the difference in percent of the curve's peak and in mc std. */
static void mc_check(const char *title, const sim_scene *s, long photons)
{
    enum { NQ = 12 };
    sim_point q[NQ];
    int n = 0;
    static const double ti[] = {60, 75};
    for (int i = 0; i < 2; i++)
        for (double ts = 60; ts <= 85.1; ts += 5)
            q[n++] = (sim_point){SIM_SIDE_R, ti[i] * DEG, ts * DEG, 0.0};
    /* each curve's peak from the default engine over the whole curve */
    static double full[NP];
    sim_opts fo = {0}, mo = {0};
    run(s, &fo, full);
    double peak[2] = {0, 0};
    for (int c = 0; c < NI * 2; c++)
        for (int i = 0; i < 2; i++)
            if (pts[c * NA].side == SIM_SIDE_R && fabs(pts[c * NA].theta_i - ti[i] * DEG) < 1e-9)
                for (int a = 0; a < NA; a++)
                    peak[i] = fmax(peak[i], full[c * NA + a]);
    char err[SIM_ERRLEN];
    mo.engine = SIM_ENGINE_MC;
    mo.samples = photons;
    mo.seed = 17;
    sim_result m, f;
    double t0 = bench_now();
    if (sim_run(s, &mo, q, NQ, &m, err, sizeof err) || sim_run(s, &fo, q, NQ, &f, err, sizeof err))
        die(err);
    printf("\n%s: fast default against mc (%ld photons per incidence, %.0f s), R near the escape cone\n", title,
           photons, bench_now() - t0);
    double worst_sd = 0.0, worst_pk = 0.0;
    for (int k = 0; k < n; k++) {
        double d = f.bsdf[k] - m.bsdf[k], pk = peak[k / (n / 2)];
        worst_sd = fmax(worst_sd, fabs(d) / m.std[k]);
        worst_pk = fmax(worst_pk, fabs(d) / pk);
        printf("  R %2.0f/%2.0f  fast %.5f  mc %.5f +- %.5f  (%+.3f %% of peak, %+.1f std)\n", q[k].theta_i / DEG,
               q[k].theta_s / DEG, f.bsdf[k], m.bsdf[k], m.std[k], 100 * d / pk, d / m.std[k]);
    }
    printf("  worst: %.3f %% of peak, %.1f std\n", 100 * worst_pk, worst_sd);
    sim_result_free(&m);
    sim_result_free(&f);
}

int main(int argc, char **argv)
{
    setvbuf(stdout, NULL, _IOLBF, 0);
    build_points();
    int quick = argc > 1 && !strcmp(argv[1], "--quick");
    printf("gonio sim bench: %d incidences x T,R x %d angles = %d points per evaluation\n", NI, NA, NP);
    sim_scene s;
    sim_scene_default(&s);
    s.divergence = 0.1 * DEG;
    scene_bench("standard scene (n 1.5, 2 mm, back rough, gauss sigma 10, shadowing, det 0.5, div 0.1)", &s, 4);
    sim_scene t = s;
    t.ndf.width = 1.0 * DEG;
    scene_bench("near-specular variant (gauss sigma 1)", &t, quick ? 2 : 4);
    static const char *const ndf[] = {"beckmann:alpha=0.1", "beckmann:alpha=0.3", "ggx:alpha=0.1", "ggx:alpha=0.3"};
    for (int face = 0; face < 2 && !quick; face++)
        for (size_t k = 0; k < sizeof ndf / sizeof ndf[0]; k++) {
            sim_scene u;
            sim_scene_default(&u);
            u.detector = 0;
            u.divergence = 0;
            u.rough = face ? SIM_ROUGH_FRONT : SIM_ROUGH_BACK;
            char err[SIM_ERRLEN], title[128];
            if (sim_ndf_parse(ndf[k], &u.ndf, err, sizeof err))
                die(err);
            snprintf(title, sizeof title, "rough %s, %s, point detector", face ? "front" : "back", ndf[k]);
            scene_bench(title, &u, 4);
        }
    sim_scene b;
    sim_scene_default(&b);
    b.detector = 0;
    b.divergence = 0;
    char err[SIM_ERRLEN];
    if (sim_ndf_parse("beckmann:alpha=0.1", &b.ndf, err, sizeof err))
        die(err);
    mc_check("rough back, beckmann 0.1, point detector", &b, quick ? 200000 : 4000000);
    return 0;
}
