/* face_view.c - the fitted rough face as the page draws it: the density
 * D(tilt) with the hybrid table's nodes, the face's total integrated
 * scatter against incidence for light from either side, and its in-plane
 * BSDF at a few incidences (a polar plot). Worked out on request from the
 * latest fit's density and the scan's plate, with the exporter's own
 * face (fit/export.h): the page shows the face the BSDF files hold, not a
 * second rendering of it. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "daemon_int.h"
#include "export.h"
#include "face_view.h"

#define DEG (M_PI / 180.0)

/* Append v to a; a value that is not finite (or no memory) poisons a: it
 * is released and NULL left, so the answer fails whole (json_pack refuses
 * a NULL member) rather than with an element silently missing. */
static void put(json_t **a, double v)
{
    if (*a && (!isfinite(v) || json_array_append_new(*a, json_real(v)))) {
        json_decref(*a);
        *a = NULL;
    }
}
#define N_TILT 181  /* density samples from 0 to the plotted tilt */
#define TIS_STEP 5  /* deg between incidences of the TIS curve, 0..85, then 89 */
#define N_OUT 361   /* in-plane outgoing angles, -90..90 by 0.5 */

static const double inplane_ti[] = {0, 30, 60};

/* The density from 0 to where it has fallen below 1e-12 of its peak (or
 * 90 deg), and each hybrid node with its multiplier and density. */
static json_t *density(const fit_face *f)
{
    double hi = f->ndf.tilt_max / DEG;
    hi = hi > 89.5 ? 89.5 : hi;
    const sim_ndf_spec *sp = &f->ndf.spec;
    if (sp->n_nodes && sp->node_tilt[sp->n_nodes - 1] / DEG * 1.1 > hi)
        hi = fmin(89.5, sp->node_tilt[sp->n_nodes - 1] / DEG * 1.1);
    json_t *t = json_array(), *v = json_array(), *nodes = json_array();
    for (int i = 0; i < N_TILT; i++) {
        double th = hi * i / (N_TILT - 1);
        put(&t, th);
        put(&v, sim_ndf_D_tilt(&f->ndf, th * DEG));
    }
    for (int k = 0; k < sp->n_nodes && nodes; k++) {
        double dk = sim_ndf_D_tilt(&f->ndf, sp->node_tilt[k]);
        json_t *node = isfinite(dk) ? json_pack("{s:f, s:f, s:f}", "tilt_deg", sp->node_tilt[k] / DEG, "logmul",
                                                sp->node_logmul[k], "D", dk)
                                    : NULL;
        if (!node || json_array_append_new(nodes, node)) {
            json_decref(nodes);
            nodes = NULL;
        }
    }
    return json_pack("{s:o, s:o, s:o}", "tilt_deg", t, "D", v, "nodes", nodes);
}

static json_t *tis(const fit_face *f)
{
    json_t *ti = json_array(), *side[2][2];
    for (int s = 0; s < 2; s++)
        for (int k = 0; k < 2; k++)
            side[s][k] = json_array();
    for (int a = 0; a <= 90; a += TIS_STEP) {
        double deg = a < 90 ? a : 89;
        put(&ti, deg);
        for (int s = 0; s < 2; s++)
            for (int k = 0; k < 2; k++)
                put(&side[s][k], fit_face_tis(f, (fit_from)s, (fit_scatter)k, deg * DEG));
    }
    return json_pack("{s:o, s:{s:o, s:o}, s:{s:o, s:o}}", "theta_i", ti, "air-glass", "brdf", side[0][0], "btdf",
                     side[0][1], "glass-air", "brdf", side[1][0], "btdf", side[1][1]);
}

/* Per side of arrival and incidence: the BSDF toward in-plane directions
 * at theta (signed: x = sin theta, the incident light at +theta_i), on the
 * air side ("air") and the glass side ("glass"). */
