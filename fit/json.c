/* json.c - a fit result as JSON (jansson), the form the CLI writes with
 * --json and the daemon serves. Angles in degrees, as everywhere a person
 * reads them. */
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "fit.h"

/* NaN and Inf are not JSON: an undefined error is null. Out of memory
 * anywhere below: NULL (a value that failed is not left out silently). */
static json_t *number(double v)
{
    return isfinite(v) ? json_real(v) : json_null();
}

static json_t *params_object(const fit_result *r)
{
    json_t *o = json_object();
    for (int j = 0; o && j < r->n_params; j++)
        if (json_object_set_new(o, r->params[j].name,
                                json_pack("{s:o,s:o}", "value", number(r->params[j].value), "std",
                                          number(r->params[j].std)))) {
            json_decref(o);
            o = NULL;
        }
    return o;
}

static json_t *curves_array(const fit_result *r)
{
    json_t *a = json_array();
    for (int c = 0; a && c < r->n_curves; c++)
        if (json_array_append_new(a, json_pack("{s:s,s:o,s:o,s:i}", "side",
                                               r->curves[c].side == SIM_SIDE_T ? "T" : "R", "theta_i",
                                               number(r->curves[c].theta_i * 180.0 / M_PI), "rms",
                                               number(r->curves[c].rms), "n", r->curves[c].n))) {
            json_decref(a);
            a = NULL;
        }
    return a;
}

static json_t *tried_array(const fit_tried *t, int n)
{
    json_t *a = json_array();
    for (int k = 0; a && k < n; k++) {
        json_t *o = t[k].ok ? json_pack("{s:s,s:i,s:o,s:o,s:b,s:b}", "model", t[k].model, "nodes", t[k].nodes, "chi2",
                                        number(t[k].chi2), "bic", number(t[k].bic), "kept", t[k].kept, "screened",
                                        t[k].screened != 0)
                            : json_pack("{s:s,s:i,s:s}", "model", t[k].model, "nodes", t[k].nodes, "failed",
                                        "fit failed");
        int bad = !o;
        if (o && t[k].ok && t[k].screened)
            bad |= json_object_set_new(o, "screened_at",
                                       json_string(t[k].screened == FIT_SCREEN_FIRST ? "first order" : "x0.5"));
        if (o && isfinite(t[k].first_chi2))
            bad |= json_object_set_new(o, "first_order_chi2", number(t[k].first_chi2));
        if (bad) {
            json_decref(o);
            o = NULL;
        }
        if (json_array_append_new(a, o)) {
            json_decref(a);
            a = NULL;
        }
    }
    return a;
}

/* What the fit modelled and why: the families, the tables, the engine. */
static json_t *selection_object(const fit_result *r)
{
    const sim_fast_opts *e = &r->engine;
    const char *param = r->shift_param[0] ? r->shift_param : NULL, *why = r->engine_reason[0] ? r->engine_reason : NULL;
    json_t *engine = json_pack("{s:i,s:i,s:i,s:i,s:i,s:o,s:o,s:s?,s:b,s:b,s:o,s:s?}", "n_mu", e->n_mu, "n_phi",
                               e->n_phi, "n_out", e->n_out, "n_tilt", e->n_tilt, "n_psi", e->n_psi, "error_vs_x2",
                               number(r->engine_error), "shift_std", number(r->engine_shift), "shift_param", param,
                               "check_ahead", r->check_ahead, "stepped", r->engine_stepped, "stepped_from",
                               number(r->stepped_from), "reason", why);
    return json_pack("{s:o,s:o,s:o,s:o}", "families", tried_array(r->families, r->n_families), "tables",
                     tried_array(r->tables, r->n_tables), "runs_z", number(r->runs_z), "engine", engine);
}

char *fit_result_json(const fit_result *r)
{
    char spec[512];
    sim_ndf_format(&r->ndf, spec, sizeof spec);
    json_t *root = json_pack("{s:s,s:s,s:s,s:o,s:o,s:o,s:i,s:s,s:i,s:i,s:o,s:s,s:s}", "model", r->model,
                             "model_reason", r->model_reason, "ndf",
                             r->status == FIT_FAILED ? "" : spec, "params", params_object(r), "rms", number(r->rms),
                             "rms_by_curve", curves_array(r), "hybrid_nodes", r->hybrid_nodes, "hybrid_reason",
                             r->hybrid_reason, "iterations", r->iterations, "evaluations", r->evaluations,
                             "time_ms", number(r->time_ms), "status", fit_status_name(r->status), "message",
                             r->message);
    json_t *face = json_pack("{s:s,s:s}", "scattering", sim_scattering_name(r->scattering), "shadowing",
                             sim_shadowing_name(r->shadowing));
    if (face && r->scatter_tried)
        json_object_set_new(face, "tried", json_pack("{s:{s:o,s:o},s:{s:o,s:o}}", "single", "chi2",
                                                     number(r->scatter_chi2[0]), "bic", number(r->scatter_bic[0]),
                                                     "multiple", "chi2", number(r->scatter_chi2[1]), "bic",
                                                     number(r->scatter_bic[1])));
    if (!root || !face) {
        json_decref(face);
        json_decref(root);
        return NULL;
    }
    if (json_object_set_new(root, "face", face) || json_object_set_new(root, "selection", selection_object(r))) {
        json_decref(root);
        return NULL;
    }
    char *s = json_dumps(root, JSON_INDENT(2) | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(10));
    json_decref(root);
    return s;
}
