/* test_adaptive.c - the adaptive grid (daemon/adaptive.c) on the mock lab:
 * bad requests named, the coarse pass, the target met with fewer points
 * than the fixed grid, both caps, the fallback on a sample no family
 * describes, and choices that depend on the stored points only (a
 * SIGKILLed goniod resumed chooses each later round exactly as the
 * choice recomputed from the points stored before it). */
#include <sqlite3.h>

#include "daemonutil.h"

#include "adaptive.h"
#include "measure_csv.h"

#include "tmpdir.h"

/* The test request with an adaptive grid of goal and caps extra (JSON
 * members, leading comma). */
static void adaptive_request(char *out, size_t cap, const char *extra)
{
    snprintf(out, cap,
             "{\"sample\": {\"name\": \"adaptive plate\", \"n\": 1.5, \"thickness_mm\": 2},"
             " \"incidences\": [0, 45], \"averaging\": 4,"
             " \"grid\": {\"from_deg\": -80, \"to_deg\": 80, \"near_step_deg\": 1, \"far_step_deg\": 5,"
             " \"near_width_deg\": 12, \"mode\": \"adaptive\"%s}}",
             extra);
}

/* The same place, exactly (side, incidence, angle). */
static int same_place(const gd_point *a, const gd_point *b)
{
    return a->side == b->side && a->ti_deg == b->ti_deg && a->ts_deg == b->ts_deg;
}

/* The same planned point, exactly: its place and why it was chosen. */
static int same_planned(const gd_point *a, const gd_point *b)
{
    return same_place(a, b) && a->why == b->why && a->round == b->round && a->gain == b->gain;
}

static gd_config *test_config(const char *fit_model)
{
    static gd_config c;
    char text[4096], err[GD_ERRLEN];
    gd_config_free(&c);
    config_text(text, sizeof text, "x.db", fit_model, "");
    if (gd_config_load(&c, "test.ini", text, err, sizeof err))
        fail_msg("%s", err);
    return &c;
}

static void refused(const gd_config *c, const char *extra, const char *field)
{
    char req[1024], err[GD_ERRLEN];
    gd_request r;
    adaptive_request(req, sizeof req, extra);
    if (gd_request_parse(req, c, &r, err, sizeof err) == 0)
        fail_msg("accepted: %s", extra);
    if (!strstr(err, field))
        fail_msg("%s: the message does not name %s: %s", extra, field, err);
}

static void bad_adaptive_requests_name_the_field(void **s)
{
    (void)s;
    gd_config *c = test_config("gauss");
    refused(c, ", \"target_rel_std\": 0", "grid.target_rel_std");
    refused(c, ", \"target_rel_std\": \"small\"", "grid.target_rel_std");
    refused(c, ", \"max_points\": 2", "grid.max_points");
    refused(c, ", \"max_points\": 50.5", "grid.max_points must be an integer");
    refused(c, ", \"max_minutes\": -1", "grid.max_minutes");
    refused(c, ", \"target\": 0.01", "grid.target is not a known field");
    refused(c, ", \"T\": {\"mode\": \"adaptive\"}", "grid.T.mode is not a known field");
    char req[1024], err[GD_ERRLEN];
    gd_request r;
    snprintf(req, sizeof req, "%s", "{\"sample\": {\"name\": \"p\", \"n\": 1.5, \"thickness_mm\": 2},"
                                    " \"grid\": {\"mode\": \"smart\"}}");
    assert_int_equal(gd_request_parse(req, c, &r, err, sizeof err), -1);
    assert_non_null(strstr(err, "grid.mode must be \"fixed\" or \"adaptive\""));
    snprintf(req, sizeof req, "%s", "{\"sample\": {\"name\": \"p\", \"n\": 1.5, \"thickness_mm\": 2},"
                                    " \"grid\": {\"max_points\": 100}}");
    assert_int_equal(gd_request_parse(req, c, &r, err, sizeof err), -1);
    assert_non_null(strstr(err, "grid.max_points needs grid.mode \"adaptive\""));
    /* a coarse pass larger than max_points: refused when planned */
    adaptive_request(req, sizeof req, ", \"max_points\": 10");
    assert_int_equal(gd_request_parse(req, c, &r, err, sizeof err), 0);
    gd_plan p;
    assert_int_equal(gd_plan_build(&r, -175, 175, 8, &p, err, sizeof err), -1);
    assert_non_null(strstr(err, "grid.max_points = 10 is below the coarse pass's"));
    /* nothing to choose with */
    adaptive_request(req, sizeof req, "");
    assert_int_equal(gd_request_parse(req, test_config("off"), &r, err, sizeof err), -1);
    assert_non_null(strstr(err, "grid.mode"));
    assert_non_null(strstr(err, "fit_model is off"));
}

