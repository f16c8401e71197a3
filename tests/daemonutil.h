/* daemonutil.h - what the daemon's tests share: the test lab's config,
 * its fixture, queries on a store, waiting for a state, and goniod run as
 * a program (spawn, wait with a timeout, the binary under test). Each test
 * program includes it once. */
#ifndef DAEMONUTIL_H
#define DAEMONUTIL_H

#include <math.h>
#include <setjmp.h>
#include <signal.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmocka.h>

#include "daemon_int.h"

static char dir[64];
static int lab_engine_check; /* 1: the next config asks for fit_engine_check */

/* A mock-lab config: fast stages, the virtual sample's density ndf. */
static inline void config_text_ndf(char *out, size_t cap, const char *db, const char *fit_model, const char *ndf,
                                   const char *detector_extra)
{
    snprintf(out, cap,
             "[daemon]\ndatabase = %s\nlog_level = 1\nfit_model = %s\nfit_hybrid = off\nfit_engine_check = %s\n"
             "[http]\nport = 0\ntoken_file = %s/token\n"
             "[geometry]\ndetector_radius_mm = 2.5\ndetector_distance_mm = 286.5\ndivergence_deg = 0.1\n"
             "blind_zone_deg = 8\nreference_sample_deg = 90\n"
             "[scan]\nreference_averaging = 1000\n"
             "[stage.sample]\ndriver = mock\nspeed = 5000\naccel = 50000\ntime_scale = 100\nsettle_s = 0\n"
             "start_timeout_s = 0.2\n"
             "[stage.detector]\ndriver = mock\nmin_deg = -175\nmax_deg = 175\nspeed = 5000\naccel = 50000\n"
             "time_scale = 100\nsettle_s = 0\nstart_timeout_s = 0.2\n"
             "[detector]\ndriver = mock\nndf = %s\nn = 1.5\nthickness = 2\ndetector_deg = 0.5\n"
             "divergence_deg = 0.1\nseed = 3\n%s\n"
             "[io]\ndriver = mock\n",
             db, fit_model, lab_engine_check ? "yes" : "no", dir, ndf, detector_extra);
}

/* The same with the standard virtual sample (gauss sigma 10 deg). */
static inline void config_text(char *out, size_t cap, const char *db, const char *fit_model, const char *detector_extra)
{
    config_text_ndf(out, cap, db, fit_model, "gauss:sigma=10", detector_extra);
}

static const char request[] =
    "{\"sample\": {\"name\": \"test plate\", \"n\": 1.5, \"thickness_mm\": 2},"
    " \"incidences\": [0, 45], \"averaging\": 4,"
    " \"grid\": {\"from_deg\": -60, \"to_deg\": 60, \"near_step_deg\": 2, \"far_step_deg\": 10, \"near_width_deg\": 6},"
    " \"operator\": \"cmocka\", \"notes\": \"test\"}";

typedef struct {
    gd_config cfg;
    gd_daemon *d;
    char db[128];
} lab_fixture;

static inline int open_lab(void **state, const char *fit_model, const char *detector_extra)
{
    static int k;
    lab_fixture *f = calloc(1, sizeof *f);
    char text[4096], err[GD_ERRLEN];
    snprintf(f->db, sizeof f->db, "%s/t%d.db", dir, k++);
    config_text(text, sizeof text, f->db, fit_model, detector_extra);
    if (gd_config_load(&f->cfg, "test.ini", text, err, sizeof err) || gd_daemon_open(&f->d, &f->cfg, err, sizeof err)) {
        print_error("%s\n", err);
        free(f);
        return -1;
    }
    *state = f;
    return 0;
}

static inline int setup_nofit(void **state) { return open_lab(state, "off", ""); }
static inline int setup_fit(void **state) { return open_lab(state, "gauss", ""); }
static inline int setup_fit_checked(void **state)
{
    lab_engine_check = 1;
    int rc = open_lab(state, "gauss", "");
    lab_engine_check = 0;
    return rc;
}
static inline int setup_unplug(void **state) { return open_lab(state, "off", "fault = unplug\nunplug_after = 20"); }

static inline int teardown(void **state)
{
    lab_fixture *f = *state;
    if (f->d) { /* NULL: the test closed it */
        gd_daemon_wait_idle(f->d, 600);
        assert_int_equal(gd_daemon_close(f->d, 60), 0);
    }
    gd_config_free(&f->cfg);
    free(f);
    return 0;
}

/* ---- small helpers on the store ---- */

