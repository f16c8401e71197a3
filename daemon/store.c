/* store.c - the SQLite store (see store.h).
 *
 * Migrations are an array of SQL scripts: script k takes user_version k to
 * k + 1, each in its own transaction, so a database of any earlier version
 * is brought up to date on open. A newer database and one that is not
 * goniolab's (another application_id, or tables without our schema) are
 * refused before anything is written, journal mode included. */
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "store_int.h"

static const char *const migrations[GD_STORE_VERSION] = {
    /* 0 -> 1: the first schema */
    "CREATE TABLE samples (id INTEGER PRIMARY KEY, name TEXT NOT NULL, n REAL NOT NULL,"
    "  thickness_mm REAL NOT NULL, absorption REAL NOT NULL, rough TEXT NOT NULL, created TEXT NOT NULL);"
    "CREATE TABLE scans (id INTEGER PRIMARY KEY, sample_id INTEGER NOT NULL REFERENCES samples(id),"
    "  request TEXT NOT NULL, state TEXT NOT NULL, reason TEXT, operator TEXT, notes TEXT,"
    "  total INTEGER NOT NULL, travel_deg REAL, naive_travel_deg REAL, skipped_blind INTEGER,"
    "  skipped_reach INTEGER, created TEXT NOT NULL, started TEXT, finished TEXT);"
    "CREATE TABLE points (id INTEGER PRIMARY KEY, scan_id INTEGER NOT NULL REFERENCES scans(id),"
    "  seq INTEGER NOT NULL, incidence REAL NOT NULL, side TEXT NOT NULL, theta_s REAL NOT NULL,"
    "  arm REAL NOT NULL, signal REAL NOT NULL, std REAL NOT NULL, dark REAL NOT NULL,"
    "  reference REAL NOT NULL, bsdf REAL NOT NULL, bsdf_std REAL NOT NULL, range REAL NOT NULL,"
    "  over_range INTEGER NOT NULL, time TEXT NOT NULL, UNIQUE (scan_id, seq));"
    "CREATE TABLE readings (id INTEGER PRIMARY KEY, scan_id INTEGER NOT NULL REFERENCES scans(id),"
    "  kind TEXT NOT NULL CHECK (kind IN ('dark', 'reference')), segment INTEGER NOT NULL,"
    "  value REAL NOT NULL, std REAL NOT NULL, time TEXT NOT NULL);"
    "CREATE TABLE fits (id INTEGER PRIMARY KEY, scan_id INTEGER NOT NULL REFERENCES scans(id),"
    "  model TEXT, params TEXT, rms REAL, status TEXT NOT NULL, message TEXT, result TEXT,"
    "  duration_s REAL, time TEXT NOT NULL);"
    "CREATE TABLE curves (id INTEGER PRIMARY KEY, fit_id INTEGER NOT NULL REFERENCES fits(id),"
    "  incidence REAL NOT NULL, side TEXT NOT NULL, theta_s REAL NOT NULL, measured REAL NOT NULL,"
    "  simulated REAL NOT NULL, std REAL NOT NULL);"
    "CREATE TABLE exports (id INTEGER PRIMARY KEY, fit_id INTEGER NOT NULL REFERENCES fits(id),"
    "  format TEXT NOT NULL, dir TEXT NOT NULL, type TEXT NOT NULL, filename TEXT NOT NULL,"
    "  content BLOB NOT NULL);"
    "CREATE TABLE events (id INTEGER PRIMARY KEY, scan_id INTEGER, time TEXT NOT NULL,"
    "  level TEXT NOT NULL, message TEXT NOT NULL);"
    "CREATE INDEX points_scan ON points(scan_id, seq);"
    "CREATE INDEX fits_scan ON fits(scan_id);",
    /* 1 -> 2: the plan is stored with the scan (a resume measures exactly
     * it, whatever the config says by then), and the file says whose it is */
    "CREATE TABLE plan_points (scan_id INTEGER NOT NULL REFERENCES scans(id), seq INTEGER NOT NULL,"
    "  incidence REAL NOT NULL, side TEXT NOT NULL, theta_s REAL NOT NULL, arm REAL NOT NULL,"
    "  PRIMARY KEY (scan_id, seq));"
    "PRAGMA application_id = " GD_STORE_APP_ID_SQL ";",
    /* 2 -> 3: why each planned point is there (an adaptive plan grows in
     * rounds, each point with the gain it was chosen for) */
    "ALTER TABLE plan_points ADD COLUMN why TEXT NOT NULL DEFAULT 'grid';"
    "ALTER TABLE plan_points ADD COLUMN round INTEGER NOT NULL DEFAULT 0;"
    "ALTER TABLE plan_points ADD COLUMN gain REAL;",
    /* 3 -> 4: the curves of one fit found by its id (the page asks for a
     * scan's curves every second while it runs) */
    "CREATE INDEX curves_fit ON curves(fit_id);",
};