/* A resume parses the stored request: goal and caps survive it. */
static void the_adaptive_request_round_trips(void **s)
{
    (void)s;
    gd_config *c = test_config("gauss");
    char req[1024], err[GD_ERRLEN];
    gd_request r, back;
    adaptive_request(req, sizeof req, ", \"target_rel_std\": 0.003, \"max_points\": 77, \"max_minutes\": 12.5");
    assert_int_equal(gd_request_parse(req, c, &r, err, sizeof err), 0);
    assert_true(r.adaptive.on);
    char *json = gd_request_json(&r);
    assert_non_null(json);
    assert_int_equal(gd_request_parse(json, c, &back, err, sizeof err), 0);
    free(json);
    assert_true(back.adaptive.on);
    assert_true(back.adaptive.target_rel_std == 0.003);
    assert_int_equal(back.adaptive.max_points, 77);
    assert_true(back.adaptive.max_minutes == 12.5);
    assert_memory_equal(back.grid, r.grid, sizeof r.grid);
    /* and a fixed request stays fixed */
    assert_int_equal(gd_request_parse(request, c, &r, err, sizeof err), 0);
    assert_false(r.adaptive.on);
}

/* The cost model the choice ranks by: a place read again costs its
 * readings only (no stage moves, scan.c); a new incidence moves both
 * stages at once, so the longer move counts, not the sum. */
static void a_point_costs_its_readings_and_the_longer_move(void **s)
{
    (void)s;
    gd_config *c = test_config("gauss");
    char err[GD_ERRLEN];
    gd_request r;
    assert_int_equal(gd_request_parse(request, c, &r, err, sizeof err), 0);
    c->scan.arm_speed_deg_s = 10, c->scan.sample_speed_deg_s = 5, c->scan.move_s = 0.3, c->scan.reading_s = 0.1;
    r.averaging = 10;
    gd_point at = {0, 0, 0, SIM_SIDE_T, GD_WHY_COARSE, 0, 0}, arm_only = {0, 40, 40, SIM_SIDE_T, GD_WHY_ADAPTIVE, 1, 0};
    gd_point both = {30, 40, 10, SIM_SIDE_T, GD_WHY_ADAPTIVE, 1, 0};
    assert_true(fabs(gd_point_seconds(c, &r, &at, &at) - (1.0)) < 1e-12);
    assert_true(fabs(gd_point_seconds(c, &r, &at, &arm_only) - (1.0 + 4.0 + 0.3)) < 1e-12);
    assert_true(fabs(gd_point_seconds(c, &r, &at, &both) - (1.0 + 6.0 + 0.3)) < 1e-12); /* the sample's 30 deg */
    assert_true(fabs(gd_point_seconds(c, &r, NULL, &both) - (1.0 + 6.0 + 0.3)) < 1e-12);
}

/* Each curve's coarse pass holds the specular point, a point on each
 * flank within 5 deg and wing points beyond 25 deg, all from the grid. */
static void the_coarse_pass_spans_each_lobe_and_its_wings(void **s)
{
    (void)s;
    gd_config *c = test_config("gauss");
    char req[1024], err[GD_ERRLEN];
    gd_request r;
    adaptive_request(req, sizeof req, "");
    assert_int_equal(gd_request_parse(req, c, &r, err, sizeof err), 0);
    gd_plan coarse, grid;
    assert_int_equal(gd_plan_build(&r, -175, 175, 8, &coarse, err, sizeof err), 0);
    assert_int_equal(gd_plan_grid(&r, -175, 175, 8, &grid, err, sizeof err), 0);
    assert_true(coarse.n * 3 < grid.n);
    for (int i = 0; i < 2; i++)
        for (int side = 0; side < 2; side++) {
            double ti = r.incidence[i];
            int peak = 0, left = 0, right = 0, wing = 0;
            for (size_t k = 0; k < coarse.n; k++) {
                const gd_point *p = &coarse.pts[k];
                if (p->ti_deg != ti || (int)p->side != side)
                    continue;
                double off = p->ts_deg - ti;
                peak += fabs(off) < 1e-9;
                left += off < 0 && off >= -5;
                right += off > 0 && off <= 5;
                wing += fabs(off) > 25;
            }
            /* the arm cannot reach R within 8 deg of normal incidence's
             * specular (the blind zone) */
            if (!(side == 1 && ti == 0))
                assert_true(peak == 1 && left >= 1 && right >= 1);
            assert_true(wing >= 2);
        }
    for (size_t k = 0; k < coarse.n; k++) {
        assert_int_equal(coarse.pts[k].why, GD_WHY_COARSE);
        int on_grid = 0;
        for (size_t j = 0; j < grid.n && !on_grid; j++)
            on_grid = same_place(&grid.pts[j], &coarse.pts[k]);
        assert_true(on_grid);
    }
    gd_plan_free(&coarse);
    gd_plan_free(&grid);
}

