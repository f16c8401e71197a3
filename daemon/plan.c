/* plan.c - scan requests (jansson) and serpentine plans (see plan.h). */
#include "plan.h"

#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *const side_names[2] = {"T", "R"};

static int bad(char *err, size_t errlen, const char *field, const char *what)
{
    snprintf(err, errlen, "request: %s %s", field, what);
    return -1;
}

/* A number field: absent keeps *out; present must lie in [lo, hi]. */
static int num(json_t *o, const char *key, const char *path, double lo, double hi, double *out, char *err,
               size_t errlen)
{
    json_t *v = json_object_get(o, key);
    if (!v)
        return 0;
    char field[96];
    snprintf(field, sizeof field, "%s%s", path, key);
    if (!json_is_number(v))
        return bad(err, errlen, field, "must be a number");
    double x = json_number_value(v);
    if (!(x >= lo && x <= hi)) {
        char what[64];
        snprintf(what, sizeof what, "= %g is outside [%g, %g]", x, lo, hi);
        return bad(err, errlen, field, what);
    }
    *out = x;
    return 0;
}

/* A text field: absent keeps out. A name goes into the log and the
 * operator's terminal, where a newline would forge a line and an escape a
 * colour (Jansson refuses a NUL), so it holds no control character; lines
 * (notes, stored only) may hold newlines and tabs. */
static int text(json_t *o, const char *key, const char *path, int lines, char *out, size_t cap, char *err,
                size_t errlen)
{
    json_t *v = json_object_get(o, key);
    if (!v)
        return 0;
    char field[96];
    snprintf(field, sizeof field, "%s%s", path, key);
    if (!json_is_string(v) || json_string_length(v) >= cap)
        return bad(err, errlen, field, "must be a string (of reasonable length)");
    const char *t = json_string_value(v);
    for (size_t i = 0; i < json_string_length(v); i++)
        if (((unsigned char)t[i] < 0x20 || t[i] == 0x7f) && !(lines && (t[i] == '\n' || t[i] == '\t')))
            return bad(err, errlen, field,
                       lines ? "must not hold control characters (but newlines and tabs)"
                             : "must not hold control characters");
    snprintf(out, cap, "%s", t);
    return 0;
}

/* Every key of o must be one of the names (typos are errors, not ignored). */
static int only(json_t *o, const char *path, const char *const *names, char *err, size_t errlen)
{
    const char *key;
    json_t *v;
    json_object_foreach(o, key, v)
    {
        int ok = 0;
        for (int i = 0; names[i] && !ok; i++)
            ok = !strcmp(key, names[i]);
        if (!ok) {
            char field[160];
            snprintf(field, sizeof field, "%s%s", path, key);
            return bad(err, errlen, field, "is not a known field");
        }
    }
    return 0;
}

/* The grid (top: 1) or a side's (grid.T, grid.R: angles only). */
static int parse_grid(json_t *g, const char *path, int top, gd_grid *out, char *err, size_t errlen)
{
    static const char *const fields[] = {"from_deg", "to_deg", "near_step_deg", "far_step_deg", "near_width_deg",
                                         "T", "R", "mode", "target_rel_std", "max_points", "max_minutes", NULL};
    static const char *const side_fields[] = {"from_deg", "to_deg", "near_step_deg", "far_step_deg",
                                              "near_width_deg", NULL};
    if (!json_is_object(g))
        return bad(err, errlen, path, "must be an object");
    if (only(g, path, top ? fields : side_fields, err, errlen) ||
        num(g, "from_deg", path, -89.9, 89.9, &out->from_deg, err, errlen) ||
        num(g, "to_deg", path, -89.9, 89.9, &out->to_deg, err, errlen) ||
        num(g, "near_step_deg", path, 0.01, 30, &out->near_step_deg, err, errlen) ||
        num(g, "far_step_deg", path, 0.01, 30, &out->far_step_deg, err, errlen) ||
        num(g, "near_width_deg", path, 0, 90, &out->near_width_deg, err, errlen))
        return -1;
    if (out->from_deg >= out->to_deg)
        return bad(err, errlen, path, "from_deg must be below to_deg");
    return 0;
}

/* grid.mode and, for "adaptive", its goal and caps (defaults: the
 * issue's example, 0.2 % in at most 400 points and 30 minutes). */