static int sql_error(gd_store *s, const char *what, char *err, size_t errlen)
{
    snprintf(err, errlen, "database: %s: %s", what, sqlite3_errmsg(s->db));
    return -1;
}

static int exec(gd_store *s, const char *sql, char *err, size_t errlen)
{
    char *msg = NULL;
    if (sqlite3_exec(s->db, sql, NULL, NULL, &msg) != SQLITE_OK) {
        snprintf(err, errlen, "database: %s", msg ? msg : sqlite3_errmsg(s->db));
        sqlite3_free(msg);
        return -1;
    }
    return 0;
}

int gd_store_version(gd_store *s)
{
    sqlite3_stmt *st;
    int v = -1;
    if (sqlite3_prepare_v2(s->db, "PRAGMA user_version", -1, &st, NULL) == SQLITE_OK &&
        sqlite3_step(st) == SQLITE_ROW)
        v = sqlite3_column_int(st, 0);
    sqlite3_finalize(st);
    return v;
}

/* Each step reads the version inside its write transaction: two
 * processes opening a new database at once migrate it once. */
static int migrate(gd_store *s, char *err, size_t errlen)
{
    for (;;) {
        if (exec(s, "BEGIN IMMEDIATE", err, errlen))
            return -1;
        int v = gd_store_version(s);
        char bump[64], e2[64]; /* e2: a COMMIT's or ROLLBACK's error, dropped */
        if (v < 0 || v >= GD_STORE_VERSION) {
            if (v < 0) /* before the COMMIT, whose success would read "not an error" */
                sql_error(s, "reading the schema version", err, errlen);
            exec(s, "COMMIT", e2, sizeof e2);
            if (v < 0)
                return -1;
            if (v > GD_STORE_VERSION) {
                snprintf(err, errlen, "database: schema version %d is newer than this goniod (%d)", v,
                         GD_STORE_VERSION);
                return -1;
            }
            return 0;
        }
        snprintf(bump, sizeof bump, "PRAGMA user_version = %d;", v + 1);
        if (exec(s, migrations[v], err, errlen) || exec(s, bump, err, errlen) || exec(s, "COMMIT", err, errlen)) {
            exec(s, "ROLLBACK", e2, sizeof e2);
            return -1;
        }
    }
}

static int pragma_int(gd_store *s, const char *sql, int *v)
{
    sqlite3_stmt *st;
    int rc = sqlite3_prepare_v2(s->db, sql, -1, &st, NULL);
    if (rc == SQLITE_OK && (rc = sqlite3_step(st)) == SQLITE_ROW)
        *v = sqlite3_column_int(st, 0), rc = SQLITE_OK;
    sqlite3_finalize(st);
    return rc == SQLITE_OK ? 0 : -1;
}

/* Ours, empty, or a version we know: checked with reads only, so a file
 * that is refused is left exactly as it was. The reads are one snapshot (a
 * read transaction): read one by one, a goniod creating the schema between
 * them made a new file look foreign to a second opener (version 0 read
 * before the creation committed, its 9 tables after). */
static int check_owner(gd_store *s, char *err, size_t errlen)
{
    int version, app, tables, ours;
    char e2[64]; /* the COMMIT's error, dropped */
    if (exec(s, "BEGIN", err, errlen))
        return -1;
    int bad = pragma_int(s, "PRAGMA user_version", &version) || pragma_int(s, "PRAGMA application_id", &app) ||
              pragma_int(s, "SELECT count(*) FROM sqlite_master WHERE type = 'table'", &tables) ||
              pragma_int(s, "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name IN ('scans', 'points')",
                         &ours);
    if (bad)
        sql_error(s, "reading the header", err, errlen);
    exec(s, "COMMIT", e2, sizeof e2);
    if (bad)
        return -1;
    if (app != 0 && app != GD_STORE_APP_ID) {
        snprintf(err, errlen, "not a goniolab database (application_id 0x%08X): left untouched", (unsigned)app);
        return -1;
    }
    if (version > GD_STORE_VERSION) {
        snprintf(err, errlen, "database: schema version %d is newer than this goniod (%d): left untouched", version,
                 GD_STORE_VERSION);
        return -1;
    }
    /* version 1 predates the application_id: its tables must be ours */
    if (app == 0 && ((version == 0 && tables > 0) || (version > 0 && ours < 2))) {
        snprintf(err, errlen, "not a goniolab database (%d tables of another schema): left untouched", tables);
        return -1;
    }
    return 0;
}

/* WAL mode, persistent in the file. Turning a new file to WAL needs it to
 * itself: a second opener reading it at that moment makes the pragma fail
 * at once with "database is locked" (SQLite does not wait in the busy
 * handler there), or leave the mode as it was; so it is tried again for up
 * to the busy timeout, 10 s. */