/* Start an adaptive scan in f's daemon and wait until it is over. */
static long run_adaptive(lab_fixture *f, const char *extra, gd_status *st)
{
    char req[1024], err[GD_ERRLEN];
    long id;
    adaptive_request(req, sizeof req, extra);
    assert_int_equal(gd_scan_start(f->d, req, &id, err, sizeof err), GD_OK);
    assert_int_equal(gd_daemon_wait_idle(f->d, 900), 0);
    gd_status_get(f->d, st);
    assert_string_equal(gd_scan_state_name(st->scan_state), "done");
    assert_int_equal(st->adaptive.scan_id, id);
    assert_true(st->adaptive.stopped);
    long total = q_long(f->db, "SELECT total FROM scans WHERE id = %ld", id);
    assert_int_equal(q_long(f->db, "SELECT count(*) FROM points WHERE scan_id = %ld", id), total);
    assert_int_equal(q_long(f->db, "SELECT count(*) FROM plan_points WHERE scan_id = %ld", id), total);
    print_message("%ld points in %d rounds: %s\n", total, st->adaptive.rounds, st->adaptive.reason);
    return id;
}

static void plan_of(lab_fixture *f, long id, gd_plan *p)
{
    char err[GD_ERRLEN];
    gd_store *s;
    assert_int_equal(gd_store_open(&s, f->db, err, sizeof err), 0);
    assert_int_equal(gd_store_plan(s, id, p, err, sizeof err), 0);
    gd_store_close(s);
}

/* The fitted sigma and its std of the latest fit. */
static void latest_sigma(lab_fixture *f, double *sigma, double *sd)
{
    char params[512];
    q_text(f->db, params, "SELECT params FROM fits ORDER BY id DESC LIMIT 1");
    assert_int_equal(sscanf(params, "{\"sigma\":{\"value\":%lf,\"std\":%lf", sigma, sd), 2);
}

/* At the fixed grid's std the adaptive scan stops with fewer points: the
 * grid's fit is the reference, not a number of this code's. */