static json_t *inplane(const fit_face *f)
{
    json_t *theta = json_array(), *by = json_object();
    for (int j = 0; j < N_OUT; j++)
        put(&theta, -90.0 + 180.0 * j / (N_OUT - 1));
    static const char *const name[] = {"air-glass", "glass-air"};
    for (int s = 0; s < 2; s++) {
        json_t *list = json_array();
        for (size_t i = 0; i < sizeof inplane_ti / sizeof *inplane_ti; i++) {
            double ti = inplane_ti[i] * DEG;
            fit_frame fr[2];
            fit_face_frame(f, (fit_from)s, FIT_BRDF, ti, &fr[0]);
            fit_face_frame(f, (fit_from)s, FIT_BTDF, ti, &fr[1]);
            json_t *air = json_array(), *glass = json_array();
            for (int j = 0; j < N_OUT; j++) {
                double th = (-90.0 + 180.0 * j / (N_OUT - 1)) * DEG;
                sim_vec up = sim_v(sin(th), 0.0, cos(th)), down = sim_v(sin(th), 0.0, -cos(th));
                /* from the air, reflection stays up; from the glass, down */
                put(&air, fit_frame_bsdf(f, &fr[s == 0 ? 0 : 1], up));
                put(&glass, fit_frame_bsdf(f, &fr[s == 0 ? 1 : 0], down));
            }
            json_t *one = json_pack("{s:f, s:o, s:o}", "theta_i", inplane_ti[i], "air", air, "glass", glass);
            if (!one || !list) {
                json_decref(one);
                json_decref(list);
                list = NULL;
            } else if (json_array_append_new(list, one)) { /* which released one */
                json_decref(list);
                list = NULL;
            }
        }
        if (!by) /* set_new releases list on failure, not when by is gone */
            json_decref(list);
        else if (!list || json_object_set_new(by, name[s], list)) {
            json_decref(by);
            by = NULL;
        }
    }
    return json_pack("{s:o, s:o}", "theta_deg", theta, "curves", by);
}

/* The latest fit's density (its result's "ndf"); 1 when there is no fit,
 * or the latest has no density. */
static int latest_density(gd_store *s, long id, sim_ndf_spec *spec, long *fit, char *err, size_t errlen)
{
    json_t *o = NULL;
    int rc = gd_store_fit_json(s, id, &o, err, errlen);
    if (rc) {
        if (rc > 0)
            snprintf(err, errlen, "scan %ld has no fit yet", id);
        return rc;
    }
    const char *ndf = json_string_value(json_object_get(json_object_get(o, "result"), "ndf"));
    *fit = (long)json_integer_value(json_object_get(o, "id"));
    rc = 1;
    if (!ndf || !*ndf) /* a failed fit stores no density, or an empty one */
        snprintf(err, errlen, "scan %ld: its latest fit has no density (it failed)", id);
    else if (sim_ndf_parse(ndf, spec, err, errlen))
        rc = -1; /* a stored density we cannot read is the store's fault, not the client's */
    else
        rc = 0;
    json_decref(o);
    return rc;
}

/* The plate's index from the scan's stored request: only n, so that a
 * scan stored under another config (or an older one) still shows its
 * face. */
static int plate_index(gd_store *s, long id, double *n, char *err, size_t errlen)
{
    gd_scan_row row;
    int rc = gd_store_scan(s, id, &row, err, errlen);
    if (rc) {
        if (rc > 0)
            snprintf(err, errlen, "no scan %ld", id);
        return rc;
    }
    json_t *o = json_loads(row.request, 0, NULL);
    json_t *v = json_object_get(json_object_get(o, "sample"), "n");
    rc = json_is_number(v) ? 0 : -1;
    if (rc)
        snprintf(err, errlen, "database: scan %ld: its stored request has no sample.n", id);
    else
        *n = json_number_value(v);
    json_decref(o);
    gd_scan_row_free(&row);
    return rc;
}

int gd_face_json(gd_store *s, const gd_config *c, long id, json_t **out, char *err, size_t errlen)
{
    *out = NULL;
    gd_request r = {0};
    sim_ndf_spec spec;
    long fit = 0;
    int rc = plate_index(s, id, &r.sample.n, err, errlen);
    if (rc || (rc = latest_density(s, id, &spec, &fit, err, errlen)))
        return rc;
    sim_scene scene; /* the plate as the fit and its exports see it (shadowing too) */
    gd_fit_scene(c, &r, &scene);
    fit_face f;
    if (fit_face_init(&f, &spec, scene.n, scene.shadowing, err, errlen))
        return -1;
    char ndf[512];
    sim_ndf_format(&spec, ndf, sizeof ndf);
    *out = json_pack("{s:I, s:I, s:s, s:f, s:o, s:o, s:o}", "scan", (json_int_t)id, "fit", (json_int_t)fit, "ndf",
                     ndf, "n", scene.n, "density", density(&f), "tis", tis(&f), "inplane", inplane(&f));
    fit_face_free(&f);
    if (!*out) {
        snprintf(err, errlen, "out of memory, or a value that is not a number");
        return -1;
    }
    return 0;
}