static int set_wal(gd_store *s, char *err, size_t errlen)
{
    for (int attempt = 0; attempt < 1000; attempt++) {
        sqlite3_stmt *st;
        int rc = sqlite3_prepare_v2(s->db, "PRAGMA journal_mode = WAL", -1, &st, NULL), wal = 0;
        if (rc == SQLITE_OK && (rc = sqlite3_step(st)) == SQLITE_ROW) {
            const unsigned char *mode = sqlite3_column_text(st, 0);
            wal = mode && !strcmp((const char *)mode, "wal");
            rc = SQLITE_OK;
        }
        sqlite3_finalize(st);
        if (rc == SQLITE_OK && wal)
            return 0;
        if (rc != SQLITE_OK && rc != SQLITE_BUSY && rc != SQLITE_LOCKED)
            return sql_error(s, "turning on WAL", err, errlen);
        struct timespec ten_ms = {0, 10000000};
        nanosleep(&ten_ms, NULL);
    }
    snprintf(err, errlen, "database: turning on WAL: still locked by another connection after 10 s");
    return -1;
}

int gd_store_open(gd_store **out, const char *path, char *err, size_t errlen)
{
    gd_store *s = calloc(1, sizeof *s);
    if (!s) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    if (sqlite3_open_v2(path, &s->db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, NULL) !=
        SQLITE_OK) {
        snprintf(err, errlen, "database %s: %s", path, s->db ? sqlite3_errmsg(s->db) : "out of memory");
        gd_store_close(s);
        return -1;
    }
    sqlite3_busy_timeout(s->db, 10000);
    if (check_owner(s, err, errlen) || set_wal(s, err, errlen) ||
        exec(s, "PRAGMA synchronous = FULL; PRAGMA foreign_keys = ON;", err, errlen) || migrate(s, err, errlen)) {
        char inner[GD_ERRLEN];
        snprintf(inner, sizeof inner, "%s", err);
        snprintf(err, errlen, "%s: %s", path, inner);
        gd_store_close(s);
        return -1;
    }
    *out = s;
    return 0;
}

int gd_store_open_readonly(gd_store **out, const char *path, char *err, size_t errlen)
{
    gd_store *s = calloc(1, sizeof *s);
    if (!s) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    int v = -1;
    if (sqlite3_open_v2(path, &s->db, SQLITE_OPEN_READONLY | SQLITE_OPEN_NOMUTEX, NULL) != SQLITE_OK)
        snprintf(err, errlen, "database %s: %s", path, s->db ? sqlite3_errmsg(s->db) : "out of memory");
    else {
        sqlite3_busy_timeout(s->db, 10000);
        char inner[GD_ERRLEN] = "";
        if (check_owner(s, inner, sizeof inner) == 0 && (v = gd_store_version(s)) != GD_STORE_VERSION) {
            if (v < 0)
                snprintf(inner, sizeof inner, "reading the schema version failed");
            else if (v == 0)
                snprintf(inner, sizeof inner, "an empty database, no goniolab scans in it");
            else
                snprintf(inner, sizeof inner, "schema version %d, this gonio reads %d: start goniod once to migrate it",
                         v, GD_STORE_VERSION);
        }
        if (v != GD_STORE_VERSION)
            snprintf(err, errlen, "%s: %s", path, inner);
    }
    if (v != GD_STORE_VERSION) {
        gd_store_close(s);
        return -1;
    }
    *out = s;
    return 0;
}

void gd_store_close(gd_store *s)
{
    if (!s)
        return;
    sqlite3_close(s->db);
    free(s);
}

/* Prepare sql, or fail with a message. */
static sqlite3_stmt *prep(gd_store *s, const char *sql, char *err, size_t errlen)
{
    sqlite3_stmt *st = NULL;
    if (sqlite3_prepare_v2(s->db, sql, -1, &st, NULL) != SQLITE_OK) {
        sql_error(s, "prepare", err, errlen);
        return NULL;
    }
    return st;
}

/* Step a statement that returns no rows, then finalize it. */
static int run(gd_store *s, sqlite3_stmt *st, const char *what, char *err, size_t errlen)
{
    int rc = sqlite3_step(st);
    int ok = rc == SQLITE_DONE;
    if (!ok)
        sql_error(s, what, err, errlen);
    sqlite3_finalize(st);
    return ok ? 0 : -1;
}

/* The ids sql selects, with text bound to ?1. */
static int ids_where(gd_store *s, const char *sql, const char *text, long **ids, size_t *n, char *err, size_t errlen)
{
    *ids = NULL;
    *n = 0;
    sqlite3_stmt *st = prep(s, sql, err, errlen);
    if (!st)
        return -1;
    sqlite3_bind_text(st, 1, text, -1, SQLITE_TRANSIENT);
    int rc;
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
        long *p = realloc(*ids, (*n + 1) * sizeof *p);
        if (!p)
            break;
        *ids = p;
        p[(*n)++] = (long)sqlite3_column_int64(st, 0);
    }
    sqlite3_finalize(st);
    if (rc == SQLITE_DONE)
        return 0;
    if (rc == SQLITE_ROW)
        snprintf(err, errlen, "out of memory");
    else
        sql_error(s, "select", err, errlen);
    free(*ids);
    *ids = NULL;
    *n = 0;
    return -1;
}

