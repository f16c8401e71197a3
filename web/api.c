/* api.c - the routes: /api/v1/status, /api/v1/defaults,
 * /api/v1/scans[/{id}[/points | /curves | /fit | /face | /bsdf | /pause |
 * /resume | /abort]], /metrics and the page. Paths are matched segment by segment; nothing from a request ever
 * becomes a file path. Ids are positive decimal integers, nothing else. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "face_view.h"
#include "plan.h"
#include "store.h"
#include "web_int.h"

#define MAX_SEG 6

static int split(const char *path, char seg[MAX_SEG][64])
{
    int n = 0;
    for (const char *p = path; *p;) {
        while (*p == '/')
            p++;
        if (!*p)
            break;
        const char *e = strchr(p, '/');
        size_t len = e ? (size_t)(e - p) : strlen(p);
        if (n == MAX_SEG || len >= 64)
            return -1;
        memcpy(seg[n], p, len);
        seg[n++][len] = '\0';
        p += len;
    }
    return n;
}

static long parse_id(const char *s)
{
    if (!*s || strlen(s) > 15)
        return -1;
    for (const char *p = s; *p; p++)
        if (*p < '0' || *p > '9')
            return -1;
    long v = strtol(s, NULL, 10);
    return v > 0 ? v : -1;
}

static const char *arg(const gd_req *q, const char *key)
{
    return MHD_lookup_connection_value(q->conn, MHD_GET_ARGUMENT_KIND, key);
}

/* A non-negative integer query argument within [0, max], or def. */
static int int_arg(const gd_req *q, const char *key, long def, long max, long *out, gd_reply *r)
{
    const char *v = arg(q, key);
    if (!v) {
        *out = def;
        return 0;
    }
    char *end;
    errno = 0;
    long x = strtol(v, &end, 10);
    if (!*v || *end || errno || x < 0 || x > max) {
        char e[48]; /* the client's value, echoed cut to 40 bytes (gd_echo) */
        gd_reply_error(r, 400, "%s = '%s' must be an integer in [0, %ld]", key, gd_echo(e, sizeof e, v, 40), max);
        return -1;
    }
    *out = x;
    return 0;
}

/* lab: which parts run on the built-in mock drivers, and the virtual
 * sample the mock detector measures (when it is a mock). */
static json_t *lab_json(gd_http *h, const gd_status *s)
{
    json_t *mock = json_object();
    for (int i = 0; i < GD_PARTS; i++)
        json_object_set_new(mock, gd_lab_part_names[i], json_boolean(s->part_mock[i]));
    const gd_part *det = &h->cfg->detector;
    return json_pack("{s:o, s:o}", "mock", mock, "virtual_sample",
                     s->part_mock[GD_PART_DETECTOR] ? json_string(drv_kv_str(&det->kv, "ndf", "gauss:sigma=10"))
                                                    : json_null());
}

/* NaN and Inf are not JSON (an undefined std: the covariance could not
 * be had): null, or the whole status would fail to build. */
static json_t *number(double v)
{
    return isfinite(v) ? json_real(v) : json_null();
}

/* The running estimate (daemon.h gd_estimate), or null before the first
 * of the current scan. */
static json_t *estimate_json(const gd_estimate *e, long scan_id)
{
    if (!e->scan_id || e->scan_id != scan_id || !e->model[0])
        return e->scan_id == scan_id && e->running ? json_pack("{s:b}", "running", 1) : json_null();
    json_t *params = json_object(), *hist = json_array();
    for (int i = 0; params && i < e->n_params; i++)
        json_object_set_new(params, e->params[i].name,
                            json_pack("{s:o, s:o}", "value", number(e->params[i].value), "std",
                                      number(e->params[i].std)));
    for (int i = 0; hist && i < e->n_history; i++)
        json_array_append_new(hist, json_pack("{s:i, s:o, s:o, s:o}", "curves", e->history[i].curves, "value",
                                              number(e->history[i].value), "std", number(e->history[i].std), "rms",
                                              number(e->history[i].rms)));
    return json_pack("{s:b, s:b, s:s, s:o, s:o, s:i, s:I, s:I, s:o}", "running", e->running, "warm", e->warm, "model",
                     e->model, "params", params, "rms", number(e->rms), "curves", e->curves, "points",
                     (json_int_t)e->points, "superseded", (json_int_t)e->superseded, "history", hist);
}

