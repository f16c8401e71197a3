/* json.c - a fit result as JSON (jansson), the form the CLI writes with
 * --json and the daemon serves. Angles in degrees, as everywhere a person
 * reads them. */
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "fit.h"

/* NaN and Inf are not JSON: an undefined error is null. */
static json_t *number(double v)
{
    return isfinite(v) ? json_real(v) : json_null();
}

static json_t *params_object(const fit_result *r)
{
    json_t *o = json_object();
    for (int j = 0; o && j < r->n_params; j++)
        json_object_set_new(o, r->params[j].name,
                            json_pack("{s:o,s:o}", "value", number(r->params[j].value), "std",
                                      number(r->params[j].std)));
    return o;
}

static json_t *curves_array(const fit_result *r)
{
    json_t *a = json_array();
    for (int c = 0; a && c < r->n_curves; c++)
        json_array_append_new(a, json_pack("{s:s,s:o,s:o,s:i}", "side", r->curves[c].side == SIM_SIDE_T ? "T" : "R",
                                           "theta_i", number(r->curves[c].theta_i * 180.0 / M_PI), "rms",
                                           number(r->curves[c].rms), "n", r->curves[c].n));
    return a;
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
    if (!root)
        return NULL;
    char *s = json_dumps(root, JSON_INDENT(2) | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(10));
    json_decref(root);
    return s;
}