/* The names of the live states as one text, ",homing,...,paused,", that
 * SQL finds ',' || state || ',' in: which states are live is
 * gd_scan_state_live's to say, not a list of names repeated here. */
static void live_names(char *out, size_t cap)
{
    size_t k = (size_t)snprintf(out, cap, ",");
    for (int i = 0; i < GD_SCAN_STATES && k < cap; i++)
        if (gd_scan_state_live((gd_scan_state)i))
            k += (size_t)snprintf(out + k, cap - k, "%s,", gd_scan_state_name((gd_scan_state)i));
}

/* Mark the live scans interrupted. */
static int interrupt_live(gd_store *s, const char *live, char *err, size_t errlen)
{
    sqlite3_stmt *st = prep(s,
                            "UPDATE scans SET state = ?2, reason = 'goniod stopped while the scan ran'"
                            " WHERE instr(?1, ',' || state || ',')",
                            err, errlen);
    if (!st)
        return -1;
    sqlite3_bind_text(st, 1, live, -1, SQLITE_TRANSIENT);
    sqlite3_bind_text(st, 2, gd_scan_state_name(GD_SCAN_INTERRUPTED), -1, SQLITE_STATIC);
    return run(s, st, "mark interrupted", err, errlen);
}

int gd_store_recover(gd_store *s, long **ids, size_t *n, long **refit, size_t *n_refit, char *err, size_t errlen)
{
    *refit = NULL;
    *n_refit = 0;
    char live[128];
    live_names(live, sizeof live);
    if (ids_where(s, "SELECT id FROM scans WHERE instr(?1, ',' || state || ',') ORDER BY id", live, ids, n, err,
                  errlen))
        return -1;
    if (interrupt_live(s, live, err, errlen) ||
        ids_where(s, "SELECT id FROM scans WHERE state = ?1 ORDER BY id", gd_scan_state_name(GD_SCAN_FITTING), refit,
                  n_refit, err, errlen)) {
        free(*ids);
        *ids = NULL;
        *n = 0;
        return -1;
    }
    return 0;
}

/* Points pts[n] as plan seq first, first + 1, ... */
static int insert_plan(gd_store *s, long id, const gd_point *pts, size_t n, size_t first, char *err, size_t errlen)
{
    sqlite3_stmt *st = prep(s,
                            "INSERT INTO plan_points (scan_id, seq, incidence, side, theta_s, arm, why, round, gain)"
                            " VALUES (?,?,?,?,?,?,?,?,?)",
                            err, errlen);
    if (!st)
        return -1;
    for (size_t i = 0; i < n; i++) {
        const gd_point *q = &pts[i];
        sqlite3_reset(st);
        sqlite3_bind_int64(st, 1, id);
        sqlite3_bind_int64(st, 2, (sqlite3_int64)(first + i));
        sqlite3_bind_double(st, 3, q->ti_deg);
        sqlite3_bind_text(st, 4, q->side == SIM_SIDE_T ? "T" : "R", -1, SQLITE_STATIC);
        sqlite3_bind_double(st, 5, q->ts_deg);
        sqlite3_bind_double(st, 6, q->arm_deg);
        sqlite3_bind_text(st, 7, gd_why_name(q->why), -1, SQLITE_STATIC);
        sqlite3_bind_int(st, 8, q->round);
        if (q->why == GD_WHY_ADAPTIVE)
            sqlite3_bind_double(st, 9, q->gain);
        else
            sqlite3_bind_null(st, 9);
        if (sqlite3_step(st) != SQLITE_DONE) {
            sqlite3_finalize(st);
            return sql_error(s, "insert plan", err, errlen);
        }
    }
    sqlite3_finalize(st);
    return 0;
}

int gd_store_plan_grow(gd_store *s, long id, const gd_point *pts, size_t n, size_t first, char *err,
                       size_t errlen)
{
    if (exec(s, "BEGIN IMMEDIATE", err, errlen))
        return -1;
    sqlite3_stmt *st = prep(s, "UPDATE scans SET total = ?2 WHERE id = ?1", err, errlen);
    if (!st)
        goto fail;
    sqlite3_bind_int64(st, 1, id);
    sqlite3_bind_int64(st, 2, (sqlite3_int64)(first + n));
    if (run(s, st, "grow plan", err, errlen) || insert_plan(s, id, pts, n, first, err, errlen) ||
        exec(s, "COMMIT", err, errlen))
        goto fail;
    return 0;
fail:;
    char e2[64]; /* dropped: err holds the failure */
    exec(s, "ROLLBACK", e2, sizeof e2);
    return -1;
}

