/* store_read.c - the store's reads for the HTTP API (see store.h): rows
 * become JSON objects keyed by column name, with SQLite's types kept
 * (integer, real, text, null), so the API shows what the database holds. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "store_int.h"

static int fail(gd_store *s, char *err, size_t errlen)
{
    snprintf(err, errlen, "database: %s", sqlite3_errmsg(s->db));
    return -1;
}

static int no_memory(char *err, size_t errlen)
{
    snprintf(err, errlen, "out of memory");
    return -1;
}

static json_t *column_json(sqlite3_stmt *st, int i)
{
    switch (sqlite3_column_type(st, i)) {
    case SQLITE_INTEGER:
        return json_integer((json_int_t)sqlite3_column_int64(st, i));
    case SQLITE_FLOAT:
        return json_real(sqlite3_column_double(st, i));
    case SQLITE_TEXT:
        return json_stringn((const char *)sqlite3_column_text(st, i), (size_t)sqlite3_column_bytes(st, i));
    default:
        return json_null();
    }
}

/* NULL when out of memory (never a row with a column left out) */
static json_t *row_json(sqlite3_stmt *st)
{
    json_t *o = json_object();
    for (int i = 0; o && i < sqlite3_column_count(st); i++)
        if (json_object_set_new(o, sqlite3_column_name(st, i), column_json(st, i))) {
            json_decref(o);
            return NULL;
        }
    return o;
}

/* Every row of sql (with id bound to ?1 when id >= 0) as an array. */
static int rows(gd_store *s, const char *sql, long id, json_t **out, char *err, size_t errlen)
{
    sqlite3_stmt *st;
    if (sqlite3_prepare_v2(s->db, sql, -1, &st, NULL) != SQLITE_OK)
        return fail(s, err, errlen);
    if (id >= 0)
        sqlite3_bind_int64(st, 1, id);
    json_t *a = json_array();
    int rc = SQLITE_OK, oom = !a;
    while (!oom && (rc = sqlite3_step(st)) == SQLITE_ROW)
        oom = json_array_append_new(a, row_json(st)) != 0;
    sqlite3_finalize(st);
    if (oom || rc != SQLITE_DONE) {
        json_decref(a);
        return oom ? no_memory(err, errlen) : fail(s, err, errlen);
    }
    *out = a;
    return 0;
}

/* The single row of sql for id: 0, 1 none, -1. */
static int one(gd_store *s, const char *sql, long id, json_t **out, char *err, size_t errlen)
{
    json_t *a;
    if (rows(s, sql, id, &a, err, errlen))
        return -1;
    if (json_array_size(a) == 0) {
        json_decref(a);
        return 1;
    }
    *out = json_incref(json_array_get(a, 0));
    json_decref(a);
    return 0;
}

/* Replace the text member key of o with the JSON it holds. */
static void unpack(json_t *o, const char *key)
{
    const char *t = json_string_value(json_object_get(o, key));
    json_t *v = t ? json_loads(t, 0, NULL) : NULL;
    if (v)
        json_object_set_new(o, key, v);
}

#define SCAN_COLUMNS                                                                                              \
    "scans.id AS id, scans.state AS state, scans.reason AS reason, samples.name AS sample, scans.operator AS "   \
    "operator, scans.total AS total, (SELECT count(*) FROM points WHERE scan_id = scans.id) AS done, "          \
    "scans.created AS created, scans.started AS started, scans.finished AS finished, "                           \
    "(SELECT status FROM fits WHERE scan_id = scans.id ORDER BY id DESC LIMIT 1) AS fit_status, "                \
    "(SELECT rms FROM fits WHERE scan_id = scans.id ORDER BY id DESC LIMIT 1) AS fit_rms, "                      \
    "(SELECT model FROM fits WHERE scan_id = scans.id ORDER BY id DESC LIMIT 1) AS fit_model "

int gd_store_scans_json(gd_store *s, long limit, long offset, json_t **out, char *err, size_t errlen)
{
    char sql[1024];
    snprintf(sql, sizeof sql,
             "SELECT " SCAN_COLUMNS "FROM scans JOIN samples ON samples.id = scans.sample_id ORDER BY scans.id DESC"
             " LIMIT %ld OFFSET %ld",
             limit, offset);
    json_t *a, *n;
    if (rows(s, sql, -1, &a, err, errlen))
        return -1;
    if (one(s, "SELECT count(*) AS total FROM scans", -1, &n, err, errlen)) {
        json_decref(a);
        return -1;
    }
    *out = json_pack("{s:o, s:O, s:I, s:I}", "scans", a, "total", json_object_get(n, "total"), "limit",
                     (json_int_t)limit, "offset", (json_int_t)offset);
    json_decref(n);
    return *out ? 0 : no_memory(err, errlen);
}

