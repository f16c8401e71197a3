/* store.h - the scans' database (SQLite): samples, scans, points, dark and
 * reference readings, fits, fitted curves, exported files and an event
 * log. WAL with synchronous=FULL and one transaction per point, so a crash
 * or power cut loses at most the point in flight. The schema's version is
 * PRAGMA user_version; opening an older database migrates it.
 *
 * One gd_store per thread (each is its own SQLite connection); a busy
 * timeout lets the scan and the fit thread write in turn. */
#ifndef GD_STORE_H
#define GD_STORE_H

#include <stddef.h>

#include "fit.h"
#include "plan.h"
#include "state.h"

#define GD_STORE_VERSION 4
/* PRAGMA application_id of goniolab's databases ("GNIO") */
#define GD_STORE_APP_ID 0x474E494F
#define GD_STORE_APP_ID_SQL "1196312911"

typedef struct gd_store gd_store;

/* A measured point as stored. */
typedef struct {
    double signal, std;       /* W, the detector's reading */
    double dark, reference;   /* W, the readings it is normalised by */
    double bsdf, bsdf_std;    /* 1/sr */
    double range;             /* W, 0 = auto */
    int over_range;
} gd_meas;

/* A scan's row. */
typedef struct {
    long id, sample_id;
    gd_scan_state state;
    char reason[512];
    char *request;            /* JSON, malloc'd */
    long total, done;         /* planned points, stored points */
    long last_seq;            /* -1 when none */
} gd_scan_row;

/* Open (create, migrate) the database at path. -1 with a message when
 * it cannot be opened, is newer than this goniod, or is not goniolab's
 * (another application_id, or tables of another schema): such a file is
 * left as it was, not a byte written. Also -1 when out of memory, when WAL
 * cannot be turned on (still locked by another connection after 10 s), or
 * on a database error reading the header, setting up or migrating (that
 * step rolled back); every message but out of memory names path. */
int gd_store_open(gd_store **s, const char *path, char *err, size_t errlen);

/* Open path to read only (gonio export, beside a running goniod or
 * without one): the file is not created or written, no schema migrated
 * (SQLite may create the -wal and -shm files beside a WAL database, as
 * any reader does).
 * -1 with a message naming path: it cannot be opened, is not goniolab's,
 * or its schema is not this build's (older: "start goniod once to
 * migrate it"; newer); also when out of memory. */
int gd_store_open_readonly(gd_store **s, const char *path, char *err, size_t errlen);

/* Closes the connection and frees s (NULL: nothing). Never fails. */
void gd_store_close(gd_store *s);

/* The schema version of the open database, or -1 (no message) when it
 * cannot be read. */
int gd_store_version(gd_store *s);

/* At start-up: scans left in homing, reference, measuring or paused become
 * "interrupted" (with the reason); their ids in *ids (malloc'd, may be
 * NULL with *n = 0). Scans left "fitting" keep that state: their ids in
 * *refit, for the fit to run again. 0 or -1. -1 with a database error or
 * out of memory; both lists are then NULL and empty. */
int gd_store_recover(gd_store *s, long **ids, size_t *n, long **refit, size_t *n_refit, char *err, size_t errlen);

/* A new sample and scan (state "idle") for a request and its plan, the
 * plan's points stored with it (one transaction). 0 with *id, or -1 with a
 * database error (busy past the timeout, disk full, ...): then nothing of
 * it is stored. */
int gd_store_new_scan(gd_store *s, const gd_request *r, const char *request_json, const gd_plan *p, long *id,
                      char *err, size_t errlen);

/* The plan stored with scan id, in measurement order (free with
 * gd_plan_free; only pts and n are filled, with each point's why, round
 * and gain). 0, 1 none stored (a scan of
 * schema 1), -1 error. 1 also for an id that is no scan; -1 with a
 * database error or out of memory, p empty. */
int gd_store_plan(gd_store *s, long id, gd_plan *p, char *err, size_t errlen);

/* An adaptive scan's next round: pts[n] become plan seq first, first + 1,
 * ... and the scan's total first + n (one transaction). 0, or -1 with a
 * database error (a seq already planned too): then nothing of it is
 * stored. */
int gd_store_plan_grow(gd_store *s, long id, const gd_point *pts, size_t n, size_t first, char *err,
                       size_t errlen);

/* The newest scan's id (0: no scan yet). 0 or -1. -1 with a database
 * error. */
int gd_store_latest_scan(gd_store *s, long *id, char *err, size_t errlen);

/* Set a scan's state (and reason, may be NULL); stamps started/finished.
 * 0, or -1 with a database error; an id that is no scan changes nothing
 * and is no error. */
int gd_store_set_state(gd_store *s, long id, gd_scan_state state, const char *reason, char *err, size_t errlen);

/* A dark or reference reading; segment counts starts and resumptions.
 * 0, or -1 with a database error, also for a kind that is neither (the
 * schema's CHECK) or an id that is no scan (its foreign key). */
int gd_store_reading(gd_store *s, long id, const char *kind, int segment, double value, double std, char *err,
                     size_t errlen);

/* How many dark readings scan id has: the number of its segments so far
 * (a start, then one per resumption). 0 or -1. -1 with a database error;
 * an id that is no scan has 0. */
int gd_store_segments(gd_store *s, long id, int *n, char *err, size_t errlen);

/* Point seq of the plan, in its own transaction; a second write of the same
 * seq is refused (no duplicates on resume). 0, or -1 with a database
 * error: that refusal (a UNIQUE constraint), an id that is no scan, busy
 * past the timeout, disk full. */
int gd_store_point(gd_store *s, long id, long seq, const gd_point *p, const gd_meas *m, char *err, size_t errlen);

/* An event line for the log of a scan (id 0: the daemon's). Best effort:
 * a line that cannot be stored is dropped, never reported. */