static void an_adaptive_scan_meets_its_target_in_fewer_points(void **state)
{
    lab_fixture *f = *state;
    char err[GD_ERRLEN], req[1024], extra[128];
    long id;
    double sigma, sd;
    snprintf(req, sizeof req, "%s", "{\"sample\": {\"name\": \"fixed plate\", \"n\": 1.5, \"thickness_mm\": 2},"
                                    " \"incidences\": [0, 45], \"averaging\": 4, \"grid\": {\"from_deg\": -80,"
                                    " \"to_deg\": 80, \"near_step_deg\": 1, \"far_step_deg\": 5, \"near_width_deg\": 12}}");
    assert_int_equal(gd_scan_start(f->d, req, &id, err, sizeof err), GD_OK);
    assert_int_equal(gd_daemon_wait_idle(f->d, 900), 0);
    latest_sigma(f, &sigma, &sd);
    long fixed_points = q_long(f->db, "SELECT total FROM scans WHERE id = %ld", id);
    const char *ahead = "SELECT json_extract(result, '$.selection.engine.check_ahead') FROM fits WHERE scan_id = %ld";
    assert_int_equal(q_long(f->db, ahead, id), 1); /* its estimate's worker built the check's plan */
    double target = sd / sigma;
    gd_status st;
    snprintf(extra, sizeof extra, ", \"target_rel_std\": %.17g", target);
    id = run_adaptive(f, extra, &st);
    assert_non_null(strstr(st.adaptive.reason, "target met"));
    assert_false(st.adaptive.fallback);
    assert_true(st.adaptive.rounds >= 1); /* the coarse pass alone does not meet it */
    /* the stages waited for the first round's choice at least (after the
     * coarse pass: nothing to choose it beside), never for more than the
     * choices computed */
    assert_true(st.adaptive.idle_s > 0 && st.adaptive.idle_s <= st.adaptive.choosing_s);
    /* the fit it stopped on meets the target; the stored one (the final
     * fit, warm from it) is as close to the truth */
    assert_true(st.adaptive.worst_rel_std <= target);
    double a_sigma, a_sd;
    latest_sigma(f, &a_sigma, &a_sd);
    assert_true(fabs(a_sigma - 10) < 4 * a_sd); /* the virtual sample's truth: no bias from the choice */
    gd_plan p;
    plan_of(f, id, &p);
    assert_true(2 * (long)p.n < fixed_points);
    int last_round = 0;
    size_t rereads = 0;
    for (size_t k = 0; k < p.n; k++) {
        const gd_point *q = &p.pts[k];
        assert_int_equal(q->why, q->round == 0 ? GD_WHY_COARSE : GD_WHY_ADAPTIVE);
        assert_true(q->round >= last_round); /* rounds in order */
        last_round = q->round;
        if (q->why == GD_WHY_ADAPTIVE) /* one parameter: a share of its way to the target */
            assert_true(q->gain > 0 && q->gain <= 1);
        int reads = 1; /* a place read again, never more than GD_ADAPTIVE_READS times, never in the coarse pass */
        for (size_t j = 0; j < k; j++)
            if (same_place(q, &p.pts[j])) {
                reads++;
                assert_int_equal(q->why, GD_WHY_ADAPTIVE);
            }
        assert_true(reads <= GD_ADAPTIVE_READS);
        rereads += reads > 1;
    }
    assert_int_equal(last_round, st.adaptive.rounds);
    assert_true(rereads > 0); /* the best places, read again where the stages stand */
    /* its points CSV, readings again included, reads back in gonio fit's reader */
    char *csv, path[160], err2[GD_ERRLEN];
    size_t len, n_read;
    gd_store *store;
    assert_int_equal(gd_store_open(&store, f->db, err2, sizeof err2), 0);
    assert_int_equal(gd_store_points_csv(store, id, &csv, &len, err2, sizeof err2), 0);
    gd_store_close(store);
    snprintf(path, sizeof path, "%s/adaptive-points.csv", dir);
    FILE *out = fopen(path, "w");
    assert_non_null(out);
    assert_int_equal(fwrite(csv, 1, len, out), len);
    assert_int_equal(fclose(out), 0);
    free(csv);
    fit_obs *obs;
    if (measure_csv_read(path, "T,R", &obs, &n_read, err2, sizeof err2))
        fail_msg("the adaptive scan's points CSV does not read back: %s", err2);
    assert_int_equal(n_read, p.n);
    free(obs);
    /* the check's plan was built beside a round (the worker's, from a
     * round's fit), not after the last point */
    assert_int_equal(q_long(f->db, ahead, id), 1);
    print_message("fixed grid: sigma %.6f +- %.2g on %ld points; adaptive: %.6f +- %.2g on %zu (%zu read again)\n",
                  sigma, sd, fixed_points, a_sigma, a_sd, p.n, rereads);
    gd_plan_free(&p);
}

static void the_caps_stop_an_adaptive_scan(void **state)
{
    lab_fixture *f = *state;
    gd_config *c = &f->cfg;
    char req[1024], err[GD_ERRLEN], extra[128];
    gd_request r;
    adaptive_request(req, sizeof req, "");
    assert_int_equal(gd_request_parse(req, c, &r, err, sizeof err), 0);
    gd_plan coarse;
    assert_int_equal(gd_plan_build(&r, -175, 175, 8, &coarse, err, sizeof err), 0);
    /* max_points: one round of 5, then the cap */
    gd_status st;
    snprintf(extra, sizeof extra, ", \"target_rel_std\": 1e-6, \"max_points\": %zu", coarse.n + 5);
    long id = run_adaptive(f, extra, &st);
    assert_non_null(strstr(st.adaptive.reason, "cap reached: max_points"));
    assert_int_equal(q_long(f->db, "SELECT total FROM scans WHERE id = %ld", id), (long)coarse.n + 5);
    assert_int_equal(st.adaptive.rounds, 1);
    /* max_minutes: about 8 points' time after the coarse pass */
    double minutes = gd_plan_seconds(c, &r, coarse.pts, coarse.n) / 60;
    double cap = minutes + 12.0 / 60;
    snprintf(extra, sizeof extra, ", \"target_rel_std\": 1e-6, \"max_minutes\": %.6f", cap);
    id = run_adaptive(f, extra, &st);
    assert_non_null(strstr(st.adaptive.reason, "cap reached: max_minutes"));
    gd_plan p;
    plan_of(f, id, &p);
    double used = gd_plan_seconds(c, &r, p.pts, p.n) / 60;
    assert_true(used <= cap + 1e-9);
    assert_true(p.n > coarse.n); /* some points did fit in */
    gd_plan_free(&p);
    gd_plan_free(&coarse);
    /* the stop is stored with the scan */
    char ev[512];
    q_text(f->db, ev, "SELECT message FROM events WHERE message LIKE 'cap reached%' ORDER BY id DESC LIMIT 1");
    assert_non_null(strstr(ev, "max_minutes"));
}

