/* ref_study.c - build/ref-study: the convergence study of the reference
 * solver. For one scene (gonio sim's options; point detector) it runs the
 * requested ladder levels on the standard plan (incidences x T,R x ts
 * -89..89 by 1 unless given) and prints, for each level, the time and grid,
 * and for each pair of consecutive levels the largest difference of every
 * curve in percent of that curve's peak (from the finer level) and where.
 * Extra options: --levels 1,2,3 --grid G --eps E --p P (the ref_opts study
 * knobs, applied to every level), --csv FILE (the finest level's values). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "commands.h"
#include "plate_ref.h"
#include "settings.h"

#define DEG (M_PI / 180.0)
#define MAXL 16

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

/* Curves: consecutive points of one (incidence, side) in the plan. */
static void compare(const scene_setup *su, const double *fine, const double *coarse, double *worst)
{
    size_t i = 0;
    *worst = 0.0;
    while (i < su->n) {
        size_t j = i;
        while (j < su->n && su->pts[j].theta_i == su->pts[i].theta_i && su->pts[j].side == su->pts[i].side)
            j++;
        double peak = 0.0, md = 0.0, at = 0.0;
        for (size_t k = i; k < j; k++)
            peak = fmax(peak, fine[k]);
        for (size_t k = i; k < j; k++) {
            double d = fabs(fine[k] - coarse[k]);
            if (d > md) {
                md = d;
                at = su->pts[k].theta_s / DEG;
            }
        }
        double pc = peak > 0 ? 100.0 * md / peak : 0.0;
        printf("    %c ti %4.1f: peak %-10.5g max diff %9.5f %% at ts %5.1f\n", su->pts[i].side == SIM_SIDE_T ? 'T' : 'R',
               su->pts[i].theta_i / DEG, peak, pc, at);
        if (pc > *worst)
            *worst = pc;
        i = j;
    }
}

int main(int argc, char **argv)
{
    char err[SIM_ERRLEN + 200];
    settings st;
    settings_init(&st);
    static const char *const extra[] = {"levels", "grid", "eps", "p", "csv", NULL};
    char *ev[5] = {NULL, NULL, NULL, NULL, NULL};
    if (cli_parse_scene_args(argc - 1, argv + 1, &st, extra, ev, err, sizeof err)) {
        fprintf(stderr, "ref-study: %s\n", err);
        settings_free(&st);
        return 2;
    }
    int di = settings_find("detector");
    if (!st.value[di])
        settings_set(&st, "detector", "0", "ref-study default");
    scene_setup su;
    if (scene_build(&st, &su, err, sizeof err)) {
        fprintf(stderr, "ref-study: %s\n", err);
        settings_free(&st);
        return 2;
    }
    settings_free(&st);
    double lv[MAXL];
    int nl = 3;
    lv[0] = 1, lv[1] = 2, lv[2] = 3;
    if (ev[0] && (nl = parse_list(ev[0], lv, MAXL, err, sizeof err)) < 1) {
        fprintf(stderr, "ref-study: --levels: %s\n", err);
        return 2;
    }
    ref_opts base = {0};
    if (ev[1])
        base.grid = atof(ev[1]);
    if (ev[2])
        base.eps = atof(ev[2]);
    if (ev[3])
        base.p = atoi(ev[3]);
    double *v[MAXL];
    char nd[64];
    sim_ndf_format(&su.scene.ndf, nd, sizeof nd);
    printf("scene: n %g, %g mm, absorption %g, rough %s, %s, shadowing %s, %zu points\n", su.scene.n,
           su.scene.thickness, su.scene.absorption, su.scene.rough == SIM_ROUGH_FRONT ? "front" : "back", nd,
           su.scene.shadowing ? "on" : "off", su.n);
    double worst = 0.0;
    for (int l = 0; l < nl; l++) {
        v[l] = malloc(sizeof(double) * (su.n ? su.n : 1));
        ref_stats rs;
        ref_opts o = base;
        o.level = (int)lv[l];
        o.stats = &rs;
        double t0 = now();
        if (!v[l] || ref_plate_run(&su.scene, su.pts, su.n, &o, v[l], err, sizeof err)) {
            fprintf(stderr, "ref-study: level %d: %s\n", o.level, v[l] ? err : "out of memory");
            return 1;
        }
        printf("level %d: %.2f s, %d x %d nodes (%zu unknowns), %ld integrals, %.3g evaluations "
               "(rows %.2g, sources %.2g, outputs %.2g), %ld capped\n",
               o.level, now() - t0, rs.n_theta, rs.n_modes + 1, rs.unknowns, rs.integrals, (double)rs.evals,
               (double)rs.evals_rows, (double)rs.evals_source, (double)(rs.evals - rs.evals_rows - rs.evals_source),
               rs.capped);
        if (l > 0) {
            printf("  level %d - level %d:\n", (int)lv[l - 1], o.level);
            compare(&su, v[l], v[l - 1], &worst);
            printf("  worst %.5f %% of peak\n", worst);
        }
        fflush(stdout);
    }
    if (ev[4]) {
        FILE *f = fopen(ev[4], "w");
        if (!f) {
            fprintf(stderr, "ref-study: cannot write %s\n", ev[4]);
            return 1;
        }
        fprintf(f, "side,theta_i,theta_s,bsdf\n");
        for (size_t i = 0; i < su.n; i++)
            fprintf(f, "%c,%.10g,%.10g,%.12g\n", su.pts[i].side == SIM_SIDE_T ? 'T' : 'R', su.pts[i].theta_i / DEG,
                    su.pts[i].theta_s / DEG, v[nl - 1][i]);
        fclose(f);
    }
    for (int l = 0; l < nl; l++)
        free(v[l]);
    scene_setup_free(&su);
    return 0;
}
