/* plate_ref_main.c - build/plate-ref: the reference solver (plate_ref.h) as
 * a program, so a bench can call it like `gonio sim`. It takes gonio sim's
 * scene options (the same parser: --scene FILE, --n, --thickness,
 * --absorption, --rough, --ndf, --shadowing, --incidence, --angles, --sides,
 * --detector, --divergence, and --engine/--samples/--seed, accepted and
 * ignored so that one argument list serves both) plus --level L (default 2)
 * and --stats on|off (grid size, integrals and time on stderr). The
 * detector defaults to 0 here (a point): the reference models no aperture
 * and no divergence, and refuses either, and shadowing off. Output: CSV side,theta_i,theta_s,bsdf
 * (the diffuse BSDF, 1/sr; the rough-back plate's first-surface delta is not
 * in it), in gonio sim's order. Exit 0, 1 (runtime failure) or 2 (bad input). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "commands.h"
#include "plate_ref.h"
#include "settings.h"

#define DEG (M_PI / 180.0)

static const char usage[] =
    "usage: plate-ref [--scene FILE.ini] [--n 1.5] [--thickness 2] [--absorption 0] [--rough back|front]\n"
    "                 [--ndf SPEC] [--shadowing on|off] [--incidence 0,15,30,45,60,75] [--angles -89:89:1]\n"
    "                 [--sides T,R] [--level 2] [--stats off]\n";

static int parse_level(const char *s, int *level)
{
    char *end;
    long v = strtol(s, &end, 10);
    if (*s == '\0' || *end != '\0' || v < 1 || v > REF_LEVEL_MAX)
        return -1;
    *level = (int)v;
    return 0;
}

int main(int argc, char **argv)
{
    char err[SIM_ERRLEN + 200];
    if (argc > 1 && (!strcmp(argv[1], "--help") || !strcmp(argv[1], "-h"))) {
        fputs(usage, stdout);
        return 0;
    }
    settings st;
    settings_init(&st);
    static const char *const extra[] = {"level", "stats", NULL};
    char *extra_val[2] = {NULL, NULL};
    int level = 2, stats = 0;
    if (cli_parse_scene_args(argc - 1, argv + 1, &st, extra, extra_val, err, sizeof err))
        goto bad;
    if (extra_val[0] && parse_level(extra_val[0], &level)) {
        snprintf(err, sizeof err, "--level: '%s' must be a whole number in 1..%d", extra_val[0], REF_LEVEL_MAX);
        goto bad;
    }
    if (extra_val[1]) {
        if (!strcmp(extra_val[1], "on"))
            stats = 1;
        else if (strcmp(extra_val[1], "off")) {
            snprintf(err, sizeof err, "--stats: must be on or off");
            goto bad;
        }
    }
    int di = settings_find("detector");
    if (!st.value[di] && settings_set(&st, "detector", "0", "plate-ref default")) {
        snprintf(err, sizeof err, "out of memory");
        goto bad;
    }
    scene_setup su;
    if (scene_build(&st, &su, err, sizeof err))
        goto bad;
    settings_free(&st);
    if (su.scene.detector != 0.0 || su.scene.divergence != 0.0 || !su.scene.shadowing) {
        fprintf(stderr, "plate-ref: %s\n",
                su.scene.shadowing ? "the reference models a point detector and a collimated beam: "
                                     "--detector and --divergence must be 0"
                                   : "the reference needs --shadowing on (without masking the glass radiance "
                                     "diverges at grazing)");
        scene_setup_free(&su);
        return 2;
    }
    double *v = malloc(sizeof(double) * (su.n ? su.n : 1));
    if (!v) {
        fprintf(stderr, "plate-ref: out of memory\n");
        scene_setup_free(&su);
        return 1;
    }
    ref_stats rs;
    ref_opts ro = {.level = level, .stats = &rs};
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    if (ref_plate_run(&su.scene, su.pts, su.n, &ro, v, err, sizeof err)) {
        fprintf(stderr, "plate-ref: %s\n", err);
        free(v);
        scene_setup_free(&su);
        return 1;
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("side,theta_i,theta_s,bsdf\n");
    for (size_t i = 0; i < su.n; i++) {
        const sim_point *p = &su.pts[i];
        printf("%c,%.10g,%.10g,%.12g\n", p->side == SIM_SIDE_T ? 'T' : 'R', p->theta_i / DEG, p->theta_s / DEG,
               v[i]);
    }
    if (stats)
        fprintf(stderr, "plate-ref: level %d, %d x %d glass nodes (%zu unknowns), %ld integrals, %ld evaluations, "
                        "%ld capped, %.3f s\n",
                level, rs.n_theta, rs.n_modes + 1, rs.unknowns, rs.integrals, rs.evals, rs.capped,
                (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec));
    free(v);
    scene_setup_free(&su);
    return fflush(stdout) == 0 ? 0 : 1;
bad:
    fprintf(stderr, "plate-ref: %s\n", err);
    settings_free(&st);
    return 2;
}