static int setup_ring(void **state)
{
    static int k;
    lab_fixture *f = calloc(1, sizeof *f);
    char text[4096], err[GD_ERRLEN];
    snprintf(f->db, sizeof f->db, "%s/ring%d.db", dir, k++);
    /* facets tilted 12 deg on average: a ring no family centred at
     * normal describes (and no table: fit_hybrid is off) */
    config_text_ndf(text, sizeof text, f->db, "auto", "gauss:sigma=4,theta0=12", "");
    if (gd_config_load(&f->cfg, "test.ini", text, err, sizeof err) || gd_daemon_open(&f->d, &f->cfg, err, sizeof err)) {
        print_error("%s\n", err);
        free(f);
        return -1;
    }
    *state = f;
    return 0;
}

static void a_sample_outside_every_family_falls_back_to_the_grid(void **state)
{
    lab_fixture *f = *state;
    gd_status st;
    long id = run_adaptive(f, ", \"target_rel_std\": 1e-3", &st);
    assert_true(st.adaptive.fallback);
    assert_non_null(strstr(st.adaptive.reason, "fallback: the fixed grid near each lobe is measured"));
    /* why it fell back is stored with the scan, a warning */
    char ev[512];
    q_text(f->db, ev, "SELECT level || ' ' || message FROM events WHERE message LIKE 'fallback%' LIMIT 1");
    assert_non_null(strstr(ev, "warning fallback: the model does not describe the data"));
    /* the fallback round is every grid point near a lobe the coarse pass
     * did not have, and nothing was chosen by the model */
    gd_plan p, grid;
    plan_of(f, id, &p);
    char req[1024], err[GD_ERRLEN];
    gd_request r;
    adaptive_request(req, sizeof req, ", \"target_rel_std\": 1e-3");
    assert_int_equal(gd_request_parse(req, &f->cfg, &r, err, sizeof err), 0);
    assert_int_equal(gd_plan_grid(&r, -175, 175, 8, &grid, err, sizeof err), 0);
    size_t near = 0, fallback = 0;
    for (size_t j = 0; j < grid.n; j++)
        near += fabs(grid.pts[j].ts_deg - grid.pts[j].ti_deg) <= 12 + 1e-9;
    for (size_t k = 0; k < p.n; k++) {
        assert_int_not_equal(p.pts[k].why, GD_WHY_ADAPTIVE);
        if (p.pts[k].why == GD_WHY_FALLBACK) {
            fallback++;
            assert_true(fabs(p.pts[k].ts_deg - p.pts[k].ti_deg) <= 12 + 1e-9);
        }
    }
    size_t coarse_near = 0;
    for (size_t k = 0; k < p.n; k++)
        coarse_near += p.pts[k].why == GD_WHY_COARSE && fabs(p.pts[k].ts_deg - p.pts[k].ti_deg) <= 12 + 1e-9;
    assert_int_equal(fallback + coarse_near, near);
    gd_plan_free(&p);
    gd_plan_free(&grid);
}

/* A database of schema 2 (the goniod before adaptive plans; its tables
 * written here as that goniod wrote them) opens migrated: its plan reads
 * as the fixed grid's, round 0, and a resume could measure it. */
