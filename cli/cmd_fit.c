/* cmd_fit.c - `gonio fit`: fit the rough face's normal density to measured
 * plate data, print a summary, and write the result, the curves and the
 * face's BSDF files where asked. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "commands.h"
#include "export.h"
#include "family.h"
#include "measure_csv.h"
#include "settings.h"

#define DEG (M_PI / 180.0)

/* %s: the family table's names (sim/family.h), joined by | */
static const char usage[] =
    "usage: gonio fit --data MEAS.csv [--scene FILE.ini] [--n ..] [--thickness ..] [--absorption ..]\n"
    "                 [--rough back|front] [--shadowing separable|correlated|off] [--scattering single|multiple|auto]\n"
    "                 [--detector ..] [--divergence ..]\n"
    "                 [--model auto|%s] [--hybrid auto|off|K] [--residual linear|log]\n"
    "                 [--sides T|R|T,R] [--theta0 off|on] [--scale none|global|incidence]\n"
    "                 [--json OUT.json] [--curves OUT.csv] [--ssdd OUT.ssdd] [--zemax OUT_PREFIX]\n";

enum { X_DATA, X_MODEL, X_HYBRID, X_RESIDUAL, X_SIDES, X_THETA0, X_SCALE, X_JSON, X_CURVES, X_SSDD, X_ZEMAX, N_X };
static const char *const extra_keys[N_X + 1] = {"data", "model", "hybrid", "residual", "sides", "theta0", "scale",
                                                "json", "curves", "ssdd", "zemax", NULL};
/* scene settings that mean nothing to a fit */
static const char *const not_for_fit[] = {"ndf", "incidence", "angles", "engine", "samples", "seed", NULL};

static int pick(const char *v, const char *const *names, int *out)
{
    for (int k = 0; names[k]; k++)
        if (!strcmp(v, names[k])) {
            *out = k;
            return 0;
        }
    return -1;
}

/* The fit options from the extra values. 0 or -1 with a message. */
static int fit_options(char **xv, fit_opts *o, char *err, size_t errlen)
{
    static const char *resid[] = {"linear", "log", NULL}, *onoff[] = {"off", "on", NULL};
    static const char *scales[] = {"none", "global", "incidence", NULL};
    static const char *sides[] = {"T", "R", "T,R", "R,T", NULL};
    memset(o, 0, sizeof *o);
    int k, s;
    const sim_family *fam = xv[X_MODEL] ? sim_family_find(xv[X_MODEL]) : NULL;
    if (xv[X_MODEL] && !fam && strcmp(xv[X_MODEL], "auto")) {
        char families[128];
        snprintf(err, errlen, "--model '%s': use auto or a family (%s)", xv[X_MODEL],
                 sim_family_list(families, sizeof families, ", "));
        return -1;
    }
    o->model = fam ? (int)fam->id : FIT_MODEL_AUTO;
    o->hybrid = FIT_HYBRID_AUTO;
    o->check_engine = 1; /* the summary says how far off the engine is here */
    if (xv[X_HYBRID] && strcmp(xv[X_HYBRID], "auto")) {
        char *end;
        long K = strtol(xv[X_HYBRID], &end, 10);
        if (!strcmp(xv[X_HYBRID], "off"))
            o->hybrid = 0;
        else if (*end || end == xv[X_HYBRID] || K < 1 || K > SIM_HYBRID_MAX - 1) {
            snprintf(err, errlen, "--hybrid '%s': use auto, off or a node count 1..%d", xv[X_HYBRID],
                     SIM_HYBRID_MAX - 1);
            return -1;
        } else
            o->hybrid = (int)K;
    }
    if (xv[X_RESIDUAL] && pick(xv[X_RESIDUAL], resid, &k)) {
        snprintf(err, errlen, "--residual '%s': use linear or log", xv[X_RESIDUAL]);
        return -1;
    }
    o->residual = xv[X_RESIDUAL] ? (fit_residual)k : FIT_RESID_LINEAR;
    if (xv[X_THETA0] && pick(xv[X_THETA0], onoff, &o->theta0)) {
        snprintf(err, errlen, "--theta0 '%s': use on or off", xv[X_THETA0]);
        return -1;
    }
    if (xv[X_SCALE] && pick(xv[X_SCALE], scales, &k)) {
        snprintf(err, errlen, "--scale '%s': use none, global or incidence", xv[X_SCALE]);
        return -1;
    }
    o->scale = xv[X_SCALE] ? (fit_scale)k : FIT_SCALE_NONE;
    if (xv[X_SIDES] && pick(xv[X_SIDES], sides, &s)) {
        snprintf(err, errlen, "--sides '%s': use T, R or T,R", xv[X_SIDES]);
        return -1;
    }
    if (!xv[X_DATA]) {
        snprintf(err, errlen, "--data MEAS.csv is required");
        return -1;
    }
    return 0;
}