int gd_store_plan(gd_store *s, long id, gd_plan *p, char *err, size_t errlen)
{
    memset(p, 0, sizeof *p);
    sqlite3_stmt *st = prep(s,
                            "SELECT incidence, side, theta_s, arm, why, round, coalesce(gain, 0) FROM plan_points"
                            " WHERE scan_id = ? ORDER BY seq",
                            err, errlen);
    if (!st)
        return -1;
    sqlite3_bind_int64(st, 1, id);
    size_t cap = 0;
    int rc;
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
        if (p->n == cap) {
            cap = cap ? 2 * cap : 256;
            gd_point *q = realloc(p->pts, cap * sizeof *q);
            if (!q) {
                sqlite3_finalize(st);
                gd_plan_free(p);
                snprintf(err, errlen, "out of memory");
                return -1;
            }
            p->pts = q;
        }
        const char *side = (const char *)sqlite3_column_text(st, 1);
        gd_point *q = &p->pts[p->n++];
        *q = (gd_point){sqlite3_column_double(st, 0), sqlite3_column_double(st, 2), sqlite3_column_double(st, 3),
                        side && side[0] == 'R' ? SIM_SIDE_R : SIM_SIDE_T, GD_WHY_GRID,
                        sqlite3_column_int(st, 5), sqlite3_column_double(st, 6)};
        if (gd_why_parse((const char *)sqlite3_column_text(st, 4), &q->why)) {
            sqlite3_finalize(st);
            gd_plan_free(p);
            snprintf(err, errlen, "database: scan %ld: plan point %zu has an unknown why", id, p->n - 1);
            return -1;
        }
    }
    sqlite3_finalize(st);
    if (rc != SQLITE_DONE) {
        gd_plan_free(p);
        return sql_error(s, "select plan", err, errlen);
    }
    return p->n ? 0 : 1;
}

int gd_store_latest_scan(gd_store *s, long *id, char *err, size_t errlen)
{
    sqlite3_stmt *st = prep(s, "SELECT coalesce(max(id), 0) FROM scans", err, errlen);
    if (!st)
        return -1;
    int rc = sqlite3_step(st);
    *id = rc == SQLITE_ROW ? (long)sqlite3_column_int64(st, 0) : 0;
    sqlite3_finalize(st);
    return rc == SQLITE_ROW ? 0 : sql_error(s, "latest scan", err, errlen);
}

int gd_store_new_scan(gd_store *s, const gd_request *r, const char *request_json, const gd_plan *p, long *id,
                      char *err, size_t errlen)
{
    if (exec(s, "BEGIN IMMEDIATE", err, errlen))
        return -1;
    sqlite3_stmt *st = prep(s,
                            "INSERT INTO samples (name, n, thickness_mm, absorption, rough, created)"
                            " VALUES (?, ?, ?, ?, ?, strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))",
                            err, errlen);
    if (!st)
        goto fail;
    sqlite3_bind_text(st, 1, r->sample.name, -1, SQLITE_TRANSIENT);
    sqlite3_bind_double(st, 2, r->sample.n);
    sqlite3_bind_double(st, 3, r->sample.thickness_mm);
    sqlite3_bind_double(st, 4, r->sample.absorption);
    sqlite3_bind_text(st, 5, r->sample.rough == SIM_ROUGH_FRONT ? "front" : "back", -1, SQLITE_STATIC);
    if (run(s, st, "insert sample", err, errlen))
        goto fail;
    long sample = (long)sqlite3_last_insert_rowid(s->db);
    st = prep(s,
              "INSERT INTO scans (sample_id, request, operator, notes, total, travel_deg, naive_travel_deg,"
              " skipped_blind, skipped_reach, state, created)"
              " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))",
              err, errlen);
    if (!st)
        goto fail;
    sqlite3_bind_int64(st, 1, sample);
    sqlite3_bind_text(st, 2, request_json, -1, SQLITE_TRANSIENT);
    sqlite3_bind_text(st, 3, r->operator_, -1, SQLITE_TRANSIENT);
    sqlite3_bind_text(st, 4, r->notes, -1, SQLITE_TRANSIENT);
    sqlite3_bind_int64(st, 5, (sqlite3_int64)p->n);
    sqlite3_bind_double(st, 6, p->travel_deg);
    sqlite3_bind_double(st, 7, p->naive_travel_deg);
    sqlite3_bind_int64(st, 8, (sqlite3_int64)p->skipped_blind);
    sqlite3_bind_int64(st, 9, (sqlite3_int64)p->skipped_reach);
    sqlite3_bind_text(st, 10, gd_scan_state_name(GD_SCAN_IDLE), -1, SQLITE_STATIC);
    if (run(s, st, "insert scan", err, errlen))
        goto fail;
    *id = (long)sqlite3_last_insert_rowid(s->db);
    if (insert_plan(s, *id, p->pts, p->n, 0, err, errlen))
        goto fail;
    return exec(s, "COMMIT", err, errlen);
fail:;
    char e2[64]; /* dropped: err holds the failure */
    exec(s, "ROLLBACK", e2, sizeof e2);
    return -1;
}

