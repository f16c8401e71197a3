/* cmd_sim.c - `gonio sim`: predict the plate's BSDF for a scene and print
 * it as CSV (side,theta_i,theta_s,bsdf[,std]). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "commands.h"
#include "settings.h"

#define DEG (M_PI / 180.0)

static const char usage[] =
    "usage: gonio sim [--scene FILE.ini] [--n 1.5] [--thickness 2] [--absorption 0] [--rough back|front]\n"
    "                 [--ndf SPEC] [--shadowing separable|correlated|off] [--scattering single|multiple] [--incidence 0,15,30,45,60,75]\n"
    "                 [--angles -89:89:1]\n"
    "                 [--sides T,R] [--detector 0.5] [--divergence 0] [--engine fast|mc] [--samples N] [--seed S]\n";

int cli_parse_scene_args(int argc, char **argv, settings *st, const char *const *extra, char **extra_val,
                         char *err, size_t errlen)
{
    const char *scene = NULL;
    for (int i = 0; i < argc; i++) {
        const char *a = argv[i];
        if (strncmp(a, "--", 2) != 0) {
            snprintf(err, errlen, "unexpected argument '%s'", a);
            return -1;
        }
        char key[64];
        const char *val, *eq = strchr(a, '=');
        if (eq) {
            snprintf(key, sizeof key, "%.*s", (int)(eq - a - 2), a + 2);
            val = eq + 1;
        } else {
            snprintf(key, sizeof key, "%s", a + 2);
            if (i + 1 >= argc) {
                snprintf(err, errlen, "option --%s needs a value", key);
                return -1;
            }
            val = argv[++i];
        }
        if (!strcmp(key, "scene")) {
            scene = val;
            continue;
        }
        int handled = 0;
        for (int k = 0; extra && extra[k]; k++)
            if (!strcmp(key, extra[k])) {
                extra_val[k] = (char *)val;
                handled = 1;
            }
        if (handled)
            continue;
        char origin[80];
        snprintf(origin, sizeof origin, "--%s", key);
        int rc = settings_set(st, key, val, origin);
        if (rc == -1) {
            snprintf(err, errlen, "unknown option --%s", key);
            return -1;
        }
        if (rc == -2) {
            snprintf(err, errlen, "out of memory");
            return -1;
        }
    }
    if (scene) {
        /* the file first, then the options again so that they override it */
        settings file;
        settings_init(&file);
        if (settings_load(&file, scene, err, errlen)) {
            settings_free(&file);
            return -1;
        }
        for (int i = 0; i < SET_MAX; i++)
            if (!st->value[i] && file.value[i]) {
                st->value[i] = file.value[i];
                memcpy(st->origin[i], file.origin[i], sizeof st->origin[i]);
                file.value[i] = NULL;
            }
        settings_free(&file);
    }
    return 0;
}

int cmd_sim(int argc, char **argv)
{
    char err[CLI_ERRLEN];
    settings st;
    scene_setup su;
    settings_init(&st);
    if (argc > 0 && (!strcmp(argv[0], "--help") || !strcmp(argv[0], "-h"))) {
        fputs(usage, stdout);
        return 0;
    }
    int bad = cli_parse_scene_args(argc, argv, &st, NULL, NULL, err, sizeof err) || scene_build(&st, &su, err, sizeof err);
    if (!bad && su.scattering_auto) {
        snprintf(err, sizeof err, "scattering = auto is gonio fit's choice between the two; gonio sim takes single or "
                                  "multiple");
        scene_setup_free(&su);
        bad = 1;
    }
    if (bad) {
        fprintf(stderr, "gonio sim: %s\n", err);
        settings_free(&st);
        return 2;
    }
    settings_free(&st);
    sim_result r;
    if (sim_run(&su.scene, &su.opts, su.pts, su.n, &r, err, sizeof err)) {
        fprintf(stderr, "gonio sim: %s\n", err);
        scene_setup_free(&su);
        return 1;
    }
    int mc = r.std != NULL;
    printf("side,theta_i,theta_s,bsdf%s\n", mc ? ",std" : "");
    for (size_t i = 0; i < su.n; i++) {
        const sim_point *p = &su.pts[i];
        printf("%c,%.10g,%.10g,%.9g", p->side == SIM_SIDE_T ? 'T' : 'R', p->theta_i / DEG, p->theta_s / DEG,
               r.bsdf[i]);
        if (mc)
            printf(",%.6g", r.std[i]);
        putchar('\n');
    }
    sim_result_free(&r);
    scene_setup_free(&su);
    return fflush(stdout) == 0 ? 0 : 1;
}