static inline void first_long(void *ctx, int ncol, char **v)
{
    *(long *)ctx = ncol > 0 && v[0] ? atol(v[0]) : -1;
}

static inline long q_long(const char *db, const char *fmt, ...)
{
    char sql[512], err[GD_ERRLEN];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(sql, sizeof sql, fmt, ap);
    va_end(ap);
    gd_store *s;
    long v = -1;
    if (gd_store_open(&s, db, err, sizeof err) || gd_store_query(s, sql, first_long, &v, err, sizeof err))
        fail_msg("%s: %s", sql, err);
    gd_store_close(s);
    return v;
}

static inline void first_text(void *ctx, int ncol, char **v)
{
    snprintf(ctx, 512, "%s", ncol > 0 && v[0] ? v[0] : "");
}

static inline void q_text(const char *db, char *out, const char *sql)
{
    char err[GD_ERRLEN];
    gd_store *s;
    out[0] = '\0';
    if (gd_store_open(&s, db, err, sizeof err) || gd_store_query(s, sql, first_text, out, err, sizeof err))
        fail_msg("%s: %s", sql, err);
    gd_store_close(s);
}

static inline void wait_for(gd_daemon *d, const char *state, long min_done, double timeout)
{
    double end = drv_now() + timeout;
    gd_status st;
    for (;;) {
        gd_status_get(d, &st);
        if ((!state || !strcmp(gd_scan_state_name(st.scan_state), state)) && st.done >= min_done)
            return;
        if (drv_now() > end)
            fail_msg("waited %g s for %s with %ld points: state %s, %ld done", timeout, state ? state : "any",
                     min_done, gd_scan_state_name(st.scan_state), st.done);
        drv_sleep(0.01);
    }
}

/* A new scan of the test request in a fresh store at db, made through the
 * store alone (no daemon): its config, open store and plan are the
 * caller's to free. Returns the scan's id. */
static inline long new_scan_in(const char *db, gd_config *c, gd_store **s, gd_plan *p)
{
    char text[4096], err[GD_ERRLEN];
    config_text(text, sizeof text, db, "gauss", "");
    assert_int_equal(gd_config_load(c, "test.ini", text, err, sizeof err), 0);
    gd_request r;
    assert_int_equal(gd_request_parse(request, c, &r, err, sizeof err), 0);
    assert_int_equal(gd_plan_build(&r, -175, 175, 8, p, err, sizeof err), 0);
    long id;
    assert_int_equal(gd_store_open(s, db, err, sizeof err), 0);
    assert_int_equal(gd_store_new_scan(*s, &r, request, p, &id, err, sizeof err), 0);
    return id;
}

/* ---- goniod as a program ---- */

static inline pid_t spawn(const char *const *argv)
{
    pid_t pid = fork();
    if (pid == 0) {
        execv(argv[0], (char *const *)argv);
        _exit(127);
    }
    return pid;
}

static inline int finish(pid_t pid, double timeout)
{
    double end = drv_now() + timeout;
    int status;
    while (waitpid(pid, &status, WNOHANG) == 0) {
        if (drv_now() > end) {
            kill(pid, SIGKILL);
            waitpid(pid, &status, 0);
            return -1;
        }
        drv_sleep(0.02);
    }
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

static inline long points_when(const char *db, long n, double timeout)
{
    double end = drv_now() + timeout;
    long have = 0;
    while (drv_now() < end) {
        if (access(db, F_OK) == 0)
            have = q_long(db, "SELECT count(*) FROM sqlite_master WHERE name = 'points'") == 1
                       ? q_long(db, "SELECT count(*) FROM points")
                       : 0;
        if (have >= n)
            return have;
        drv_sleep(0.02);
    }
    return have;
}

/* The goniod under test (tests/run.sh names the build's). */
static inline const char *goniod_bin(void)
{
    const char *g = getenv("GONIOD");
    if (!g)
        fail_msg("GONIOD (the goniod binary to test) is not set; tests/run.sh sets it");
    return g;
}

static inline void write_text(const char *path, const char *text)
{
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs(text, f);
    assert_int_equal(fclose(f), 0);
}

/* dir/NAME.ini: the test lab with its database at dir/NAME.db. */
static inline void lab_files(const char *name, char *cfg, char *db)
{
    char text[4096];
    snprintf(cfg, 128, "%s/%s.ini", dir, name);
    snprintf(db, 128, "%s/%s.db", dir, name);
    config_text(text, sizeof text, db, "off", "");
    write_text(cfg, text);
}

#endif