static int write_file(const char *path, const fit_buf *b, char *err, size_t errlen)
{
    if (b->oom) {
        snprintf(err, errlen, "out of memory writing %s", path);
        return -1;
    }
    FILE *fp = fopen(path, "w");
    if (!fp || fwrite(b->data ? b->data : "", 1, b->len, fp) != b->len || fclose(fp)) {
        snprintf(err, errlen, "cannot write %s: %s", path, strerror(errno));
        return -1;
    }
    return 0;
}

static void print_summary(const fit_result *r)
{
    char spec[512];
    sim_ndf_format(&r->ndf, spec, sizeof spec);
    printf("status      %s: %s\n", fit_status_name(r->status), r->message);
    if (r->status != FIT_FAILED) {
        printf("model       %s%s: %s\nndf         %s\n", r->model, r->hybrid_nodes ? " with a hybrid table" : "",
               r->model_reason, spec);
        for (int j = 0; j < r->n_params; j++)
            printf("  %-10s %.6g +- %.2g%s\n", r->params[j].name, r->params[j].value, r->params[j].std,
                   strcmp(r->params[j].name, "sigma") && strcmp(r->params[j].name, "gamma") &&
                           strcmp(r->params[j].name, "theta0")
                       ? ""
                       : " deg");
        printf("rms         %.4g  (normalised: by std where given, else in %% of each curve's peak)\n", r->rms);
        for (int c = 0; c < r->n_curves; c++)
            printf("  %c %5.1f deg %.4g (%d points)\n", r->curves[c].side == SIM_SIDE_T ? 'T' : 'R',
                   r->curves[c].theta_i / DEG, r->curves[c].rms, r->curves[c].n);
        printf("face        scattering %s, shadowing %s", sim_scattering_name(r->scattering),
               sim_shadowing_name(r->shadowing));
        if (r->scatter_tried)
            printf(" (auto, by BIC: single chi2 %.6g BIC %.6g, multiple chi2 %.6g BIC %.6g)", r->scatter_chi2[0],
                   r->scatter_bic[0], r->scatter_chi2[1], r->scatter_bic[1]);
        printf("\n");
        printf("hybrid      %d nodes: %s\n", r->hybrid_nodes, r->hybrid_reason);
        printf("engine      n_mu %d n_phi %d n_out %d n_tilt %d n_psi %d; ", r->engine.n_mu, r->engine.n_phi,
               r->engine.n_out, r->engine.n_tilt, r->engine.n_psi);
        if (isfinite(r->engine_error))
            printf("against twice that: %.3f %% of a curve's peak at most (%.1f s)\n", 100.0 * r->engine_error,
                   1e-3 * r->check_ms);
        else
            printf("its error was not estimated\n");
        if (isfinite(r->engine_shift))
            printf("            that error moves %s by %.2g std at most\n", r->shift_param, r->engine_shift);
        if (r->engine_reason[0])
            printf("            resolution: %s\n", r->engine_reason);
    }
    printf("work        %d iterations, %d evaluations, %.0f ms\n", r->iterations, r->evaluations, r->time_ms);
}

/* name + suffix, with a trailing ".ssdd" of name dropped first. */
static void derived(char *out, size_t len, const char *name, const char *drop, const char *suffix)
{
    size_t n = strlen(name), d = strlen(drop);
    if (n > d && !strcmp(name + n - d, drop))
        n -= d;
    snprintf(out, len, "%.*s%s", (int)n, name, suffix);
}

