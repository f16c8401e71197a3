/* test_service.c - goniod as a service, where it meets what it did not
 * make: a second goniod on the same state directory, a config changed
 * between a kill and a resume, a disk that fills during the fit, a restart
 * that leaves a scan interrupted or fitting, a database that is not ours
 * or is newer, config files with the mistakes people make, and the mock
 * detector's noise across restarts. */
#include <pthread.h>
#include <sqlite3.h>
#include <stdatomic.h>
#include <sys/resource.h>
#include <sys/stat.h>

#include "daemonutil.h"
#include "tmpdir.h"
#include "http.h"
#include "mock/stage_peer.h"

static void reopen(lab_fixture *f)
{
    char err[GD_ERRLEN];
    if (gd_daemon_open(&f->d, &f->cfg, err, sizeof err))
        fail_msg("reopen: %s", err);
}

/* A scan started and stopped (goniod's stop) after n points. */
static long interrupted_after(lab_fixture *f, long n)
{
    char err[GD_ERRLEN];
    long id;
    assert_int_equal(gd_scan_start(f->d, request, &id, err, sizeof err), GD_OK);
    wait_for(f->d, "measuring", n, 120);
    assert_int_equal(gd_daemon_close(f->d, 60), 0);
    f->d = NULL;
    return id;
}

/* ---- one goniod per state directory ---- */

static void a_second_daemon_on_the_database_is_refused(void **state)
{
    lab_fixture *f = *state;
    gd_daemon *second;
    char err[GD_ERRLEN], want[64];
    assert_int_equal(gd_daemon_open(&second, &f->cfg, err, sizeof err), -1);
    print_message("second open: %s\n", err);
    snprintf(want, sizeof want, "(pid %ld)", (long)getpid());
    assert_non_null(strstr(err, want));
    assert_non_null(strstr(err, "one goniod per state directory"));
}

static void a_second_goniod_exits_naming_the_first_and_leaves_its_scan(void **s)
{
    (void)s;
    const char *goniod = goniod_bin();
    char cfg[128], db[128], req[128], log[160], text[4096], want[64], state[512];
    lab_files("twice", cfg, db);
    snprintf(req, sizeof req, "%s/twice.json", dir);
    write_text(req, request);
    const char *first[] = {goniod, "-c", cfg, "--scan", req, NULL};
    pid_t a = spawn(first);
    assert_true(points_when(db, 3, 120) >= 3);
    snprintf(log, sizeof log, "%s/twice.log", dir);
    pid_t b = fork();
    if (b == 0) {
        freopen(log, "w", stderr);
        execl(goniod, goniod, "-c", cfg, "--resume", "1", (char *)NULL);
        _exit(127);
    }
    assert_int_equal(finish(b, 30), 1);
    FILE *lf = fopen(log, "r");
    assert_non_null(lf);
    size_t got = fread(text, 1, sizeof text - 1, lf);
    text[got] = '\0';
    fclose(lf);
    print_message("second goniod: %s", text);
    snprintf(want, sizeof want, "another goniod (pid %ld)", (long)a);
    assert_non_null(strstr(text, want));
    /* the first's scan was not touched: still measuring, still growing */
    q_text(db, state, "SELECT state FROM scans WHERE id = 1");
    assert_string_equal(state, "measuring");
    long had = q_long(db, "SELECT count(*) FROM points");
    assert_true(points_when(db, had + 2, 60) >= had + 2);
    assert_int_equal(q_long(db, "SELECT count(*) FROM events WHERE message LIKE '%%interrupted%%'"), 0);
    kill(a, SIGTERM);
    assert_int_equal(finish(a, 60), 0);
}

/* ---- a scan keeps its plan ---- */