static void a_schema_2_plan_reads_as_the_fixed_grid(void **s)
{
    (void)s;
    char db[128], err[GD_ERRLEN];
    snprintf(db, sizeof db, "%s/v2.db", dir);
    static const char v2[] =
             "CREATE TABLE samples (id INTEGER PRIMARY KEY, name TEXT NOT NULL, n REAL NOT NULL,"
             " thickness_mm REAL NOT NULL, absorption REAL NOT NULL, rough TEXT NOT NULL, created TEXT NOT NULL);"
             "CREATE TABLE scans (id INTEGER PRIMARY KEY, sample_id INTEGER NOT NULL REFERENCES samples(id),"
             " request TEXT NOT NULL, state TEXT NOT NULL, reason TEXT, operator TEXT, notes TEXT,"
             " total INTEGER NOT NULL, travel_deg REAL, naive_travel_deg REAL, skipped_blind INTEGER,"
             " skipped_reach INTEGER, created TEXT NOT NULL, started TEXT, finished TEXT);"
             "CREATE TABLE points (id INTEGER PRIMARY KEY, scan_id INTEGER NOT NULL REFERENCES scans(id),"
             " seq INTEGER NOT NULL, incidence REAL NOT NULL, side TEXT NOT NULL, theta_s REAL NOT NULL,"
             " arm REAL NOT NULL, signal REAL NOT NULL, std REAL NOT NULL, dark REAL NOT NULL,"
             " reference REAL NOT NULL, bsdf REAL NOT NULL, bsdf_std REAL NOT NULL, range REAL NOT NULL,"
             " over_range INTEGER NOT NULL, time TEXT NOT NULL, UNIQUE (scan_id, seq));"
             "CREATE TABLE readings (id INTEGER PRIMARY KEY, scan_id INTEGER NOT NULL REFERENCES scans(id),"
             " kind TEXT NOT NULL CHECK (kind IN ('dark', 'reference')), segment INTEGER NOT NULL,"
             " value REAL NOT NULL, std REAL NOT NULL, time TEXT NOT NULL);"
             "CREATE TABLE fits (id INTEGER PRIMARY KEY, scan_id INTEGER NOT NULL REFERENCES scans(id),"
             " model TEXT, params TEXT, rms REAL, status TEXT NOT NULL, message TEXT, result TEXT,"
             " duration_s REAL, time TEXT NOT NULL);"
             "CREATE TABLE curves (id INTEGER PRIMARY KEY, fit_id INTEGER NOT NULL REFERENCES fits(id),"
             " incidence REAL NOT NULL, side TEXT NOT NULL, theta_s REAL NOT NULL, measured REAL NOT NULL,"
             " simulated REAL NOT NULL, std REAL NOT NULL);"
             "CREATE TABLE exports (id INTEGER PRIMARY KEY, fit_id INTEGER NOT NULL REFERENCES fits(id),"
             " format TEXT NOT NULL, dir TEXT NOT NULL, type TEXT NOT NULL, filename TEXT NOT NULL,"
             " content BLOB NOT NULL);"
             "CREATE TABLE events (id INTEGER PRIMARY KEY, scan_id INTEGER, time TEXT NOT NULL,"
             " level TEXT NOT NULL, message TEXT NOT NULL);"
             "CREATE INDEX points_scan ON points(scan_id, seq); CREATE INDEX fits_scan ON fits(scan_id);"
             "CREATE TABLE plan_points (scan_id INTEGER NOT NULL REFERENCES scans(id), seq INTEGER NOT NULL,"
             " incidence REAL NOT NULL, side TEXT NOT NULL, theta_s REAL NOT NULL, arm REAL NOT NULL,"
             " PRIMARY KEY (scan_id, seq));"
             "INSERT INTO samples VALUES (1, 'old', 1.5, 2, 0, 'back', 'x');"
             "INSERT INTO scans (id, sample_id, request, state, total, created) VALUES (1, 1, '{}', 'interrupted', 2,"
             " 'x');"
             "INSERT INTO plan_points VALUES (1, 0, 30, 'T', 10, 20), (1, 1, 30, 'R', 40, -110);"
             "PRAGMA application_id = 1196312911; PRAGMA user_version = 2;";
    sqlite3 *raw;
    assert_int_equal(sqlite3_open(db, &raw), SQLITE_OK);
    assert_int_equal(sqlite3_exec(raw, v2, NULL, NULL, NULL), SQLITE_OK);
    sqlite3_close(raw);
    gd_store *st;
    gd_plan p;
    assert_int_equal(gd_store_open(&st, db, err, sizeof err), 0);
    assert_int_equal(gd_store_version(st), GD_STORE_VERSION);
    assert_int_equal(gd_store_plan(st, 1, &p, err, sizeof err), 0);
    assert_int_equal(p.n, 2);
    for (size_t i = 0; i < 2; i++)
        assert_true(p.pts[i].why == GD_WHY_GRID && p.pts[i].round == 0 && p.pts[i].gain == 0);
    assert_true(p.pts[1].side == SIM_SIDE_R && p.pts[1].ts_deg == 40 && p.pts[1].arm_deg == -110);
    gd_plan_free(&p);
    /* and it grows like a new one */
    gd_point more = {30, 50, -100, SIM_SIDE_R, GD_WHY_ADAPTIVE, 1, 0.25};
    assert_int_equal(gd_store_plan_grow(st, 1, &more, 1, 2, err, sizeof err), 0);
    assert_int_equal(gd_store_plan_grow(st, 1, &more, 1, 2, err, sizeof err), -1); /* seq 2 is planned */
    assert_int_equal(gd_store_plan(st, 1, &p, err, sizeof err), 0);
    assert_int_equal(p.n, 3);
    assert_true(p.pts[2].why == GD_WHY_ADAPTIVE && p.pts[2].round == 1 && p.pts[2].gain == 0.25);
    gd_plan_free(&p);
    gd_store_close(st);
    assert_int_equal(q_long(db, "SELECT total FROM scans WHERE id = 1"), 3);
}