int gd_store_set_state(gd_store *s, long id, gd_scan_state state, const char *reason, char *err, size_t errlen)
{
    /* a scan starts at its first homing (a resume homes again: the start
     * stays the first one) */
    sqlite3_stmt *st = prep(s,
                            "UPDATE scans SET state = ?1, reason = ?2,"
                            " started = CASE WHEN started IS NULL AND ?4"
                            "   THEN strftime('%Y-%m-%dT%H:%M:%fZ', 'now') ELSE started END,"
                            " finished = CASE WHEN ?5"
                            "   THEN strftime('%Y-%m-%dT%H:%M:%fZ', 'now') ELSE finished END"
                            " WHERE id = ?3",
                            err, errlen);
    if (!st)
        return -1;
    sqlite3_bind_text(st, 1, gd_scan_state_name(state), -1, SQLITE_STATIC);
    if (reason)
        sqlite3_bind_text(st, 2, reason, -1, SQLITE_TRANSIENT);
    sqlite3_bind_int64(st, 3, id);
    sqlite3_bind_int(st, 4, state == GD_SCAN_HOMING);
    sqlite3_bind_int(st, 5, gd_scan_state_finished(state));
    return run(s, st, "update scan state", err, errlen);
}

int gd_store_reading(gd_store *s, long id, const char *kind, int segment, double value, double std, char *err,
                     size_t errlen)
{
    sqlite3_stmt *st = prep(s,
                            "INSERT INTO readings (scan_id, kind, segment, value, std, time)"
                            " VALUES (?, ?, ?, ?, ?, strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))",
                            err, errlen);
    if (!st)
        return -1;
    sqlite3_bind_int64(st, 1, id);
    sqlite3_bind_text(st, 2, kind, -1, SQLITE_TRANSIENT);
    sqlite3_bind_int(st, 3, segment);
    sqlite3_bind_double(st, 4, value);
    sqlite3_bind_double(st, 5, std);
    return run(s, st, "insert reading", err, errlen);
}

int gd_store_segments(gd_store *s, long id, int *n, char *err, size_t errlen)
{
    sqlite3_stmt *st = prep(s, "SELECT count(*) FROM readings WHERE scan_id = ? AND kind = 'dark'", err, errlen);
    if (!st)
        return -1;
    sqlite3_bind_int64(st, 1, id);
    int rc = sqlite3_step(st);
    *n = rc == SQLITE_ROW ? sqlite3_column_int(st, 0) : 0;
    sqlite3_finalize(st);
    return rc == SQLITE_ROW ? 0 : sql_error(s, "count segments", err, errlen);
}

int gd_store_point(gd_store *s, long id, long seq, const gd_point *p, const gd_meas *m, char *err, size_t errlen)
{
    /* a single INSERT is its own transaction: durable at return (FULL) */
    sqlite3_stmt *st = prep(s,
                            "INSERT INTO points (scan_id, seq, incidence, side, theta_s, arm, signal, std, dark,"
                            " reference, bsdf, bsdf_std, range, over_range, time)"
                            " VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?, strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))",
                            err, errlen);
    if (!st)
        return -1;
    sqlite3_bind_int64(st, 1, id);
    sqlite3_bind_int64(st, 2, seq);
    sqlite3_bind_double(st, 3, p->ti_deg);
    sqlite3_bind_text(st, 4, p->side == SIM_SIDE_T ? "T" : "R", -1, SQLITE_STATIC);
    sqlite3_bind_double(st, 5, p->ts_deg);
    sqlite3_bind_double(st, 6, p->arm_deg);
    sqlite3_bind_double(st, 7, m->signal);
    sqlite3_bind_double(st, 8, m->std);
    sqlite3_bind_double(st, 9, m->dark);
    sqlite3_bind_double(st, 10, m->reference);
    sqlite3_bind_double(st, 11, m->bsdf);
    sqlite3_bind_double(st, 12, m->bsdf_std);
    sqlite3_bind_double(st, 13, m->range);
    sqlite3_bind_int(st, 14, m->over_range);
    return run(s, st, "insert point", err, errlen);
}

void gd_store_event(gd_store *s, long id, const char *level, const char *msg)
{
    char err[256]; /* dropped: the log is best effort */
    sqlite3_stmt *st = prep(s,
                            "INSERT INTO events (scan_id, time, level, message)"
                            " VALUES (?, strftime('%Y-%m-%dT%H:%M:%fZ', 'now'), ?, ?)",
                            err, sizeof err);
    if (!st)
        return;
    if (id > 0)
        sqlite3_bind_int64(st, 1, id);
    sqlite3_bind_text(st, 2, level, -1, SQLITE_TRANSIENT);
    sqlite3_bind_text(st, 3, msg, -1, SQLITE_TRANSIENT);
    run(s, st, "insert event", err, sizeof err); /* the log is best effort */
}

/* A text from the database for a message: printable ASCII, the rest '?',
 * so a stray byte cannot forge a log line. */
static void printable(char *out, size_t cap, const char *text)
{
    size_t k = 0;
    for (const char *p = text ? text : "(null)"; *p && k + 1 < cap; p++)
        out[k++] = *p >= ' ' && *p <= '~' ? *p : '?';
    out[k] = '\0';
}