static void a_resume_measures_the_stored_plan_whatever_the_config_says(void **state)
{
    lab_fixture *f = *state;
    char err[GD_ERRLEN];
    long id = interrupted_after(f, 10);
    long total = q_long(f->db, "SELECT total FROM scans WHERE id = %ld", id);
    assert_int_equal(q_long(f->db, "SELECT count(*) FROM plan_points WHERE scan_id = %ld", id), total);
    f->cfg.blind_zone_deg = 30; /* the config changed between the stop and the resume */
    reopen(f);
    assert_int_equal(gd_scan_resume(f->d, id, err, sizeof err), GD_OK);
    assert_int_equal(gd_daemon_wait_idle(f->d, 600), 0);
    char text[512];
    q_text(f->db, text, "SELECT state FROM scans WHERE id = 1");
    assert_string_equal(text, "done");
    assert_int_equal(q_long(f->db, "SELECT count(*) FROM points WHERE scan_id = %ld", id), total);
    /* every planned point measured, at its planned geometry */
    assert_int_equal(q_long(f->db,
                            "SELECT count(*) FROM plan_points p JOIN points q ON q.scan_id = p.scan_id AND q.seq = p.seq"
                            " AND q.side = p.side AND q.incidence = p.incidence AND q.theta_s = p.theta_s"
                            " AND q.arm = p.arm WHERE p.scan_id = %ld",
                            id),
                     total);
    /* the stored plan had points today's blind zone would leave out */
    assert_true(q_long(f->db, "SELECT count(*) FROM points WHERE abs(arm) > 150") > 0);
}

/* ---- a fit that could not be stored is not lost ---- */

static void a_fit_the_disk_could_not_take_stays_to_be_fitted(void **state)
{
    lab_fixture *f = *state;
    char err[GD_ERRLEN], text[512];
    long id;
    assert_int_equal(gd_scan_start(f->d, request, &id, err, sizeof err), GD_OK);
    wait_for(f->d, "fitting", 0, 300);
    /* the disk is full: no file of ours may grow past 32 KiB (the fit's
     * transaction of curves and six files needs far more) */
    struct rlimit old, full = {32768, 32768};
    signal(SIGXFSZ, SIG_IGN);
    getrlimit(RLIMIT_FSIZE, &old);
    full.rlim_max = old.rlim_max;
    assert_int_equal(setrlimit(RLIMIT_FSIZE, &full), 0);
    double end = drv_now() + 300;
    gd_status st;
    do {
        drv_sleep(0.05);
        gd_status_get(f->d, &st);
    } while ((st.fitting || st.fit_state != GD_FIT_FAILED) && drv_now() < end);
    assert_int_equal(setrlimit(RLIMIT_FSIZE, &old), 0);
    print_message("with the disk full: scan %s, fit %s, %s\n", gd_scan_state_name(st.scan_state),
                  gd_fit_state_name(st.fit_state), st.last_error);
    assert_string_equal(gd_fit_state_name(st.fit_state), "failed");
    assert_string_equal(gd_scan_state_name(st.scan_state), "fitting");
    assert_non_null(strstr(st.last_error, "not stored"));
    q_text(f->db, text, "SELECT state FROM scans WHERE id = 1");
    assert_string_equal(text, "fitting");
    assert_int_equal(q_long(f->db, "SELECT count(*) FROM fits"), 0);
    /* room again: asked for, it is fitted (with another model, too) */
    assert_int_equal(gd_scan_fit(f->d, id, "cauchy", "off", err, sizeof err), GD_OK);
    assert_int_equal(gd_daemon_wait_idle(f->d, 600), 0);
    q_text(f->db, text, "SELECT state FROM scans WHERE id = 1");
    assert_string_equal(text, "done");
    q_text(f->db, text, "SELECT model FROM fits WHERE scan_id = 1");
    assert_string_equal(text, "cauchy");
    assert_int_equal(q_long(f->db, "SELECT count(*) FROM exports"), 6);
    /* a done scan is fitted again on request; one measuring is not */
    assert_int_equal(gd_scan_fit(f->d, id, "gauss", NULL, err, sizeof err), GD_OK);
    assert_int_equal(gd_scan_fit(f->d, id, NULL, NULL, err, sizeof err), GD_ESTATE); /* one at a time */
    assert_int_equal(gd_daemon_wait_idle(f->d, 600), 0);
    assert_int_equal(q_long(f->db, "SELECT count(*) FROM fits WHERE scan_id = 1"), 2);
    q_text(f->db, text, "SELECT model FROM fits WHERE scan_id = 1 ORDER BY id DESC LIMIT 1");
    assert_string_equal(text, "gauss");
    assert_int_equal(gd_scan_fit(f->d, id, "spline", NULL, err, sizeof err), GD_EINVAL);
    assert_int_equal(gd_scan_fit(f->d, id, "off", NULL, err, sizeof err), GD_EINVAL);
    assert_int_equal(gd_scan_fit(f->d, 99, NULL, NULL, err, sizeof err), GD_ENOENT);
    assert_int_equal(gd_scan_start(f->d, request, &id, err, sizeof err), GD_OK);
    wait_for(f->d, "measuring", 1, 120);
    assert_int_equal(gd_scan_fit(f->d, id, NULL, NULL, err, sizeof err), GD_ESTATE);
    assert_non_null(strstr(err, "measuring"));
    assert_int_equal(gd_scan_abort(f->d, id, err, sizeof err), GD_OK);
}