/* An adaptive scan's choices (daemon.h gd_adaptive_status), or null when
 * the current scan is not one. */
static json_t *adaptive_json(const gd_adaptive_status *a, long scan_id)
{
    if (!a->scan_id || a->scan_id != scan_id)
        return json_null();
    char reason[4 * sizeof a->reason];
    gd_echo(reason, sizeof reason, a->reason, sizeof a->reason);
    return json_pack("{s:i, s:b, s:b, s:b, s:s, s:f, s:o, s:s, s:I, s:f, s:f, s:I, s:s, s:f, s:i, s:f}", "rounds", a->rounds,
                     "choosing", a->choosing, "stopped", a->stopped, "fallback", a->fallback, "reason", reason,
                     "target_rel_std", a->target_rel_std, "worst_rel_std", number(a->worst_rel_std), "worst",
                     a->worst, "max_points", (json_int_t)a->max_points, "max_minutes", a->max_minutes,
                     "modelled_minutes", a->minutes, "predicted_points", (json_int_t)a->predicted_total,
                     "prediction_basis", a->basis, "choosing_s", a->choosing_s, "rounds_ahead", a->ahead,
                     "choosing_idle_s", a->idle_s);
}

static void status(gd_http *h, gd_reply *r)
{
    gd_status s;
    gd_status_get(h->d, &s);
    double pct = s.total > 0 ? 100.0 * (double)s.done / (double)s.total : 0;
    /* reasons and errors carry drivers' and devices' words: never let a
     * stray byte in them make the status unbuildable */
    char reason[4 * sizeof s.reason], last_error[4 * sizeof s.last_error];
    gd_echo(reason, sizeof reason, s.reason, sizeof s.reason);
    gd_echo(last_error, sizeof last_error, s.last_error, sizeof s.last_error);
    json_t *o = json_pack(
        "{s:s, s:o, s:{s:I, s:I, s:f, s:o, s:s}, s:{s:o, s:o}, s:b, s:{s:o, s:s, s:i, s:i, s:o, s:f}, s:o, s:o, "
        "s:s, s:f, s:o}",
        "state",
        s.scanning ? "scanning" : s.fitting ? "fitting" : "idle",
        "scan",
        s.scan_id ? json_pack("{s:I, s:s, s:s}", "id", (json_int_t)s.scan_id, "state",
                              gd_scan_state_name(s.scan_state), "reason", reason)
                  : json_null(),
        "progress", "done", (json_int_t)s.done, "total", (json_int_t)s.total, "percent", pct, "eta_s",
        s.eta_s >= 0 && s.scanning ? json_real(s.eta_s) : json_null(), "eta_basis", s.eta_basis, "angles",
        "incidence_deg",
        s.angles_known ? json_real(s.incidence_deg) : json_null(), "detector_deg",
        s.angles_known ? json_real(s.arm_deg) : json_null(), "interlock_closed", s.interlock_closed, "fit", "scan",
        s.fit_scan_id ? json_integer(s.fit_scan_id) : json_null(), "state", gd_fit_state_name(s.fit_state), "iteration",
        s.fit_iterations, "evaluations", s.fit_evaluations, "rms", number(s.fit_rms), "seconds", s.fit_seconds, "estimate",
        estimate_json(&s.est, s.scan_id), "adaptive", adaptive_json(&s.adaptive, s.scan_id), "last_error",
        last_error, "uptime_s", drv_now() - s.started_at, "lab", lab_json(h, &s));
    gd_reply_json(r, 200, o);
}