int gd_store_scan(gd_store *s, long id, gd_scan_row *row, char *err, size_t errlen)
{
    memset(row, 0, sizeof *row);
    char unknown[40]; /* the stored state, when it is none of ours */
    int known = 1;
    sqlite3_stmt *st = prep(s,
                            "SELECT id, sample_id, state, coalesce(reason, ''), request, total,"
                            " (SELECT count(*) FROM points WHERE scan_id = scans.id),"
                            " coalesce((SELECT max(seq) FROM points WHERE scan_id = scans.id), -1)"
                            " FROM scans WHERE id = ?",
                            err, errlen);
    if (!st)
        return -1;
    sqlite3_bind_int64(st, 1, id);
    int rc = sqlite3_step(st);
    if (rc == SQLITE_ROW) {
        row->id = (long)sqlite3_column_int64(st, 0);
        row->sample_id = (long)sqlite3_column_int64(st, 1);
        const char *state = (const char *)sqlite3_column_text(st, 2);
        if (gd_scan_state_parse(state, &row->state)) {
            known = 0;
            printable(unknown, sizeof unknown, state);
        }
        snprintf(row->reason, sizeof row->reason, "%s", (const char *)sqlite3_column_text(st, 3));
        const char *request = (const char *)sqlite3_column_text(st, 4); /* NULL: out of memory */
        row->request = request ? strdup(request) : NULL;
        row->total = (long)sqlite3_column_int64(st, 5);
        row->done = (long)sqlite3_column_int64(st, 6);
        row->last_seq = (long)sqlite3_column_int64(st, 7);
    }
    sqlite3_finalize(st);
    if (rc == SQLITE_DONE)
        return 1;
    if (rc != SQLITE_ROW)
        return sql_error(s, "select scan", err, errlen);
    if (!row->request) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    /* a goniod of this schema writes none such: the row was edited, or the
     * file is not what it says; nothing is guessed from it */
    if (!known) {
        snprintf(err, errlen, "database: scan %ld has the unknown state '%s'", id, unknown);
        gd_scan_row_free(row);
        return -1;
    }
    return 0;
}

void gd_scan_row_free(gd_scan_row *row)
{
    free(row->request);
    row->request = NULL;
}

int gd_store_observations(gd_store *s, long id, long end, fit_obs **obs, size_t *n, char *err, size_t errlen)
{
    *obs = NULL;
    *n = 0;
    sqlite3_stmt *st = prep(s,
                            "SELECT side, incidence, theta_s, bsdf, bsdf_std FROM points"
                            " WHERE scan_id = ?1 AND (?2 < 0 OR seq < ?2) AND over_range = 0 AND bsdf_std > 0"
                            " ORDER BY seq",
                            err, errlen);
    if (!st)
        return -1;
    sqlite3_bind_int64(st, 1, id);
    sqlite3_bind_int64(st, 2, end);
    int rc;
    size_t cap = 0;
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
        double v = sqlite3_column_double(st, 3), sd = sqlite3_column_double(st, 4);
        if (!isfinite(v) || !isfinite(sd))
            continue;
        if (*n == cap) {
            cap = cap ? 2 * cap : 256;
            fit_obs *p = realloc(*obs, cap * sizeof *p);
            if (!p) {
                sqlite3_finalize(st);
                free(*obs);
                *obs = NULL;
                snprintf(err, errlen, "out of memory");
                return -1;
            }
            *obs = p;
        }
        const char *side = (const char *)sqlite3_column_text(st, 0);
        (*obs)[(*n)++] = (fit_obs){{side && side[0] == 'R' ? SIM_SIDE_R : SIM_SIDE_T,
                                    sqlite3_column_double(st, 1) * M_PI / 180, sqlite3_column_double(st, 2) * M_PI / 180,
                                    0},
                                   v, sd};
    }
    sqlite3_finalize(st);
    if (rc != SQLITE_DONE) {
        free(*obs);
        *obs = NULL;
        return sql_error(s, "select points", err, errlen);
    }
    return 0;
}

/* The "params" member of the result's JSON, as compact JSON (malloc'd). */
static char *params_of(const char *result_json)
{
    json_t *o = json_loads(result_json, 0, NULL);
    char *p = o ? json_dumps(json_object_get(o, "params"), JSON_COMPACT | JSON_ENCODE_ANY) : NULL;
    json_decref(o);
    return p;
}