/* ---- nothing stranded is invisible ---- */

static void a_restart_shows_the_scan_it_left(void **state)
{
    lab_fixture *f = *state;
    long id = interrupted_after(f, 5);
    long kept = q_long(f->db, "SELECT count(*) FROM points");
    reopen(f);
    gd_status st;
    gd_status_get(f->d, &st);
    assert_int_equal(st.scan_id, id);
    assert_string_equal(gd_scan_state_name(st.scan_state), "interrupted");
    assert_int_equal(st.done, kept);
    assert_int_equal(st.total, q_long(f->db, "SELECT total FROM scans WHERE id = %ld", id));
    assert_false(st.scanning);
}

static void a_restart_during_a_fit_shows_it_fitting(void **state)
{
    lab_fixture *f = *state;
    char err[GD_ERRLEN];
    long id;
    assert_int_equal(gd_scan_start(f->d, request, &id, err, sizeof err), GD_OK);
    wait_for(f->d, "fitting", 0, 300);
    assert_int_equal(gd_daemon_close(f->d, 60), 0);
    reopen(f);
    gd_status st;
    gd_status_get(f->d, &st);
    assert_int_equal(st.scan_id, id);
    assert_string_equal(gd_scan_state_name(st.scan_state), "fitting");
    assert_int_equal(st.fit_scan_id, id);
    assert_true(st.fitting);
    assert_int_equal(gd_daemon_wait_idle(f->d, 600), 0);
    gd_status_get(f->d, &st);
    assert_string_equal(gd_scan_state_name(st.scan_state), "done");
}

/* --resume of a scan left fitting fits it; --exit-when-idle says how the
 * scan ended; --scan with --resume is refused. */
static void goniod_resume_and_exit_status_say_what_happened(void **state)
{
    lab_fixture *f = *state;
    const char *goniod = goniod_bin();
    char err[GD_ERRLEN], cfg[128], text[4096], state_text[512];
    long id;
    assert_int_equal(gd_scan_start(f->d, request, &id, err, sizeof err), GD_OK);
    wait_for(f->d, "fitting", 0, 300);
    assert_int_equal(gd_daemon_close(f->d, 60), 0); /* the fit cancelled: left fitting */
    f->d = NULL;
    snprintf(cfg, sizeof cfg, "%s/resume-fitting.ini", dir);
    config_text(text, sizeof text, f->db, "gauss", "");
    write_text(cfg, text);
    const char *resume[] = {goniod, "-c", cfg, "--resume", "1", "--exit-when-idle", NULL};
    assert_int_equal(finish(spawn(resume), 600), 0);
    q_text(f->db, state_text, "SELECT state FROM scans WHERE id = 1");
    assert_string_equal(state_text, "done");
    q_text(f->db, state_text, "SELECT status FROM fits WHERE scan_id = 1");
    assert_string_equal(state_text, "converged");
    assert_int_equal(finish(spawn(resume), 60), 0); /* done: nothing to resume, not an error */
    /* a scan that fails: exit 1 */
    char req[128];
    snprintf(req, sizeof req, "%s/fails.json", dir);
    write_text(req, request);
    snprintf(cfg, sizeof cfg, "%s/fails.ini", dir);
    char db[128];
    snprintf(db, sizeof db, "%s/fails.db", dir);
    config_text(text, sizeof text, db, "off", "fault = unplug\nunplug_after = 20");
    write_text(cfg, text);
    const char *failing[] = {goniod, "-c", cfg, "--scan", req, "--exit-when-idle", NULL};
    assert_int_equal(finish(spawn(failing), 300), 1);
    q_text(db, state_text, "SELECT state FROM scans WHERE id = 1");
    assert_string_equal(state_text, "failed");
    const char *both[] = {goniod, "-c", cfg, "--scan", req, "--resume", "1", NULL};
    assert_int_equal(finish(spawn(both), 30), 2);
}