/* ---- kill and resume ---- */

static long rows(const char *db, const char *sql)
{
    return access(db, F_OK) == 0 && q_long(db, "SELECT count(*) FROM sqlite_master WHERE name = 'plan_points'") == 1
               ? q_long(db, "%s", sql)
               : -1;
}

/* The step of scan 1 on plan[0..upto) with the points before measured
 * read, as goniod makes it. */
static void step_on(const char *db, const gd_config *c, const gd_request *r, const gd_plan *all, size_t upto,
                    size_t measured, gd_adaptive_step *step)
{
    char err[GD_ERRLEN];
    gd_store *s;
    fit_obs *obs;
    size_t n_obs;
    assert_int_equal(gd_store_open(&s, db, err, sizeof err), 0);
    assert_int_equal(gd_store_observations(s, 1, (long)measured, &obs, &n_obs, err, sizeof err), 0);
    gd_store_close(s);
    gd_plan before = {.pts = all->pts, .n = upto};
    if (gd_adaptive_next(c, r, &before, measured, obs, n_obs, -175, 175, 8, NULL, step, err, sizeof err))
        fail_msg("gd_adaptive_next: %s", err);
    free(obs);
}

/* Recompute round k of scan 1 from the points stored before it and
 * compare with the stored round, bit for bit. Returns its size. A round
 * after the first was chosen while the one before it was measured (on the
 * points before that one), unless that one is the fallback or the choice
 * ahead was pending (then on every point before it). */
static size_t same_choice(const char *db, const gd_config *c, const gd_request *r, const gd_plan *all, int k,
                          int *chosen_ahead)
{
    size_t first = 0, n = 0, prev = 0;
    while (first < all->n && all->pts[first].round < k)
        first++;
    while (first + n < all->n && all->pts[first + n].round == k)
        n++;
    while (prev < first && all->pts[prev].round < k - 1)
        prev++;
    gd_adaptive_step step;
    int ahead = k >= 2 && all->pts[prev].why != GD_WHY_FALLBACK;
    step_on(db, c, r, all, first, ahead ? prev : first, &step);
    if (ahead && step.pending) {
        gd_adaptive_step_free(&step);
        step_on(db, c, r, all, first, first, &step);
        ahead = 0;
    }
    *chosen_ahead += ahead;
    assert_false(step.pending);
    if (n == 0) { /* after the last round: the stop */
        if (!step.stop)
            fail_msg("no stop after the last round: %s (%zu points)", step.reason, step.n);
        char ev[512];
        q_text(db, ev, "SELECT message FROM events WHERE scan_id = 1 ORDER BY id DESC LIMIT 1");
        assert_string_equal(ev, step.reason);
    } else {
        if (step.stop)
            fail_msg("round %d: a stop where the scan chose %zu points: %s", k, n, step.reason);
        assert_int_equal(step.n, n);
        for (size_t i = 0; i < n; i++)
            assert_true(same_planned(&step.pts[i], &all->pts[first + i]));
    }
    gd_adaptive_step_free(&step);
    return n;
}