static int insert_curves(gd_store *s, long fit_id, const fit_result *res, const fit_obs *obs, size_t n, char *err,
                         size_t errlen)
{
    sqlite3_stmt *st = prep(s,
                            "INSERT INTO curves (fit_id, incidence, side, theta_s, measured, simulated, std)"
                            " VALUES (?,?,?,?,?,?,?)",
                            err, errlen);
    if (!st)
        return -1;
    for (size_t i = 0; i < n; i++) {
        sqlite3_reset(st);
        sqlite3_bind_int64(st, 1, fit_id);
        sqlite3_bind_double(st, 2, obs[i].p.theta_i * 180 / M_PI);
        sqlite3_bind_text(st, 3, obs[i].p.side == SIM_SIDE_T ? "T" : "R", -1, SQLITE_STATIC);
        sqlite3_bind_double(st, 4, obs[i].p.theta_s * 180 / M_PI);
        sqlite3_bind_double(st, 5, obs[i].value);
        sqlite3_bind_double(st, 6, res->sim[i]);
        sqlite3_bind_double(st, 7, obs[i].std);
        if (sqlite3_step(st) != SQLITE_DONE) {
            sqlite3_finalize(st);
            return sql_error(s, "insert curve", err, errlen);
        }
    }
    sqlite3_finalize(st);
    return 0;
}

static int insert_exports(gd_store *s, long fit_id, const gd_export *x, int n_x, char *err, size_t errlen)
{
    for (int i = 0; i < n_x; i++) {
        sqlite3_stmt *st = prep(s,
                                "INSERT INTO exports (fit_id, format, dir, type, filename, content)"
                                " VALUES (?,?,?,?,?,?)",
                                err, errlen);
        if (!st)
            return -1;
        sqlite3_bind_int64(st, 1, fit_id);
        sqlite3_bind_text(st, 2, x[i].format, -1, SQLITE_TRANSIENT);
        sqlite3_bind_text(st, 3, x[i].dir, -1, SQLITE_TRANSIENT);
        sqlite3_bind_text(st, 4, x[i].type, -1, SQLITE_TRANSIENT);
        sqlite3_bind_text(st, 5, x[i].filename, -1, SQLITE_TRANSIENT);
        sqlite3_bind_blob(st, 6, x[i].content, (int)x[i].len, SQLITE_TRANSIENT);
        if (run(s, st, "insert export", err, errlen))
            return -1;
    }
    return 0;
}

int gd_store_fit(gd_store *s, long id, const fit_result *res, const fit_obs *obs, size_t n, const gd_export *x,
                 int n_x, fit_status status, const char *message, double seconds, long *fit_id, char *err,
                 size_t errlen)
{
    char *js = res ? fit_result_json(res) : NULL, *params = js ? params_of(js) : NULL;
    if (res && (!js || !params)) {
        free(js);
        free(params);
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    if (exec(s, "BEGIN IMMEDIATE", err, errlen)) {
        free(js);
        free(params);
        return -1;
    }
    sqlite3_stmt *st = prep(s,
                            "INSERT INTO fits (scan_id, model, params, rms, status, message, result, duration_s, time)"
                            " VALUES (?,?,?,?,?,?,?,?, strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))",
                            err, errlen);
    int rc = -1;
    if (st) {
        sqlite3_bind_int64(st, 1, id);
        if (res) {
            sqlite3_bind_text(st, 2, res->model, -1, SQLITE_TRANSIENT);
            sqlite3_bind_text(st, 3, params, -1, SQLITE_TRANSIENT);
            sqlite3_bind_double(st, 4, res->rms);
            sqlite3_bind_text(st, 7, js, -1, SQLITE_TRANSIENT);
        }
        sqlite3_bind_text(st, 5, fit_status_name(status), -1, SQLITE_STATIC);
        sqlite3_bind_text(st, 6, message, -1, SQLITE_TRANSIENT);
        sqlite3_bind_double(st, 8, seconds);
        rc = run(s, st, "insert fit", err, errlen);
    }
    if (rc == 0) {
        *fit_id = (long)sqlite3_last_insert_rowid(s->db);
        if (res && res->sim && insert_curves(s, *fit_id, res, obs, n, err, errlen))
            rc = -1;
        else if (insert_exports(s, *fit_id, x, n_x, err, errlen) ||
                 gd_store_set_state(s, id, GD_SCAN_DONE, NULL, err, errlen) || exec(s, "COMMIT", err, errlen))
            rc = -1;
    }
    if (rc) {
        char e2[64]; /* dropped: err holds the failure */
        exec(s, "ROLLBACK", e2, sizeof e2);
    }
    free(js);
    free(params);
    return rc;
}

int gd_store_query(gd_store *s, const char *sql, void (*fn)(void *ctx, int ncol, char **vals), void *ctx,
                   char *err, size_t errlen)
{
    sqlite3_stmt *st = prep(s, sql, err, errlen);
    if (!st)
        return -1;
    int rc, ncol = sqlite3_column_count(st);
    char *vals[32];
    if (ncol > 32)
        ncol = 32;
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
        for (int i = 0; i < ncol; i++)
            vals[i] = (char *)sqlite3_column_text(st, i);
        if (fn) /* NULL: the rows are not wanted (an UPDATE, a PRAGMA's echo) */
            fn(ctx, ncol, vals);
    }
    sqlite3_finalize(st);
    return rc == SQLITE_DONE ? 0 : sql_error(s, "query", err, errlen);
}