/* Open a store connection for one read; on failure the reply says so. */
static gd_store *store(gd_http *h, gd_reply *r)
{
    gd_store *s;
    char err[GD_ERRLEN];
    if (gd_store_open(&s, h->cfg->database, err, sizeof err)) {
        gd_reply_error(r, 500, "%s", err);
        return NULL;
    }
    return s;
}

/* The outcome of a store read: 200 with o, 404, or 500. */
static void read_reply(gd_reply *r, int rc, json_t *o, const char *what, long id, const char *err)
{
    if (rc == 0)
        gd_reply_json(r, 200, o);
    else if (rc > 0)
        gd_reply_error(r, 404, "%s %ld not found", what, id);
    else
        gd_reply_error(r, 500, "%s", err);
}

static void scans_list(gd_http *h, const gd_req *q, gd_reply *r)
{
    long limit, offset;
    if (int_arg(q, "limit", 20, 100, &limit, r) || int_arg(q, "offset", 0, 1000000000, &offset, r))
        return;
    gd_store *s = store(h, r);
    if (!s)
        return;
    json_t *o = NULL;
    char err[GD_ERRLEN];
    int rc = gd_store_scans_json(s, limit, offset, &o, err, sizeof err);
    gd_store_close(s);
    read_reply(r, rc, o, "scans", 0, err);
}

static void points(gd_http *h, const gd_req *q, long id, gd_reply *r)
{
    const char *fmt = arg(q, "format");
    if (fmt && strcmp(fmt, "json") && strcmp(fmt, "csv")) {
        char e[28]; /* the client's value, echoed cut to 20 bytes */
        gd_reply_error(r, 400, "format = '%s': json or csv", gd_echo(e, sizeof e, fmt, 20));
        return;
    }
    gd_store *s = store(h, r);
    if (!s)
        return;
    char err[GD_ERRLEN];
    if (fmt && !strcmp(fmt, "csv")) {
        char *csv = NULL;
        size_t len = 0;
        int rc = gd_store_points_csv(s, id, &csv, &len, err, sizeof err);
        if (rc == 0) {
            gd_reply_bytes(r, 200, "text/csv", csv, len);
            snprintf(r->filename, sizeof r->filename, "scan%ld-points.csv", id);
        } else
            read_reply(r, rc, NULL, "scan", id, err);
    } else {
        json_t *o = NULL;
        int rc = gd_store_points_json(s, id, &o, err, sizeof err);
        read_reply(r, rc, o, "scan", id, err);
    }
    gd_store_close(s);
}

static int one_of(const char *v, const char *const *set)
{
    for (; *set; set++)
        if (v && !strcmp(v, *set))
            return 1;
    return 0;
}

static void bsdf(gd_http *h, const gd_req *q, long id, gd_reply *r)
{
    static const char *const fmts[] = {"ssdd", "zemax", NULL}, *dirs[] = {"air-glass", "glass-air", NULL},
                             *types[] = {"brdf", "btdf", NULL};
    const char *fmt = arg(q, "format"), *dir = arg(q, "dir"), *type = arg(q, "type");
    if (!fmt)
        fmt = "ssdd";
    if (!dir)
        dir = "air-glass";
    if (!type)
        type = "brdf";
    if (!one_of(fmt, fmts) || !one_of(dir, dirs) || !one_of(type, types)) {
        gd_reply_error(r, 400, "bsdf needs format=ssdd|zemax, dir=air-glass|glass-air, type=brdf|btdf");
        return;
    }
    gd_store *s = store(h, r);
    if (!s)
        return;
    char err[GD_ERRLEN], name[160];
    char *content = NULL;
    size_t len = 0;
    int rc = gd_store_export(s, id, fmt, dir, type, &content, &len, name, sizeof name, err, sizeof err);
    gd_store_close(s);
    if (rc == 0) {
        gd_reply_bytes(r, 200, "text/plain; charset=utf-8", content, len);
        snprintf(r->filename, sizeof r->filename, "%s", name);
    } else if (rc > 0)
        gd_reply_error(r, 404, "scan %ld: its latest fit has no BSDF file (%s, %s, %s)", id, fmt, dir, type);
    else
        gd_reply_error(r, 500, "%s", err);
}