static void a_killed_adaptive_scan_resumes_choosing_as_before(void **s)
{
    (void)s;
    const char *goniod = goniod_bin();
    char cfg[128], req_path[128], db[128], text[4096], req[1024], err[GD_ERRLEN];
    snprintf(cfg, sizeof cfg, "%s/adapt.ini", dir);
    snprintf(db, sizeof db, "%s/adapt.db", dir);
    config_text(text, sizeof text, db, "gauss", "");
    write_text(cfg, text);
    gd_config c;
    assert_int_equal(gd_config_load(&c, cfg, text, err, sizeof err), 0);
    /* never met: three rounds of 12, then the cap */
    gd_request r;
    adaptive_request(req, sizeof req, "");
    assert_int_equal(gd_request_parse(req, &c, &r, err, sizeof err), 0);
    gd_plan coarse;
    assert_int_equal(gd_plan_build(&r, -175, 175, 8, &coarse, err, sizeof err), 0);
    char extra[128];
    snprintf(extra, sizeof extra, ", \"target_rel_std\": 1e-6, \"max_points\": %zu", coarse.n + 3 * GD_ADAPTIVE_ROUND);
    adaptive_request(req, sizeof req, extra);
    assert_int_equal(gd_request_parse(req, &c, &r, err, sizeof err), 0);
    snprintf(req_path, sizeof req_path, "%s/adapt.json", dir);
    write_text(req_path, req);
    const char *run[] = {goniod, "-c", cfg, "--scan", req_path, NULL};
    pid_t pid = spawn(run);
    /* kill inside round 1: some of its points stored, not all */
    double end = drv_now() + 300;
    long first1 = -1;
    while (drv_now() < end) {
        if (first1 < 0 && rows(db, "SELECT count(*) FROM plan_points WHERE round = 1") > 0)
            first1 = q_long(db, "SELECT min(seq) FROM plan_points WHERE round = 1");
        if (first1 >= 0 && q_long(db, "SELECT count(*) FROM points WHERE seq >= %ld", first1) >= 3)
            break;
        drv_sleep(0.005);
    }
    kill(pid, SIGKILL);
    assert_int_equal(finish(pid, 10), 128 + SIGKILL);
    assert_true(first1 >= 0);
    gd_plan killed;
    {
        gd_store *st;
        assert_int_equal(gd_store_open(&st, db, err, sizeof err), 0);
        assert_int_equal(gd_store_plan(st, 1, &killed, err, sizeof err), 0);
        gd_store_close(st);
    }
    long stored = q_long(db, "SELECT count(*) FROM points");
    assert_true(stored > first1 && stored < (long)killed.n); /* the kill was inside round 1 */
    const char *resume[] = {goniod, "-c", cfg, "--resume", "1", "--exit-when-idle", NULL};
    assert_int_equal(finish(spawn(resume), 900), 0);
    char state[512];
    q_text(db, state, "SELECT state FROM scans WHERE id = 1");
    assert_string_equal(state, "done");
    gd_plan all;
    {
        gd_store *st;
        assert_int_equal(gd_store_open(&st, db, err, sizeof err), 0);
        assert_int_equal(gd_store_plan(st, 1, &all, err, sizeof err), 0);
        gd_store_close(st);
    }
    /* what was planned before the kill stays, in order */
    assert_true(all.n >= killed.n);
    for (size_t i = 0; i < killed.n; i++)
        assert_true(same_planned(&all.pts[i], &killed.pts[i]));
    assert_int_equal((long)all.n, (long)coarse.n + 3 * GD_ADAPTIVE_ROUND);
    /* the rounds the resumed goniod chose are the choice from the points
     * stored before each, and so is the one the killed goniod chose */
    int ahead = 0;
    for (int k = 1; k <= 3; k++)
        assert_int_equal(same_choice(db, &c, &r, &all, k, &ahead), GD_ADAPTIVE_ROUND);
    same_choice(db, &c, &r, &all, 4, &ahead);
    assert_true(ahead >= 1); /* some choice was made while a round was measured: resumed alike */
    print_message("killed with %ld of %zu points stored (round 1 from seq %ld), resumed to %zu\n", stored, killed.n,
                  first1, all.n);
    gd_plan_free(&killed);
    gd_plan_free(&all);
    gd_plan_free(&coarse);
    gd_config_free(&c);
}

int main(void)
{
    if (td_make(dir, sizeof dir, "goniod-adaptive"))
        return 1;
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(bad_adaptive_requests_name_the_field),
        cmocka_unit_test(the_adaptive_request_round_trips),
        cmocka_unit_test(a_point_costs_its_readings_and_the_longer_move),
        cmocka_unit_test(the_coarse_pass_spans_each_lobe_and_its_wings),
        cmocka_unit_test(a_schema_2_plan_reads_as_the_fixed_grid),
        cmocka_unit_test_setup_teardown(an_adaptive_scan_meets_its_target_in_fewer_points, setup_fit_checked,
                                        teardown),
        cmocka_unit_test_setup_teardown(the_caps_stop_an_adaptive_scan, setup_fit, teardown),
        cmocka_unit_test_setup_teardown(a_sample_outside_every_family_falls_back_to_the_grid, setup_ring, teardown),
        cmocka_unit_test(a_killed_adaptive_scan_resumes_choosing_as_before),
    };
    int rc = cmocka_run_group_tests(tests, NULL, NULL);
    td_remove(dir);
    return rc;
}