/* ---- the store refuses what is not its own, untouched ---- */

static char *file_bytes(const char *path, size_t *n)
{
    FILE *fp = fopen(path, "rb");
    assert_non_null(fp);
    fseek(fp, 0, SEEK_END);
    *n = (size_t)ftell(fp);
    rewind(fp);
    char *b = malloc(*n + 1);
    assert_non_null(b);
    assert_int_equal(fread(b, 1, *n, fp), *n);
    fclose(fp);
    return b;
}

static void raw_sql(const char *path, const char *sql)
{
    sqlite3 *db;
    assert_int_equal(sqlite3_open(path, &db), SQLITE_OK);
    char *msg = NULL;
    if (sqlite3_exec(db, sql, NULL, NULL, &msg) != SQLITE_OK)
        fail_msg("%s: %s", sql, msg);
    sqlite3_close(db);
}

/* Open must fail with want, and leave the file's bytes as they were. */
static void refused_untouched(const char *path, const char *want)
{
    size_t n0, n1;
    char *before = file_bytes(path, &n0), err[GD_ERRLEN];
    gd_store *s;
    assert_int_equal(gd_store_open(&s, path, err, sizeof err), -1);
    print_message("%s\n", err);
    assert_non_null(strstr(err, want));
    char *after = file_bytes(path, &n1);
    assert_int_equal(n0, n1);
    assert_memory_equal(before, after, n0);
    free(before);
    free(after);
}

static void the_store_refuses_a_foreign_or_newer_database_untouched(void **s)
{
    (void)s;
    char path[128], err[GD_ERRLEN];
    snprintf(path, sizeof path, "%s/foreign.db", dir);
    raw_sql(path, "CREATE TABLE inventory (item TEXT, count INTEGER); INSERT INTO inventory VALUES ('lens', 3);");
    refused_untouched(path, "not a goniolab database");
    snprintf(path, sizeof path, "%s/other-app.db", dir);
    raw_sql(path, "PRAGMA application_id = 1234;");
    refused_untouched(path, "application_id");
    /* ours, from a newer goniod */
    snprintf(path, sizeof path, "%s/newer.db", dir);
    gd_store *st;
    assert_int_equal(gd_store_open(&st, path, err, sizeof err), 0);
    assert_int_equal(gd_store_version(st), GD_STORE_VERSION);
    gd_store_close(st);
    raw_sql(path, "PRAGMA journal_mode = DELETE; PRAGMA user_version = 99;");
    refused_untouched(path, "newer than this goniod");
}

/* A new database opened by two at once (a goniod creating it while a
 * second opener, another goniod or a tool, opens it): both see it as
 * goniolab's. The owner check once read the version before the creation
 * committed and the tables after, and refused the new file as foreign. */
struct opener {
    const char *path;
    atomic_int done;
    char err[GD_ERRLEN];
    int rc;
};

static void *open_once(void *vp)
{
    struct opener *o = vp;
    gd_store *s;
    o->rc = gd_store_open(&s, o->path, o->err, sizeof o->err);
    if (o->rc == 0)
        gd_store_close(s);
    atomic_store(&o->done, 1);
    return NULL;
}

static void a_new_database_opened_by_two_at_once_is_ours_to_both(void **s)
{
    (void)s;
    int rounds = getenv("GONIO_TEST_LIGHT") && *getenv("GONIO_TEST_LIGHT") ? 10 : 40, refused = 0;
    for (int k = 0; k < rounds; k++) {
        char path[160], err[GD_ERRLEN] = "";
        snprintf(path, sizeof path, "%s/race-%d.db", dir, k);
        struct opener o = {.path = path};
        pthread_t t;
        assert_int_equal(pthread_create(&t, NULL, open_once, &o), 0);
        while (!atomic_load(&o.done)) { /* open again and again while the other creates it */
            gd_store *st;
            if (gd_store_open(&st, path, err, sizeof err) == 0)
                gd_store_close(st);
            else {
                refused++;
                print_message("round %d: %s\n", k, err);
                break;
            }
        }
        pthread_join(t, NULL);
        if (o.rc)
            print_message("round %d, the creator: %s\n", k, o.err);
        refused += o.rc != 0;
    }
    assert_int_equal(refused, 0);
}

/* ---- the config check is the start's check ---- */