/* What a request that names only its sample would measure: the config's
 * [scan] defaults, for the page's form. */
static void defaults(gd_http *h, gd_reply *r)
{
    gd_request req;
    char err[GD_ERRLEN];
    if (gd_request_parse("{\"sample\": {\"name\": \"-\", \"n\": 1.5, \"thickness_mm\": 1}}", h->cfg, &req, err,
                         sizeof err)) {
        gd_reply_error(r, 500, "the config's defaults do not make a request: %s", err);
        return;
    }
    char *text = gd_request_json(&req);
    json_t *o = text ? json_loads(text, 0, NULL) : NULL;
    free(text);
    if (o)
        json_object_del(o, "sample"); /* the sample has no default: the operator names it */
    if (o)
        gd_reply_json(r, 200, json_pack("{s:o}", "request", o));
    else
        gd_reply_error(r, 500, "out of memory");
}

/* Order of the estimate's points: side, incidence, angle. */
static int point_order(const void *a, const void *b)
{
    const gd_estimate_point *p = a, *q = b;
    if (p->side != q->side)
        return p->side < q->side ? -1 : 1;
    if (p->ti_deg != q->ti_deg)
        return p->ti_deg < q->ti_deg ? -1 : 1;
    return p->ts_deg < q->ts_deg ? -1 : p->ts_deg > q->ts_deg;
}

/* The estimate's value at (side, ti, ts) within 1e-9 deg (the degrees
 * went through radians and back), by bisection of the sorted e[n]; NAN
 * when it has none. */
static double value_at(const gd_estimate_point *e, size_t n, char side, double ti, double ts)
{
    gd_estimate_point from = {side, ti - 1e-9, ts - 1e-9, 0}, to = {side, ti + 1e-9, ts + 1e-9, 0};
    size_t lo = 0, hi = n;
    while (lo < hi) { /* the first point not before from */
        size_t mid = lo + (hi - lo) / 2;
        if (point_order(&e[mid], &from) < 0)
            lo = mid + 1;
        else
            hi = mid;
    }
    for (; lo < n && point_order(&e[lo], &to) <= 0; lo++)
        if (fabs(e[lo].ti_deg - ti) < 1e-9 && fabs(e[lo].ts_deg - ts) < 1e-9)
            return e[lo].value;
    return NAN;
}

/* The running estimate's simulation, while this scan runs or fits and the
 * estimate is its, beside each measured point of its curve ("running",
 * null where the estimate has no value: points that came after it; all
 * null otherwise). The curves' own "simulated" is the stored fit's. The
 * page asks every second: n log n, whatever the scan's size. */
static int add_running(gd_http *h, long id, json_t *o)
{
    gd_estimate_point *e = NULL;
    size_t n = 0;
    gd_status st;
    gd_status_get(h->d, &st); /* only while the scan runs or fits: afterwards the estimate is no running fit */
    if (st.scan_id == id && (st.scanning || st.fitting) && gd_estimate_points(h->d, id, &e, &n))
        return -1;
    if (n)
        qsort(e, n, sizeof *e, point_order);
    json_t *c;
    size_t i;
    int oom = 0;
    json_array_foreach(json_object_get(o, "curves"), i, c)
    {
        const char *side = json_string_value(json_object_get(c, "side"));
        side = side ? side : "";
        double ti = json_number_value(json_object_get(c, "incidence"));
        json_t *ts = json_object_get(c, "theta_s"), *run = json_array(), *x;
        size_t j;
        json_array_foreach(ts, j, x)
        {
            double v = n ? value_at(e, n, side[0], ti, json_number_value(x)) : NAN;
            oom |= json_array_append_new(run, isfinite(v) ? json_real(v) : json_null()) != 0;
        }
        oom |= json_object_set_new(c, "running", run) != 0;
    }
    free(e);
    return oom ? -1 : 0;
}