int gd_store_scan_json(gd_store *s, long id, json_t **out, char *err, size_t errlen)
{
    json_t *o, *sample, *readings;
    int rc = one(s,
                 "SELECT " SCAN_COLUMNS ", scans.request AS request, scans.notes AS notes, scans.travel_deg AS "
                 "travel_deg, scans.naive_travel_deg AS naive_travel_deg, scans.skipped_blind AS skipped_blind, "
                 "scans.skipped_reach AS skipped_reach, scans.sample_id AS sample_id"
                 " FROM scans JOIN samples ON samples.id = scans.sample_id WHERE scans.id = ?1",
                 id, &o, err, errlen);
    if (rc)
        return rc;
    unpack(o, "request");
    long sid = (long)json_integer_value(json_object_get(o, "sample_id"));
    rc = one(s, "SELECT id, name, n, thickness_mm, absorption, rough FROM samples WHERE id = ?1", sid, &sample, err,
             errlen);
    if (rc > 0) /* the join found it: only a file edited since */
        snprintf(err, errlen, "database: scan %ld's sample %ld is missing", id, sid);
    if (rc) {
        json_decref(o);
        return -1;
    }
    if (rows(s, "SELECT kind, segment, value, std, time FROM readings WHERE scan_id = ?1 ORDER BY id", id, &readings,
             err, errlen)) {
        json_decref(sample);
        json_decref(o);
        return -1;
    }
    int lost = json_object_set_new(o, "sample", sample);
    lost |= json_object_set_new(o, "readings", readings);
    if (lost) {
        json_decref(o);
        return no_memory(err, errlen);
    }
    *out = o;
    return 0;
}

static int exists(gd_store *s, long id, char *err, size_t errlen)
{
    json_t *o;
    int rc = one(s, "SELECT id FROM scans WHERE id = ?1", id, &o, err, errlen);
    if (rc == 0)
        json_decref(o);
    return rc;
}

int gd_store_points_json(gd_store *s, long id, json_t **out, char *err, size_t errlen)
{
    int rc = exists(s, id, err, errlen);
    if (rc)
        return rc;
    json_t *a;
    if (rows(s,
             "SELECT p.seq AS seq, p.incidence AS incidence, p.side AS side, p.theta_s AS theta_s, p.arm AS arm,"
             " signal, std, dark, reference, bsdf, bsdf_std, range, over_range, time, coalesce(q.why, 'grid') AS why,"
             " coalesce(q.round, 0) AS round, q.gain AS gain FROM points p LEFT JOIN plan_points q"
             " ON q.scan_id = p.scan_id AND q.seq = p.seq WHERE p.scan_id = ?1 ORDER BY p.seq",
             id, &a, err, errlen))
        return -1;
    *out = json_pack("{s:I, s:o}", "scan", (json_int_t)id, "points", a);
    return *out ? 0 : no_memory(err, errlen);
}

/* The rows of sql (?1 the scan, ?2 arg) as CSV: header, then each row's
 * n first columns, the first as text, the others as numbers (%.10g; an
 * integer column as such). 0 with *rows, or -1. */
static int csv_of(gd_store *s, const char *sql, long id, long arg, const char *header, int n, char **csv,
                  size_t *len, long *rows, char *err, size_t errlen)
{
    sqlite3_stmt *st;
    if (sqlite3_prepare_v2(s->db, sql, -1, &st, NULL) != SQLITE_OK)
        return fail(s, err, errlen);
    sqlite3_bind_int64(st, 1, id);
    if (sqlite3_bind_parameter_count(st) >= 2)
        sqlite3_bind_int64(st, 2, arg);
    char *buf = NULL;
    size_t cap = 0;
    FILE *f = open_memstream(&buf, &cap);
    if (!f) {
        sqlite3_finalize(st);
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    fprintf(f, "%s\n", header);
    int rc;
    *rows = 0;
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
        ++*rows;
        fprintf(f, "%s", sqlite3_column_text(st, 0));
        for (int c = 1; c < n; c++)
            if (sqlite3_column_type(st, c) == SQLITE_INTEGER)
                fprintf(f, ",%lld", (long long)sqlite3_column_int64(st, c));
            else
                fprintf(f, ",%.10g", sqlite3_column_double(st, c));
        fputc('\n', f);
    }
    sqlite3_finalize(st);
    if (fclose(f) || rc != SQLITE_DONE) {
        free(buf);
        return rc != SQLITE_DONE ? fail(s, err, errlen) : (snprintf(err, errlen, "out of memory"), -1);
    }
    *csv = buf;
    *len = strlen(buf);
    return 0;
}