static int parse_adaptive(json_t *g, const gd_config *c, gd_adaptive *a, char *err, size_t errlen)
{
    static const char *const keys[] = {"target_rel_std", "max_points", "max_minutes"};
    char mode[16] = "fixed";
    *a = (gd_adaptive){0, 0.002, 400, 30};
    if (text(g, "mode", "grid.", 0, mode, sizeof mode, err, errlen))
        return -1;
    if (strcmp(mode, "fixed") && strcmp(mode, "adaptive"))
        return bad(err, errlen, "grid.mode", "must be \"fixed\" or \"adaptive\"");
    a->on = !strcmp(mode, "adaptive");
    for (int k = 0; k < 3 && !a->on; k++)
        if (json_object_get(g, keys[k])) {
            char field[32];
            snprintf(field, sizeof field, "grid.%s", keys[k]);
            return bad(err, errlen, field, "needs grid.mode \"adaptive\"");
        }
    double maxp = (double)a->max_points;
    if (num(g, "target_rel_std", "grid.", 1e-6, 1, &a->target_rel_std, err, errlen) ||
        num(g, "max_points", "grid.", 3, 100000, &maxp, err, errlen) ||
        num(g, "max_minutes", "grid.", 0.01, 100000, &a->max_minutes, err, errlen))
        return -1;
    if (maxp != floor(maxp))
        return bad(err, errlen, "grid.max_points", "must be an integer");
    a->max_points = (long)maxp;
    if (a->on && !strcmp(c->fit_model, "off"))
        return bad(err, errlen, "grid.mode",
                   "\"adaptive\" needs a fit to choose its points, and the config's fit_model is off");
    return 0;
}

static int parse_sample(json_t *s, gd_sample *out, char *err, size_t errlen)
{
    static const char *const fields[] = {"name", "n", "thickness_mm", "absorption", "rough", NULL};
    if (!json_is_object(s))
        return bad(err, errlen, "sample", "is required: {name, n, thickness_mm, absorption, rough}");
    out->n = out->thickness_mm = -1;
    char rough[16] = "back";
    if (only(s, "sample.", fields, err, errlen) ||
        text(s, "name", "sample.", 0, out->name, sizeof out->name, err, errlen) ||
        num(s, "n", "sample.", 1.0001, 4, &out->n, err, errlen) ||
        num(s, "thickness_mm", "sample.", 0.001, 1000, &out->thickness_mm, err, errlen) ||
        num(s, "absorption", "sample.", 0, 100, &out->absorption, err, errlen) ||
        text(s, "rough", "sample.", 0, rough, sizeof rough, err, errlen))
        return -1;
    if (!out->name[0])
        return bad(err, errlen, "sample.name", "is required");
    if (out->n < 0 || out->thickness_mm < 0)
        return bad(err, errlen, out->n < 0 ? "sample.n" : "sample.thickness_mm", "is required");
    if (strcmp(rough, "back") && strcmp(rough, "front"))
        return bad(err, errlen, "sample.rough", "must be \"back\" or \"front\"");
    out->rough = !strcmp(rough, "front") ? SIM_ROUGH_FRONT : SIM_ROUGH_BACK;
    return 0;
}

static int parse_incidences(json_t *a, gd_request *r, char *err, size_t errlen)
{
    if (!a)
        return 0;
    if (!json_is_array(a) || json_array_size(a) < 1 || json_array_size(a) > 16)
        return bad(err, errlen, "incidences", "must be an array of 1 to 16 angles");
    r->n_incidence = 0;
    size_t i;
    json_t *v;
    json_array_foreach(a, i, v)
    {
        double x = json_is_number(v) ? json_number_value(v) : -1;
        if (!(x >= 0 && x <= 89))
            return bad(err, errlen, "incidences", "must be angles in [0, 89] deg");
        for (int k = 0; k < r->n_incidence; k++)
            if (fabs(r->incidence[k] - x) < 1e-9)
                return bad(err, errlen, "incidences", "must not repeat an angle");
        r->incidence[r->n_incidence++] = x;
    }
    return 0;
}