static int write_exports(const sim_scene *s, const fit_result *r, char **xv, char *err, size_t errlen)
{
    char date[16], path[1100], spec[512];
    time_t now = time(NULL);
    struct tm tmv;
    strftime(date, sizeof date, "%Y-%m-%d", gmtime_r(&now, &tmv));
    fit_face face;
    if (fit_face_of(&face, r, s->n, err, errlen))
        return -1;
    sim_ndf_format(&r->ndf, spec, sizeof spec);
    static const char *side[] = {"air", "glass"}, *type[] = {"brdf", "btdf"};
    int rc = 0;
    for (int from = 0; from < 2 && rc == 0; from++) {
        if (xv[X_SSDD]) {
            fit_buf b = {0};
            char suffix[32];
            snprintf(suffix, sizeof suffix, "-%s.ssdd", side[from]);
            derived(path, sizeof path, xv[X_SSDD], ".ssdd", suffix);
            fit_export_ssdd(&face, (fit_from)from, spec, date, &b);
            rc = write_file(path, &b, err, errlen);
            fit_buf_free(&b);
        }
        for (int t = 0; t < 2 && xv[X_ZEMAX] && rc == 0; t++) {
            fit_buf b = {0};
            snprintf(path, sizeof path, "%s-%s-%s.bsdf", xv[X_ZEMAX], side[from], type[t]);
            fit_export_zemax(&face, (fit_from)from, (fit_scatter)t, date, &b);
            rc = write_file(path, &b, err, errlen);
            fit_buf_free(&b);
        }
    }
    fit_face_free(&face);
    return rc;
}

static int write_outputs(const sim_scene *s, const fit_obs *obs, size_t n, const fit_result *r, char **xv,
                         char *err, size_t errlen)
{
    if (xv[X_JSON]) {
        char *js = fit_result_json(r);
        fit_buf b = {js, js ? strlen(js) : 0, 0, !js};
        int rc = write_file(xv[X_JSON], &b, err, errlen);
        free(js);
        if (rc)
            return -1;
    }
    if (r->status == FIT_FAILED)
        return 0;
    if (xv[X_CURVES]) {
        fit_buf b = {0};
        fit_export_curves(obs, n, r, &b);
        int rc = write_file(xv[X_CURVES], &b, err, errlen);
        fit_buf_free(&b);
        if (rc)
            return -1;
    }
    return write_exports(s, r, xv, err, errlen);
}

int cmd_fit(int argc, char **argv)
{
    char err[CLI_ERRLEN];
    if (argc > 0 && (!strcmp(argv[0], "--help") || !strcmp(argv[0], "-h"))) {
        char families[128];
        printf(usage, sim_family_list(families, sizeof families, "|"));
        return 0;
    }
    settings st;
    settings_init(&st);
    char *xv[N_X] = {0};
    fit_opts o;
    scene_setup su;
    int bad = cli_parse_scene_args(argc, argv, &st, extra_keys, xv, err, sizeof err);
    for (int k = 0; !bad && not_for_fit[k]; k++) {
        int i = settings_find(not_for_fit[k]);
        if (st.value[i] && !strncmp(st.origin[i], "--", 2)) {
            snprintf(err, sizeof err, "option --%s is not used by gonio fit", not_for_fit[k]);
            bad = 1;
        }
    }
    bad = bad || fit_options(xv, &o, err, sizeof err) || scene_build(&st, &su, err, sizeof err);
    o.scattering = !bad && su.scattering_auto ? FIT_SCATTER_AUTO : FIT_SCATTER_SCENE;
    settings_free(&st);
    if (bad) {
        fprintf(stderr, "gonio fit: %s\n", err);
        return 2;
    }
    fit_obs *obs;
    size_t n;
    if (measure_csv_read(xv[X_DATA], xv[X_SIDES] ? xv[X_SIDES] : "T,R", &obs, &n, err, sizeof err)) {
        fprintf(stderr, "gonio fit: %s\n", err);
        scene_setup_free(&su);
        return 2;
    }
    fit_result r;
    int rc = 0;
    if (fit_run(&su.scene, obs, n, &o, &r, err, sizeof err)) {
        fprintf(stderr, "gonio fit: %s\n", err);
        rc = 2;
    } else {
        print_summary(&r);
        if (write_outputs(&su.scene, obs, n, &r, xv, err, sizeof err)) {
            fprintf(stderr, "gonio fit: %s\n", err);
            rc = 1;
        } else if (r.status == FIT_FAILED || r.status == FIT_MAX_ITER)
            rc = 1;
        fit_result_free(&r);
    }
    free(obs);
    scene_setup_free(&su);
    return rc;
}