void gd_store_event(gd_store *s, long id, const char *level, const char *msg);

/* The row of scan id; free with gd_scan_row_free. 0, -1 error (also a
 * stored state that is none of gd_scan_state's), 1 no such scan. -1 with
 * a database error, out of memory, or "database: scan N has the unknown
 * state '...'" (stray bytes as '?'); row then holds nothing to free. */
int gd_store_scan(gd_store *s, long id, gd_scan_row *row, char *err, size_t errlen);

/* Frees row's request (safe twice). Never fails. */
void gd_scan_row_free(gd_scan_row *row);

/* The scan's points of seq below end (end < 0: all) usable by a fit (not
 * over range, finite, std > 0), as observations in plan order
 * (malloc'd). 0 or -1. -1 with a database error or out of
 * memory, *obs NULL; an id that is no scan has none (0, *n = 0). */
int gd_store_observations(gd_store *s, long id, long end, fit_obs **obs, size_t *n, char *err, size_t errlen);

/* A file exported from a fit. */
typedef struct {
    char format[8], dir[16], type[8], filename[128];
    char *content;
    size_t len;
} gd_export;

/* The fit of scan id: its result, the curves (obs with res->sim), the
 * exported files and the scan's state "done", in one transaction, so no
 * reader sees a fit stored for a scan still "fitting"; *fit_id is the new
 * row. status and message are the result's, or describe a fit that could
 * not run (res NULL); the status is stored as fit_status_name's text.
 * 0 with *fit_id, or -1 with nothing of it stored (rolled back): out of
 * memory for the result's JSON, or a database error (busy past the
 * timeout, disk full, an id that is no scan). */
int gd_store_fit(gd_store *s, long id, const fit_result *res, const fit_obs *obs, size_t n, const gd_export *x,
                 int n_x, fit_status status, const char *message, double seconds, long *fit_id, char *err,
                 size_t errlen);

/* Run a read-only statement and pass each row's columns (the first 32:
 * ncol) as text to fn (for tests and the HTTP layer; NULL: rows are
 * stepped through and dropped); nothing checks that it only reads. 0 or
 * -1. -1 with a database error: sql does not compile, or a step fails. */
int gd_store_query(gd_store *s, const char *sql, void (*fn)(void *ctx, int ncol, char **vals), void *ctx,
                   char *err, size_t errlen);

/* ---- reads for the HTTP API (store_read.c): 0, 1 no such scan (or no
 * fit, no file), -1 error with a message. JSON values are new references.
 * -1 is a database error ("database: <SQLite's text>") or out of memory;
 * nothing is returned with it (never a reply with a part left out). */
#include <jansson.h>

/* Scans newest first: {"scans": [...], "total", "limit", "offset"}. Never
 * 1 (no scans: an empty list); -1 as above. */
int gd_store_scans_json(gd_store *s, long limit, long offset, json_t **out, char *err, size_t errlen);

/* One scan: its row, sample, request, counts, readings and latest fit's
 * status. 1 no such scan; -1 as above, also a scan whose sample row is
 * missing. */
int gd_store_scan_json(gd_store *s, long id, json_t **out, char *err, size_t errlen);

/* The points in measurement order (every stored column, and from the
 * plan why each was measured: why, round, gain). 1 no such scan;
 * -1 as above. */
int gd_store_points_json(gd_store *s, long id, json_t **out, char *err, size_t errlen);

/* The points as CSV in gonio sim's columns and the reading of their place
 * (side,theta_i,theta_s,bsdf,std,reading: an adaptive scan may read a
 * place again), sorted by side, incidence, angle and reading, so gonio fit
 * reads it. 1 no such scan; -1 as above. */
int gd_store_points_csv(gd_store *s, long id, char **csv, size_t *len, char *err, size_t errlen);

/* Fit fit's curves (fits.id; a fit of scan id) as CSV in
 * fit_export_curves's columns (side,theta_i,theta_s,measured,simulated,
 * std), a row per point it fitted. 1 no such scan, or that fit has no
 * curves (it failed); -1 as above. */
int gd_store_curves_csv(gd_store *s, long id, long fit, char **csv, size_t *len, char *err, size_t errlen);

/* Each BSDF file of fit fit (of scan id), in the order stored, to fn (its
 * name and content; fn returns 0 to go on, else that is returned). 0 also
 * when there are none; 1 no such scan; -1 as above. */
int gd_store_exports_each(gd_store *s, long id, long fit,
                          int (*fn)(void *ctx, const char *filename, const char *content, size_t len), void *ctx,
                          char *err, size_t errlen);

/* Measured curves per incidence and side (live during a scan) with the
 * simulation of the latest fit that has one ("fit" its id), and the latest
 * fit of any status ("latest_fit" {id, status}, null without one). 1 no
 * such scan; -1 as above, also when the latest fit cannot be read. */
int gd_store_curves_json(gd_store *s, long id, json_t **out, char *err, size_t errlen);

/* The latest fit of the scan: status, model, params, rms, result. 1 no
 * such scan, or no fit of it yet; -1 as above (its files' list too). */
int gd_store_fit_json(gd_store *s, long id, json_t **out, char *err, size_t errlen);

/* An exported file of the latest fit (format ssdd|zemax, dir
 * air-glass|glass-air, type brdf|btdf, ignored for ssdd). 1 no such scan,
 * or its latest fit has no such file (no fit yet, or the latest failed or
 * could not make its files: an older fit's files are not handed out as
 * the scan's); -1 as above. The file's name is cut to fcap. */
int gd_store_export(gd_store *s, long id, const char *format, const char *dir, const char *type, char **content,
                    size_t *len, char *filename, size_t fcap, char *err, size_t errlen);

#endif