static int parse_sides(json_t *a, gd_request *r, char *err, size_t errlen)
{
    if (!a)
        return 0;
    if (!json_is_array(a) || json_array_size(a) < 1 || json_array_size(a) > 2)
        return bad(err, errlen, "sides", "must be [\"T\"], [\"R\"] or [\"T\", \"R\"]");
    r->sides[0] = r->sides[1] = 0;
    size_t i;
    json_t *v;
    json_array_foreach(a, i, v)
    {
        const char *s = json_string_value(v);
        if (!s || (strcmp(s, "T") && strcmp(s, "R")))
            return bad(err, errlen, "sides", "must be [\"T\"], [\"R\"] or [\"T\", \"R\"]");
        r->sides[!strcmp(s, "R")] = 1;
    }
    return 0;
}

int gd_request_parse(const char *json, const gd_config *c, gd_request *r, char *err, size_t errlen)
{
    static const char *const fields[] = {"sample", "incidences", "sides", "grid", "averaging", "wavelength_nm",
                                         "operator", "notes", NULL};
    memset(r, 0, sizeof *r);
    memcpy(r->incidence, c->scan.incidence, sizeof r->incidence);
    r->n_incidence = c->scan.n_incidence;
    r->sides[0] = r->sides[1] = 1;
    gd_grid g = {c->scan.from_deg, c->scan.to_deg, c->scan.near_step_deg, c->scan.far_step_deg,
                 c->scan.near_width_deg};
    r->grid[0] = r->grid[1] = g;
    double avg = c->scan.averaging;
    r->wavelength_nm = c->scan.wavelength_nm;
    json_error_t je;
    json_t *o = json_loads(json, JSON_REJECT_DUPLICATES, &je);
    if (!o) {
        snprintf(err, errlen, "request: not JSON (line %d: %s)", je.line, je.text);
        return -1;
    }
    int rc = -1;
    if (!json_is_object(o)) {
        bad(err, errlen, "body", "must be a JSON object");
        goto out;
    }
    json_t *grid = json_object_get(o, "grid");
    if (only(o, "", fields, err, errlen) || parse_sample(json_object_get(o, "sample"), &r->sample, err, errlen) ||
        parse_incidences(json_object_get(o, "incidences"), r, err, errlen) ||
        parse_sides(json_object_get(o, "sides"), r, err, errlen) ||
        num(o, "averaging", "", 1, 100000, &avg, err, errlen) ||
        num(o, "wavelength_nm", "", 200, 2500, &r->wavelength_nm, err, errlen) ||
        text(o, "operator", "", 0, r->operator_, sizeof r->operator_, err, errlen) ||
        text(o, "notes", "", 1, r->notes, sizeof r->notes, err, errlen))
        goto out;
    if (avg != floor(avg)) {
        bad(err, errlen, "averaging", "must be an integer");
        goto out;
    }
    r->averaging = (int)avg;
    if (grid) {
        if (parse_grid(grid, "grid.", 1, &r->grid[0], err, errlen) ||
            parse_adaptive(grid, c, &r->adaptive, err, errlen))
            goto out;
        r->grid[1] = r->grid[0];
        for (int s = 0; s < 2; s++) {
            json_t *gs = json_object_get(grid, side_names[s]);
            char path[16];
            snprintf(path, sizeof path, "grid.%s.", side_names[s]);
            if (gs && parse_grid(gs, path, 0, &r->grid[s], err, errlen))
                goto out;
        }
    }
    rc = 0;
out:
    json_decref(o);
    return rc;
}

static json_t *grid_json(const gd_grid *g)
{
    return json_pack("{s:f, s:f, s:f, s:f, s:f}", "from_deg", g->from_deg, "to_deg", g->to_deg, "near_step_deg",
                     g->near_step_deg, "far_step_deg", g->far_step_deg, "near_width_deg", g->near_width_deg);
}