static void scan_read(gd_http *h, const gd_req *q, long id, const char *what, gd_reply *r)
{
    if (!strcmp(what, "points")) {
        points(h, q, id, r);
        return;
    }
    if (!strcmp(what, "bsdf")) {
        bsdf(h, q, id, r);
        return;
    }
    gd_store *s = store(h, r);
    if (!s)
        return;
    char err[GD_ERRLEN];
    json_t *o = NULL;
    if (!strcmp(what, "face")) { /* 404 says why: no fit, or a failed one */
        int rc = gd_face_json(s, h->cfg, id, &o, err, sizeof err);
        gd_store_close(s);
        if (rc > 0)
            gd_reply_error(r, 404, "%s", err);
        else
            read_reply(r, rc, o, "scan", id, err);
        return;
    }
    int rc = !*what                  ? gd_store_scan_json(s, id, &o, err, sizeof err)
             : !strcmp(what, "curves") ? gd_store_curves_json(s, id, &o, err, sizeof err)
                                       : gd_store_fit_json(s, id, &o, err, sizeof err);
    gd_store_close(s);
    if (rc == 0 && !strcmp(what, "curves") && add_running(h, id, o)) {
        json_decref(o);
        rc = -1;
        snprintf(err, sizeof err, "out of memory");
    }
    read_reply(r, rc, o, !strcmp(what, "fit") ? "a fit of scan" : "scan", id, err);
}

static int code_of(int rc)
{
    static const int http[] = {202, 400, 404, 409, 409, 500};
    return rc >= 0 && rc <= GD_EIO ? http[rc] : 500;
}

/* POST /scans/{id}/fit: an empty body, or {"model": M, "hybrid": H}
 * (either may be left out: the config's). */
static int refit(gd_http *h, const gd_req *q, long id, char *err, size_t errlen)
{
    const char *model = NULL, *hybrid = NULL;
    json_t *o = NULL;
    if (q->body_len) {
        json_error_t je;
        o = json_loadb(q->body, q->body_len, JSON_REJECT_DUPLICATES, &je);
        if (!json_is_object(o)) {
            json_decref(o);
            snprintf(err, errlen, "the body must be a JSON object {\"model\": ..., \"hybrid\": ...}");
            return GD_EINVAL;
        }
        const char *key;
        json_t *v;
        json_object_foreach(o, key, v)
        {
            if ((strcmp(key, "model") && strcmp(key, "hybrid")) || !json_is_string(v)) {
                json_decref(o);
                snprintf(err, errlen, "the body takes \"model\" and \"hybrid\" as strings only");
                return GD_EINVAL;
            }
        }
        model = json_string_value(json_object_get(o, "model"));
        hybrid = json_string_value(json_object_get(o, "hybrid"));
    }
    int rc = gd_scan_fit(h->d, id, model, hybrid, err, errlen);
    json_decref(o);
    return rc;
}

static void control(gd_http *h, const gd_req *q, long id, const char *what, gd_reply *r)
{
    char err[GD_ERRLEN];
    int rc;
    if (id && !strcmp(what, "fit"))
        rc = refit(h, q, id, err, sizeof err);
    else if (!id) {
        rc = gd_scan_start(h->d, q->body, &id, err, sizeof err);
        what = "start";
    } else
        rc = !strcmp(what, "pause")    ? gd_scan_pause(h->d, id, err, sizeof err)
             : !strcmp(what, "resume") ? gd_scan_resume(h->d, id, err, sizeof err)
                                       : gd_scan_abort(h->d, id, err, sizeof err);
    if (rc == GD_OK)
        gd_reply_json(r, 202, json_pack("{s:I, s:s}", "id", (json_int_t)id, "accepted", what));
    else
        gd_reply_error(r, code_of(rc), "%s", err);
}