int gd_store_points_csv(gd_store *s, long id, char **csv, size_t *len, char *err, size_t errlen)
{
    int rc = exists(s, id, err, errlen);
    if (rc)
        return rc;
    long rows;
    /* reading: a place read again is another point */
    return csv_of(s,
                  "SELECT side, incidence, theta_s, bsdf, bsdf_std,"
                  " row_number() OVER (PARTITION BY side, incidence, theta_s ORDER BY seq)"
                  " FROM points WHERE scan_id = ?1 ORDER BY side DESC, incidence, theta_s, seq",
                  id, 0, "side,theta_i,theta_s,bsdf,std,reading", 6, csv, len, &rows, err, errlen);
}

/* Group rows (incidence, side, theta_s, measured, std, simulated, why) into
 * curves: [{incidence, side, theta_s: [], measured: [], std: [], simulated: [], why: []}].
 * NULL when out of memory (never a curve with points left out). */
static json_t *group_curves(json_t *pts)
{
    json_t *curves = json_array(), *cur = NULL;
    size_t i;
    json_t *p;
    double ti = -1;
    const char *side = "";
    int oom = 0;
    if (!curves)
        return NULL;
    json_array_foreach(pts, i, p)
    {
        double t = json_number_value(json_object_get(p, "incidence"));
        const char *sd = json_string_value(json_object_get(p, "side"));
        if (!cur || t != ti || strcmp(sd ? sd : "", side)) {
            cur = json_pack("{s:f, s:s, s:[], s:[], s:[], s:[], s:[]}", "incidence", t, "side", sd ? sd : "",
                            "theta_s", "measured", "std", "simulated", "why");
            if (json_array_append_new(curves, cur)) {
                oom = 1;
                break;
            }
            ti = t;
            side = sd ? sd : "";
        }
        static const char *const cols[] = {"theta_s", "measured", "std", "simulated", "why"};
        for (int k = 0; k < 5; k++)
            oom |= json_array_append(json_object_get(cur, cols[k]), json_object_get(p, cols[k])) != 0;
    }
    if (oom) {
        json_decref(curves);
        return NULL;
    }
    return curves;
}

int gd_store_curves_csv(gd_store *s, long id, long fit, char **csv, size_t *len, char *err, size_t errlen)
{
    int rc = exists(s, id, err, errlen);
    if (rc)
        return rc;
    long rows;
    if (csv_of(s,
               "SELECT c.side, c.incidence, c.theta_s, c.measured, c.simulated, c.std FROM curves c"
               " JOIN fits f ON f.id = c.fit_id WHERE f.id = ?2 AND f.scan_id = ?1"
               " ORDER BY c.incidence, c.side DESC, c.theta_s, c.id",
               id, fit, "side,theta_i,theta_s,measured,simulated,std", 6, csv, len, &rows, err, errlen))
        return -1;
    if (rows == 0) {
        free(*csv);
        *csv = NULL;
        return 1;
    }
    return 0;
}

int gd_store_exports_each(gd_store *s, long id, long fit,
                          int (*fn)(void *ctx, const char *filename, const char *content, size_t len), void *ctx,
                          char *err, size_t errlen)
{
    int rc = exists(s, id, err, errlen);
    if (rc)
        return rc;
    sqlite3_stmt *st;
    if (sqlite3_prepare_v2(s->db,
                           "SELECT e.filename, e.content FROM exports e JOIN fits f ON f.id = e.fit_id"
                           " WHERE f.id = ?2 AND f.scan_id = ?1 ORDER BY e.id",
                           -1, &st, NULL) != SQLITE_OK)
        return fail(s, err, errlen);
    sqlite3_bind_int64(st, 1, id);
    sqlite3_bind_int64(st, 2, fit);
    int r = 0;
    while (r == 0 && (rc = sqlite3_step(st)) == SQLITE_ROW)
        r = fn(ctx, (const char *)sqlite3_column_text(st, 0), (const char *)sqlite3_column_blob(st, 1),
               (size_t)sqlite3_column_bytes(st, 1));
    sqlite3_finalize(st);
    if (r)
        return r;
    return rc == SQLITE_DONE ? 0 : fail(s, err, errlen);
}