char *gd_request_json(const gd_request *r)
{
    json_t *inc = json_array(), *sides = json_array();
    int lost = !inc || !sides; /* an angle or side left out would be stored as the request */
    for (int i = 0; i < r->n_incidence; i++)
        lost |= json_array_append_new(inc, json_real(r->incidence[i])) != 0;
    for (int s = 0; s < 2; s++)
        if (r->sides[s])
            lost |= json_array_append_new(sides, json_string(side_names[s])) != 0;
    if (lost) {
        json_decref(inc);
        json_decref(sides);
        return NULL;
    }
    const gd_adaptive *a = &r->adaptive;
    json_t *grid = json_pack("{s:o, s:o, s:s}", "T", grid_json(&r->grid[0]), "R", grid_json(&r->grid[1]), "mode",
                             a->on ? "adaptive" : "fixed");
    if (grid && a->on &&
        (json_object_set_new(grid, "target_rel_std", json_real(a->target_rel_std)) ||
         json_object_set_new(grid, "max_points", json_integer(a->max_points)) ||
         json_object_set_new(grid, "max_minutes", json_real(a->max_minutes)))) {
        json_decref(grid);
        grid = NULL;
    }
    json_t *o = json_pack("{s:{s:s, s:f, s:f, s:f, s:s}, s:o, s:o, s:o, s:i, s:f, s:s, s:s}", "sample", "name",
                          r->sample.name, "n", r->sample.n, "thickness_mm", r->sample.thickness_mm, "absorption",
                          r->sample.absorption, "rough", r->sample.rough == SIM_ROUGH_FRONT ? "front" : "back",
                          "incidences", inc, "sides", sides, "grid", grid, "averaging", r->averaging,
                          "wavelength_nm", r->wavelength_nm, "operator", r->operator_, "notes", r->notes);
    char *s = o ? json_dumps(o, JSON_COMPACT | JSON_SORT_KEYS) : NULL;
    json_decref(o);
    return s;
}