/* Which methods a path takes ("" when the path is unknown). */
static const char *methods(int n, char seg[MAX_SEG][64], long *id, const char **what)
{
    *id = 0;
    *what = "";
    if (n == 0)
        return "GET";
    if (n == 1 && !strcmp(seg[0], "metrics"))
        return "GET";
    if (n < 3 || strcmp(seg[0], "api") || strcmp(seg[1], "v1"))
        return "";
    if (n == 3 && (!strcmp(seg[2], "status") || !strcmp(seg[2], "defaults")))
        return "GET";
    if (strcmp(seg[2], "scans"))
        return "";
    if (n == 3)
        return "GET, POST";
    if ((*id = parse_id(seg[3])) < 0)
        return "bad id";
    if (n == 4)
        return "GET";
    if (n != 5)
        return "";
    *what = seg[4];
    if (!strcmp(seg[4], "fit"))
        return "GET, POST";
    static const char *const reads[] = {"points", "curves", "fit", "face", "bsdf", NULL},
                             *controls[] = {"pause", "resume", "abort", NULL};
    return one_of(seg[4], reads) ? "GET" : one_of(seg[4], controls) ? "POST" : "";
}

void gd_route(gd_http *h, const gd_req *q, gd_reply *r)
{
    char seg[MAX_SEG][64];
    int n = split(q->path, seg);
    long id = 0;
    const char *what = "";
    const char *allowed = n < 0 ? "" : methods(n, seg, &id, &what);
    int get = !strcmp(q->method, "GET") || !strcmp(q->method, "HEAD"), post = !strcmp(q->method, "POST");
    char e[208]; /* the client's text, echoed cut to at most 200 bytes */
    if (!strcmp(allowed, "bad id")) {
        gd_reply_error(r, 400, "'%s' is not a scan id (a positive integer)", gd_echo(e, sizeof e, seg[3], 40));
        return;
    }
    if (!*allowed) {
        gd_reply_error(r, 404, "no such resource: %s", gd_echo(e, sizeof e, q->path, 200));
        return;
    }
    int can_get = strstr(allowed, "GET") != NULL, can_post = strstr(allowed, "POST") != NULL;
    if (!(get && can_get) && !(post && can_post)) {
        r->allow = allowed;
        gd_reply_error(r, 405, "%s is not allowed here (%s)", gd_echo(e, sizeof e, q->method, 10), allowed);
        return;
    }
    /* the page itself holds no data and a browser sends no header on a
     * navigation: it is served without the token (the Host is still
     * checked), and reads with the one pasted into it */
    int need_token = post || (n != 0 && (h->cfg->read_requires_token || !q->loopback));
    if (need_token && !q->authorized) {
        gd_reply_error(r, 401, "%s needs \"Authorization: Bearer TOKEN\" (the token file of goniod)",
                       post ? "control" : "reading from here");
        return;
    }
    if (!q->authorized && !q->host_ok) { /* a tokenless read named by a foreign Host: DNS rebinding */
        gd_reply_error(r, 421, "this server is not the Host named; give the token or use localhost, 127.0.0.1 "
                               "or a name of [http] allowed_hosts");
        return;
    }
    char *page;
    if (n == 0 && (page = strdup(gd_page_html)))
        gd_reply_bytes(r, 200, "text/html; charset=utf-8", page, strlen(page));
    else if (n == 0)
        gd_reply_error(r, 500, "out of memory");
    else if (n == 1)
        gd_metrics(h, r);
    else if (!strcmp(seg[2], "status"))
        status(h, r);
    else if (!strcmp(seg[2], "defaults"))
        defaults(h, r);
    else if (post)
        control(h, q, id, what, r);
    else if (!id)
        scans_list(h, q, r);
    else
        scan_read(h, q, id, what, r);
}