int gd_store_curves_json(gd_store *s, long id, json_t **out, char *err, size_t errlen)
{
    int rc = exists(s, id, err, errlen);
    if (rc)
        return rc;
    json_t *fit = NULL;
    if (one(s, "SELECT id FROM fits WHERE scan_id = ?1 AND result IS NOT NULL ORDER BY id DESC LIMIT 1", id, &fit,
            err, errlen) < 0)
        return -1; /* not the curves without their fit, as if it had none */
    long fit_id = fit ? (long)json_integer_value(json_object_get(fit, "id")) : -1;
    json_decref(fit);
    /* measured points, each with the latest fit's simulation when there is one */
    json_t *pts;
    char sql[1024];
    snprintf(sql, sizeof sql,
             "SELECT p.incidence AS incidence, p.side AS side, p.theta_s AS theta_s, p.bsdf AS measured,"
             " p.bsdf_std AS std, (SELECT c.simulated FROM curves c WHERE c.fit_id = %ld AND c.side = p.side AND"
             " abs(c.incidence - p.incidence) < 1e-9 AND abs(c.theta_s - p.theta_s) < 1e-9 LIMIT 1) AS simulated,"
             " coalesce(q.why, 'grid') AS why FROM points p LEFT JOIN plan_points q ON q.scan_id = p.scan_id AND"
             " q.seq = p.seq WHERE p.scan_id = ?1 ORDER BY p.side DESC, p.incidence, p.theta_s, p.seq",
             fit_id);
    if (rows(s, sql, id, &pts, err, errlen))
        return -1;
    json_t *latest = NULL; /* the latest fit of any status: a failed refit shows too */
    if (one(s, "SELECT id, status FROM fits WHERE scan_id = ?1 ORDER BY id DESC LIMIT 1", id, &latest, err,
            errlen) < 0) {
        json_decref(pts);
        return -1;
    }
    *out = json_pack("{s:I, s:o, s:o, s:o}", "scan", (json_int_t)id, "fit",
                     fit_id > 0 ? json_integer(fit_id) : json_null(), "latest_fit", latest ? latest : json_null(),
                     "curves", group_curves(pts));
    json_decref(pts);
    return *out ? 0 : no_memory(err, errlen);
}

int gd_store_fit_json(gd_store *s, long id, json_t **out, char *err, size_t errlen)
{
    int rc = exists(s, id, err, errlen);
    if (rc)
        return rc;
    json_t *o;
    rc = one(s,
             "SELECT id, scan_id, status, message, model, params, rms, duration_s, time, result FROM fits"
             " WHERE scan_id = ?1 ORDER BY id DESC LIMIT 1",
             id, &o, err, errlen);
    if (rc)
        return rc;
    unpack(o, "params");
    unpack(o, "result");
    json_t *files;
    long fit_id = (long)json_integer_value(json_object_get(o, "id"));
    if (rows(s, "SELECT format, dir, type, filename, length(content) AS bytes FROM exports WHERE fit_id = ?1", fit_id,
             &files, err, errlen)) { /* not a fit shown without its files */
        json_decref(o);
        return -1;
    }
    if (json_object_set_new(o, "files", files)) {
        json_decref(o);
        return no_memory(err, errlen);
    }
    *out = o;
    return 0;
}

int gd_store_export(gd_store *s, long id, const char *format, const char *dir, const char *type, char **content,
                    size_t *len, char *filename, size_t fcap, char *err, size_t errlen)
{
    int rc = exists(s, id, err, errlen);
    if (rc)
        return rc;
    sqlite3_stmt *st;
    if (sqlite3_prepare_v2(s->db,
                           "SELECT e.filename, e.content FROM exports e"
                           " WHERE e.fit_id = (SELECT max(id) FROM fits WHERE scan_id = ?1) AND e.format = ?2"
                           " AND e.dir = ?3 AND (e.format = 'ssdd' OR e.type = ?4)",
                           -1, &st, NULL) != SQLITE_OK)
        return fail(s, err, errlen);
    sqlite3_bind_int64(st, 1, id);
    sqlite3_bind_text(st, 2, format, -1, SQLITE_TRANSIENT);
    sqlite3_bind_text(st, 3, dir, -1, SQLITE_TRANSIENT);
    sqlite3_bind_text(st, 4, type, -1, SQLITE_TRANSIENT);
    rc = sqlite3_step(st);
    if (rc == SQLITE_ROW) {
        *len = (size_t)sqlite3_column_bytes(st, 1);
        *content = malloc(*len + 1);
        if (*content) {
            memcpy(*content, sqlite3_column_blob(st, 1), *len);
            (*content)[*len] = '\0';
        }
        snprintf(filename, fcap, "%s", (const char *)sqlite3_column_text(st, 0));
    }
    sqlite3_finalize(st);
    if (rc == SQLITE_DONE)
        return 1;
    if (rc != SQLITE_ROW)
        return fail(s, err, errlen);
    if (!*content) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    return 0;
}