double gd_arm_angle(sim_side side, double ti, double ts)
{
    double a = side == SIM_SIDE_T ? ti - ts : ts + ti - 180;
    while (a > 180)
        a -= 360;
    while (a <= -180)
        a += 360;
    return a;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* The grid's angles at incidence ti: fine within near_width of ts = ti. */
static size_t grid_angles(const gd_grid *g, double ti, double *v, size_t cap)
{
    size_t n = 0;
    int k = (int)floor(g->near_width_deg / g->near_step_deg + 1e-9);
    for (int j = -k; j <= k && n < cap; j++) {
        double ts = ti + j * g->near_step_deg;
        if (ts >= g->from_deg - 1e-9 && ts <= g->to_deg + 1e-9)
            v[n++] = ts;
    }
    for (double ts = g->from_deg; ts <= g->to_deg + 1e-9 && n < cap; ts += g->far_step_deg)
        if (fabs(ts - ti) > g->near_width_deg + 1e-9)
            v[n++] = ts;
    qsort(v, n, sizeof *v, cmp_double);
    size_t m = 0;
    for (size_t i = 0; i < n; i++)
        if (m == 0 || v[i] - v[m - 1] > 1e-6)
            v[m++] = v[i];
    return m;
}

/* An adaptive scan's first pass keeps of a curve's grid angles v[m] the
 * nearest to each of these offsets from the specular direction: the lobe's
 * peak and flanks of any width the grid resolves, and both wings. */
static const double coarse_offsets[] = {0, -2, 2, -5, 5, -12, 12, -30, 30, -60, 60};

#define N_COARSE (sizeof coarse_offsets / sizeof coarse_offsets[0])

static size_t coarse_angles(const gd_grid *g, double ti, double *v, size_t m)
{
    size_t pick[N_COARSE], n = 0;
    for (size_t o = 0; o < N_COARSE && m > 0; o++) {
        double want = ti + coarse_offsets[o];
        size_t best = 0;
        for (size_t k = 1; k < m; k++)
            if (fabs(v[k] - want) < fabs(v[best] - want))
                best = k;
        int dup = fabs(v[best] - want) > g->far_step_deg + 1e-9;
        for (size_t j = 0; j < n && !dup; j++)
            dup = pick[j] == best;
        if (!dup)
            pick[n++] = best;
    }
    double kept[N_COARSE];
    for (size_t j = 0; j < n; j++)
        kept[j] = v[pick[j]];
    qsort(kept, n, sizeof *kept, cmp_double);
    memcpy(v, kept, n * sizeof *kept);
    return n;
}

static int cmp_arm_up(const void *a, const void *b)
{
    return cmp_double(&((const gd_point *)a)->arm_deg, &((const gd_point *)b)->arm_deg);
}

static int cmp_arm_down(const void *a, const void *b)
{
    return cmp_arm_up(b, a);
}

static double travel(const gd_point *p, size_t n)
{
    double t = 0, at = 0; /* the arm starts at 0, where the reference was read */
    for (size_t i = 0; i < n; i++) {
        t += fabs(p[i].arm_deg - at);
        at = p[i].arm_deg;
    }
    return t;
}

static int build(const gd_request *r, int coarse, double arm_min, double arm_max, double blind, gd_plan *p,
                 char *err, size_t errlen)
{
    memset(p, 0, sizeof *p);
    size_t cap = 0;
    double inc[16];
    memcpy(inc, r->incidence, sizeof inc);
    qsort(inc, (size_t)r->n_incidence, sizeof *inc, cmp_double);
    for (int s = 0; s < 2; s++)
        if (r->sides[s])
            cap += (size_t)r->n_incidence *
                   (size_t)(2 + (r->grid[s].to_deg - r->grid[s].from_deg) / fmin(r->grid[s].near_step_deg,
                                                                                 r->grid[s].far_step_deg));
    p->pts = malloc(cap * sizeof *p->pts);
    gd_point *naive = malloc(cap * sizeof *naive);
    double *angles = malloc(cap * sizeof *angles);
    if (!p->pts || !naive || !angles) {
        free(naive);
        free(angles);
        gd_plan_free(p);
        snprintf(err, errlen, "out of memory");
        return -2;
    }
    for (int i = 0; i < r->n_incidence; i++) {
        size_t first = p->n;
        for (int s = 0; s < 2; s++) {
            if (!r->sides[s])
                continue;
            size_t m = grid_angles(&r->grid[s], inc[i], angles, cap);
            if (coarse)
                m = coarse_angles(&r->grid[s], inc[i], angles, m);
            for (size_t k = 0; k < m; k++) {
                gd_point q = {inc[i], angles[k], gd_arm_angle((sim_side)s, inc[i], angles[k]), (sim_side)s,
                              coarse ? GD_WHY_COARSE : GD_WHY_GRID, 0, 0};
                if (fabs(q.arm_deg) > 180 - blind)
                    p->skipped_blind++;
                else if (q.arm_deg < arm_min || q.arm_deg > arm_max)
                    p->skipped_reach++;
                else
                    naive[p->n] = p->pts[p->n] = q, p->n++;
            }
        }
        /* serpentine: the arm sweeps up at one incidence, down at the next */
        qsort(p->pts + first, p->n - first, sizeof *p->pts, i % 2 ? cmp_arm_down : cmp_arm_up);
    }
    p->travel_deg = travel(p->pts, p->n);
    p->naive_travel_deg = travel(naive, p->n);
    free(naive);
    free(angles);
    if (p->n == 0) {
        gd_plan_free(p);
        snprintf(err, errlen, "request: no point of the grid is reachable (blind zone %g deg, arm limits [%g, %g])",
                 blind, arm_min, arm_max);
        return -1;
    }
    return 0;
}

int gd_plan_build(const gd_request *r, double arm_min, double arm_max, double blind, gd_plan *p, char *err,
                  size_t errlen)
{
    int rc = build(r, r->adaptive.on, arm_min, arm_max, blind, p, err, errlen);
    if (rc == 0 && r->adaptive.on && (long)p->n > r->adaptive.max_points) {
        snprintf(err, errlen, "request: grid.max_points = %ld is below the coarse pass's %zu points",
                 r->adaptive.max_points, p->n);
        gd_plan_free(p);
        return -1;
    }
    return rc;
}

int gd_plan_grid(const gd_request *r, double arm_min, double arm_max, double blind, gd_plan *p, char *err,
                 size_t errlen)
{
    return build(r, 0, arm_min, arm_max, blind, p, err, errlen);
}

int gd_plan_rounds(const gd_plan *p)
{
    int k = 0;
    for (size_t i = 0; i < p->n; i++)
        k = p->pts[i].round > k ? p->pts[i].round : k;
    return k;
}

int gd_point_same_place(const gd_point *a, const gd_point *b)
{
    return a->side == b->side && fabs(a->ti_deg - b->ti_deg) < 1e-9 && fabs(a->ts_deg - b->ts_deg) < 1e-6;
}

static const char *const why_names[] = {"grid", "coarse", "adaptive", "fallback"};

const char *gd_why_name(gd_why w)
{
    return (unsigned)w < sizeof why_names / sizeof why_names[0] ? why_names[w] : "unknown";
}

int gd_why_parse(const char *name, gd_why *w)
{
    for (unsigned k = 0; name && k < sizeof why_names / sizeof why_names[0]; k++)
        if (!strcmp(name, why_names[k])) {
            *w = (gd_why)k;
            return 0;
        }
    return -1;
}

void gd_plan_free(gd_plan *p)
{
    free(p->pts);
    p->pts = NULL;
    p->n = 0;
}