static void configs_with_the_usual_mistakes_are_named(void **s)
{
    (void)s;
    char base[4096], text[8192], err[GD_ERRLEN];
    config_text(base, sizeof base, "x.db", "off", "");
    struct {
        const char *prefix, *suffix, *want;
    } bad[] = {
        {"[http]\naddress = localhost\n", "", "test.ini:2: address = 'localhost' is not an IPv4 or IPv6 address"},
        {"[daemon]\nlog_level = 1\nlog_level = 3\n", "", "test.ini:3: duplicate key 'log_level' in [daemon] (first set at line 2)"},
        {"", "[stage.sample]\nspeed = 7\n", "duplicate key 'speed' in [stage.sample] (first set at test.ini:"},
        {"", "[io]\ndriver = mock\n", "duplicate key 'driver' in [io]"},
        {"[daemon]\n\xEF\xBB\xBF", "", "test.ini:2: a byte-order mark inside the file"},
        {"\xFF\xFE[\0d\0", "", "test.ini:1: the file is UTF-16"},
        {"[daemon]\nfit_model = aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa\n", "", "test.ini:2: fit_model = 'aaaaaaaaaaaaaaaaaaaa...' is 41 characters long, at most 15"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        snprintf(text, sizeof text, "%s%s%s", bad[i].prefix, base, bad[i].suffix);
        gd_config c;
        assert_int_equal(gd_config_load(&c, "test.ini", text, err, sizeof err), -1);
        if (!strstr(err, bad[i].want))
            fail_msg("config %zu: '%s' lacks '%s'", i, err, bad[i].want);
    }
    /* a line longer than the parser takes is said to be that */
    char lng[400];
    memset(lng, 'x', sizeof lng - 1);
    lng[sizeof lng - 1] = '\0';
    snprintf(text, sizeof text, "[daemon]\nnotes = %s\n%s", lng, base);
    gd_config c;
    assert_int_equal(gd_config_load(&c, "test.ini", text, err, sizeof err), -1);
    assert_non_null(strstr(err, "test.ini:2: the line is longer than"));
    /* a directory given as the config file */
    assert_int_equal(gd_config_load(&c, dir, NULL, err, sizeof err), -1);
    assert_non_null(strstr(err, "is a directory, not a config file"));
}

/* goniod --check refuses what the start would: a token file that is a
 * directory or readable by others, a database that is a directory,
 * relative to --state-dir as the start takes them. */
static void goniod_check_refuses_what_the_start_refuses(void **s)
{
    (void)s;
    const char *goniod = goniod_bin();
    char cfg[128], sd[128], path[192], text[4096];
    snprintf(sd, sizeof sd, "%s/state", dir);
    assert_int_equal(mkdir(sd, 0750), 0);
    snprintf(cfg, sizeof cfg, "%s/check.ini", dir);
    config_text(text, sizeof text, "check.db", "off", "");
    /* the test config names an absolute token file: make it relative */
    char *t = strstr(text, "token_file = ");
    assert_non_null(t);
    char rest[4096];
    snprintf(rest, sizeof rest, "%s", strchr(t, '\n'));
    snprintf(t, sizeof text - (size_t)(t - text), "token_file = tok%s", rest);
    write_text(cfg, text);
    const char *check[] = {goniod, "-c", cfg, "--state-dir", sd, "--check", NULL};
    assert_int_equal(finish(spawn(check), 30), 0); /* nothing there yet: the start would create it */
    snprintf(path, sizeof path, "%s/tok", sd);
    assert_int_equal(mkdir(path, 0700), 0);
    assert_int_equal(finish(spawn(check), 30), 2);
    const char *start[] = {goniod, "-c", cfg, "--state-dir", sd, "--exit-when-idle", NULL};
    assert_int_equal(finish(spawn(start), 30), 2); /* and the start, before opening anything */
    rmdir(path);
    write_text(path, "0123456789abcdef0123456789abcdef\n");
    chmod(path, 0644);
    assert_int_equal(finish(spawn(check), 30), 2);
    chmod(path, 0600);
    assert_int_equal(finish(spawn(check), 30), 0);
    snprintf(path, sizeof path, "%s/check.db", sd);
    assert_int_equal(mkdir(path, 0700), 0);
    assert_int_equal(finish(spawn(check), 30), 2);
}

/* ---- the mock detector's noise across restarts ---- */

static void a_resumed_segment_reads_new_noise(void **state)
{
    lab_fixture *f = *state;
    char err[GD_ERRLEN], a[512], b[512];
    long id = interrupted_after(f, 5);
    reopen(f);
    assert_int_equal(gd_scan_resume(f->d, id, err, sizeof err), GD_OK);
    assert_int_equal(gd_daemon_wait_idle(f->d, 600), 0);
    q_text(f->db, a, "SELECT printf('%.17g %.17g', value, std) FROM readings WHERE kind = 'dark' AND segment = 1");
    q_text(f->db, b, "SELECT printf('%.17g %.17g', value, std) FROM readings WHERE kind = 'dark' AND segment = 2");
    print_message("dark of segment 1: %s, of segment 2: %s\n", a, b);
    assert_true(a[0] && b[0]);
    assert_string_not_equal(a, b);
    /* and the same scan and segment read the same noise in a fresh lab */
    lab_fixture *g = NULL;
    assert_int_equal(open_lab((void **)&g, "off", ""), 0);
    long id2;
    assert_int_equal(gd_scan_start(g->d, request, &id2, err, sizeof err), GD_OK);
    assert_int_equal(id2, id);
    wait_for(g->d, "measuring", 1, 120);
    assert_int_equal(gd_scan_abort(g->d, id2, err, sizeof err), GD_OK);
    assert_int_equal(gd_daemon_wait_idle(g->d, 600), 0);
    q_text(g->db, b, "SELECT printf('%.17g %.17g', value, std) FROM readings WHERE kind = 'dark' AND segment = 1");
    assert_string_equal(a, b);
    assert_int_equal(gd_daemon_close(g->d, 60), 0);
    gd_config_free(&g->cfg);
    free(g);
}

/* ---- stages as real controllers behave ---- */

static void scan_to_the_end(gd_daemon *d, const char *what)
{
    char err[GD_ERRLEN];
    long id;
    assert_int_equal(gd_scan_start(d, request, &id, err, sizeof err), GD_OK);
    assert_int_equal(gd_daemon_wait_idle(d, 600), 0);
    gd_status st;
    gd_status_get(d, &st);
    print_message("%s: scan %s, %ld of %ld points, %s\n", what, gd_scan_state_name(st.scan_state), st.done, st.total,
                  st.reason);
    assert_string_equal(gd_scan_state_name(st.scan_state), "done");
    assert_int_equal(st.done, st.total);
}

/* Mock stages whose status lags their motion by 20 ms, left at 12.32 and
 * -33 deg: the status shows those angles before any homing, and a whole
 * scan completes. */
static void a_scan_completes_on_mock_stages_whose_status_lags(void **s)
{
    (void)s;
    lab_fixture f = {0};
    char text[8192], base[4096], err[GD_ERRLEN];
    snprintf(f.db, sizeof f.db, "%s/lag-mock.db", dir);
    config_text(base, sizeof base, f.db, "off", "");
    snprintf(text, sizeof text,
             "%s[stage.sample]\nstatus_lag_s = 0.02\nstart_deg = 12.32\n"
             "[stage.detector]\nstatus_lag_s = 0.02\nstart_deg = -33\n",
             base);
    if (gd_config_load(&f.cfg, "lag.ini", text, err, sizeof err) || gd_daemon_open(&f.d, &f.cfg, err, sizeof err))
        fail_msg("%s", err);
    gd_status st;
    double end = drv_now() + 10;
    do {
        drv_sleep(0.05);
        gd_status_get(f.d, &st);
    } while (!st.angles_known && drv_now() < end);
    print_message("before homing the status reads %.2f and %.2f deg\n", st.incidence_deg, st.arm_deg);
    assert_true(st.angles_known);
    assert_true(fabs(st.incidence_deg - 12.32) < 1e-9 && fabs(st.arm_deg + 33) < 1e-9);
    scan_to_the_end(f.d, "mock stages, status lag 20 ms");
    assert_int_equal(gd_daemon_close(f.d, 60), 0);
    gd_config_free(&f.cfg);
}

/* Both stages on Modbus TCP controllers (the mock controller written from
 * the README's map) whose status lags by 20 ms; the sample stage's first
 * reply comes late, so the driver retries: the scan completes, the retry
 * is counted, and the status says which parts are mocks. */
static void a_scan_completes_on_modbus_stages_whose_status_lags(void **s)
{
    (void)s;
    mock_stage_peer ps, pa;
    mock_stage_faults f = {.time_scale = 50, .status_lag_ms = 20};
    assert_int_equal(mock_stage_peer_start(&pa, &f), 0);
    f.delay_ms = 400; /* above the driver's 0.25 s timeout, once */
    f.delay_count = 1;
    assert_int_equal(mock_stage_peer_start(&ps, &f), 0);
    char text[8192], base[4096], err[GD_ERRLEN], db[128];
    snprintf(db, sizeof db, "%s/lag-modbus.db", dir);
    config_text(base, sizeof base, db, "off", "");
    char *det = strstr(base, "[detector]"); /* keep the rest of the test lab, replace its stages */
    assert_non_null(det);
    static const char stage[] = "driver = modbus\ntransport = tcp\nport = %d\ntimeout_s = 0.25\nretries = 2\n"
                                "speed = 20000\naccel = 200000\ndecel = 200000\nsettle_s = 0\npoll_s = 0.002\n"
                                "start_timeout_s = 0.3\n";
    char s1[512], s2[512];
    snprintf(s1, sizeof s1, stage, ps.port);
    snprintf(s2, sizeof s2, stage, pa.port);
    char *stages = strstr(base, "[stage.sample]");
    assert_non_null(stages);
    snprintf(text, sizeof text, "%.*s[stage.sample]\n%s[stage.detector]\n%smin_deg = -175\nmax_deg = 175\n%s",
             (int)(stages - base), base, s1, s2, det);
    gd_config c;
    gd_daemon *d;
    if (gd_config_load(&c, "modbus.ini", text, err, sizeof err) || gd_daemon_open(&d, &c, err, sizeof err))
        fail_msg("%s", err);
    gd_status st;
    gd_status_get(d, &st);
    assert_false(st.part_mock[GD_PART_SAMPLE]);
    assert_false(st.part_mock[GD_PART_ARM]);
    assert_true(st.part_mock[GD_PART_DETECTOR]);
    assert_true(st.part_mock[GD_PART_IO]);
    scan_to_the_end(d, "modbus stages, status lag 20 ms");
    gd_status_get(d, &st);
    print_message("driver retries: stage %ld\n", st.driver_retries[GD_ERR_STAGE]);
    assert_true(st.driver_retries[GD_ERR_STAGE] >= 1);
    assert_int_equal(gd_daemon_close(d, 60), 0);
    gd_config_free(&c);
    mock_stage_peer_stop(&ps);
    mock_stage_peer_stop(&pa);
}

int main(void)
{
    if (td_make(dir, sizeof dir, "goniod-service"))
        return 1;
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup_teardown(a_second_daemon_on_the_database_is_refused, setup_nofit, teardown),
        cmocka_unit_test(a_second_goniod_exits_naming_the_first_and_leaves_its_scan),
        cmocka_unit_test_setup_teardown(a_resume_measures_the_stored_plan_whatever_the_config_says, setup_nofit,
                                        teardown),
        cmocka_unit_test_setup_teardown(a_fit_the_disk_could_not_take_stays_to_be_fitted, setup_fit, teardown),
        cmocka_unit_test_setup_teardown(a_restart_shows_the_scan_it_left, setup_nofit, teardown),
        cmocka_unit_test_setup_teardown(a_restart_during_a_fit_shows_it_fitting, setup_fit, teardown),
        cmocka_unit_test_setup_teardown(goniod_resume_and_exit_status_say_what_happened, setup_fit, teardown),
        cmocka_unit_test(the_store_refuses_a_foreign_or_newer_database_untouched),
        cmocka_unit_test(a_new_database_opened_by_two_at_once_is_ours_to_both),
        cmocka_unit_test(configs_with_the_usual_mistakes_are_named),
        cmocka_unit_test(goniod_check_refuses_what_the_start_refuses),
        cmocka_unit_test_setup_teardown(a_resumed_segment_reads_new_noise, setup_nofit, teardown),
        cmocka_unit_test(a_scan_completes_on_mock_stages_whose_status_lags),
        cmocka_unit_test(a_scan_completes_on_modbus_stages_whose_status_lags),
    };
    int rc = cmocka_run_group_tests(tests, NULL, NULL);
    td_remove(dir);
    return rc;
}
