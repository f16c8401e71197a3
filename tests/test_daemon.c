/* test_daemon.c - goniod on the mock lab, through its C API and as a
 * program: plans (serpentine order, blind zone, travel), a whole scan and
 * its automatic fit against the virtual sample, the database after it,
 * interlock pause and resume, pause and abort on request, a driver fault
 * mid-scan, bad requests and bad configs (file:line), and goniod killed
 * with SIGKILL mid-scan then resumed with no point lost or duplicated. */
#include <math.h>
#include <setjmp.h>
#include <signal.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmocka.h>

#include "tmpdir.h"

#include "daemonutil.h"
#include "mock_stage.h"
#include "family.h"
#include "mock_io.h"
#include "sim.h"

#define DEG (M_PI / 180.0)

/* ---- plans ---- */

static void plans_are_serpentine_and_avoid_the_blind_zone(void **s)
{
    (void)s;
    gd_config c;
    char err[GD_ERRLEN], text[4096];
    config_text(text, sizeof text, "unused.db", "off", "");
    assert_int_equal(gd_config_load(&c, "test.ini", text, err, sizeof err), 0);
    gd_request r;
    assert_int_equal(gd_request_parse("{\"sample\": {\"name\": \"p\", \"n\": 1.5, \"thickness_mm\": 2}}", &c, &r, err,
                                      sizeof err),
                     0);
    assert_int_equal(r.n_incidence, 6); /* the defaults */
    gd_plan p;
    assert_int_equal(gd_plan_build(&r, -175, 175, 8, &p, err, sizeof err), 0);
    size_t grid = 0;
    for (int i = 0; i < 6; i++)
        for (int side = 0; side < 2; side++)
            for (double ts = -85; ts <= 85 + 1e-9; ts += 0.5) { /* fine and coarse grids sit on 0.5 deg here */
                double near = fabs(ts - r.incidence[i]) <= 15 + 1e-9;
                int on = near ? fabs(remainder(ts - r.incidence[i], 1.0)) < 1e-9 : fabs(remainder(ts + 85, 5.0)) < 1e-9;
                grid += on;
            }
    assert_int_equal(p.n + p.skipped_blind + p.skipped_reach, grid);
    assert_true(p.skipped_blind > 0);
    int dir_prev = 0;
    for (size_t k = 0; k < p.n; k++) {
        const gd_point *q = &p.pts[k];
        assert_true(fabs(q->arm_deg) <= 172 + 1e-9);
        assert_true(fabs(gd_arm_angle(q->side, q->ti_deg, q->ts_deg) - q->arm_deg) < 1e-12);
        if (k > 0 && p.pts[k - 1].ti_deg == q->ti_deg) { /* one sweep per incidence */
            int dir = q->arm_deg > p.pts[k - 1].arm_deg ? 1 : -1;
            assert_true(dir_prev == 0 || dir == dir_prev);
            dir_prev = dir;
        } else if (k > 0) {
            assert_true(q->ti_deg > p.pts[k - 1].ti_deg); /* the sample stage steps once per incidence */
            dir_prev = 0;
        }
    }
    print_message("plan: %zu points, arm travel %.0f deg, plain order %.0f deg\n", p.n, p.travel_deg,
                  p.naive_travel_deg);
    assert_true(p.travel_deg < 0.5 * p.naive_travel_deg);
    gd_plan_free(&p);
    /* an arm that cannot reach the R side: those points are out of reach */
    assert_int_equal(gd_plan_build(&r, -90, 90, 8, &p, err, sizeof err), 0);
    assert_true(p.skipped_reach > 0);
    gd_plan_free(&p);
    gd_config_free(&c);
}

static void bad_requests_are_named(void **s)
{
    (void)s;
    gd_config c;
    char err[GD_ERRLEN], text[4096];
    config_text(text, sizeof text, "unused.db", "off", "");
    assert_int_equal(gd_config_load(&c, "test.ini", text, err, sizeof err), 0);
    static const char *const bad[][2] = {
        {"{", "not JSON"},
        {"[]", "must be a JSON object"},
        {"{}", "sample is required"},
        {"{\"sample\": {\"name\": \"p\", \"n\": 1.5}}", "sample.thickness_mm is required"},
        {"{\"sample\": {\"name\": \"p\", \"n\": 0.5, \"thickness_mm\": 2}}", "sample.n = 0.5 is outside"},
        {"{\"sample\": {\"name\": \"p\", \"n\": 1.5, \"thickness_mm\": 2}, \"incidence\": [0]}",
         "incidence is not a known field"},
        {"{\"sample\": {\"name\": \"p\", \"n\": 1.5, \"thickness_mm\": 2}, \"incidences\": [95]}", "incidences must"},
        {"{\"sample\": {\"name\": \"p\", \"n\": 1.5, \"thickness_mm\": 2}, \"sides\": [\"X\"]}", "sides must"},
        {"{\"sample\": {\"name\": \"p\", \"n\": 1.5, \"thickness_mm\": 2}, \"grid\": {\"from_deg\": 10, \"to_deg\": 0}}",
         "from_deg must be below to_deg"},
        {"{\"sample\": {\"name\": \"p\", \"n\": 1.5, \"thickness_mm\": 2}, \"averaging\": 2.5}",
         "averaging must be an integer"},
        {"{\"sample\": {\"name\": \"p\", \"n\": 1.5, \"thickness_mm\": 2, \"rough\": \"side\"}}", "sample.rough"},
        {"{\"sample\": {\"name\": \"p\\nerror: forged\", \"n\": 1.5, \"thickness_mm\": 2}}",
         "sample.name must not hold control characters"},
        {"{\"sample\": {\"name\": \"p\\u007fq\", \"n\": 1.5, \"thickness_mm\": 2}}",
         "sample.name must not hold control characters"},
        {"{\"sample\": {\"name\": \"\\u001b[31mp\", \"n\": 1.5, \"thickness_mm\": 2}}",
         "sample.name must not hold control characters"},
        {"{\"sample\": {\"name\": \"p\", \"n\": 1.5, \"thickness_mm\": 2}, \"notes\": \"a\\u001bb\"}",
         "notes must not hold control characters (but newlines and tabs)"},
    };
    gd_request r;
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        assert_int_equal(gd_request_parse(bad[i][0], &c, &r, err, sizeof err), -1);
        if (!strstr(err, bad[i][1]))
            fail_msg("%s: '%s' lacks '%s'", bad[i][0], err, bad[i][1]);
    }
    /* notes may run over lines */
    assert_int_equal(gd_request_parse("{\"sample\": {\"name\": \"p\", \"n\": 1.5, \"thickness_mm\": 2}, "
                                      "\"notes\": \"first\\nsecond\\tline\"}",
                                      &c, &r, err, sizeof err),
                     0);
    assert_string_equal(r.notes, "first\nsecond\tline");
    gd_config_free(&c);
}

static void bad_configs_name_file_and_line(void **s)
{
    (void)s;
    static const char *const bad[][2] = {
        {"[daemon]\ndatabase = x.db\n[nonsense]\nkey = 1\n", "test.ini:4: unknown section [nonsense]"},
        {"[daemon]\ndatabse = x.db\n", "test.ini:2: unknown key 'databse' in [daemon]"},
        {"[http]\nport = 70000\n", "test.ini:2: port = '70000' is not an integer in [0, 65535]"},
        {"[geometry]\n\ndetector_radius_mm = wide\n", "test.ini:3: detector_radius_mm = 'wide' is not a number"},
        {"[scan]\nincidence = 0, 95\n", "test.ini:2: incidence = '0, 95' is not a list"},
        {"[daemon]\nfit_model = spline\n", "[daemon] fit_model = 'spline'"},
        {"this is not ini\n", "test.ini:1:"},
        {"[stage.sample]\nspeed = 1\n", "[stage.sample] needs driver = (mock or modbus)"},
        {"[stage.sample]\ndriver = stepper\n", "test.ini:2: [stage.sample] driver = 'stepper' is not a stage driver"},
        {"[stage.sample]\ndriver = mock\nsped = 100\n", "test.ini:3: unknown key 'sped' in [stage.sample] (driver mock)"},
        {"[stage.sample]\ndriver = mock\nspeed = -5\n", "test.ini:3: stage.sample: speed = '-5' is not a number"},
        {"[stage.sample]\ndriver = modbus\ntransport = udp\n", "test.ini:3: stage.sample: transport = 'udp'"},
        {"[stage.sample]\ndriver = mock\n[stage.detector]\ndriver = mock\n[detector]\ndriver = usbtmc\nvendor = 0x1FFFF\n",
         "test.ini:7: detector: vendor = '0x1FFFF'"},
        {"[stage.sample]\ndriver = mock\n[stage.detector]\ndriver = mock\n[detector]\ndriver = mock\n[io]\n"
         "driver = gpiod\ninterlock_active_low = 2\n",
         "test.ini:9: io: interlock_active_low = '2'"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        gd_config c;
        char err[GD_ERRLEN];
        assert_int_equal(gd_config_load(&c, "test.ini", bad[i][0], err, sizeof err), -1);
        if (!strstr(err, bad[i][1]))
            fail_msg("config %zu: '%s' lacks '%s'", i, err, bad[i][1]);
    }
    gd_config c;
    char err[GD_ERRLEN];
    assert_int_equal(gd_config_load(&c, "/nonexistent/goniod.ini", NULL, err, sizeof err), -1);
    assert_non_null(strstr(err, "No such file"));
    assert_int_equal(gd_config_load(&c, "mock", gd_mocklab_ini, err, sizeof err), 0); /* the shipped one is good */
    gd_config_free(&c);
}

/* fit_model (the config) and a refit's model (the API) take exactly auto
 * and the family table's names (off: the config only), and refuse any
 * other with a message listing the table's. */
static void the_family_table_names_the_models(void **state)
{
    lab_fixture *f = *state;
    char list[256], err[GD_ERRLEN], text[4096];
    sim_family_list(list, sizeof list, ", ");
    for (int i = 0; i < sim_family_count(); i++) {
        const char *name = sim_family_at(i)->name;
        gd_config c;
        assert_true(gd_config_fit_model_ok(name));
        config_text(text, sizeof text, "unused.db", name, "");
        if (gd_config_load(&c, "test.ini", text, err, sizeof err))
            fail_msg("fit_model = %s: %s", name, err);
        assert_string_equal(c.fit_model, name);
        gd_config_free(&c);
        /* accepted: the refit goes on to look for the scan */
        assert_int_equal(gd_scan_fit(f->d, 99, name, "off", err, sizeof err), GD_ENOENT);
    }
    assert_int_equal(gd_scan_fit(f->d, 99, "auto", NULL, err, sizeof err), GD_ENOENT);
    const char *bad[] = {"spline", "Gauss", "hybrid"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        gd_config c;
        config_text(text, sizeof text, "unused.db", bad[i], "");
        if (gd_config_load(&c, "test.ini", text, err, sizeof err) == 0)
            fail_msg("fit_model = '%s' was taken", bad[i]);
        if (!strstr(err, list))
            fail_msg("fit_model = '%s': '%s' does not list the families '%s'", bad[i], err, list);
        assert_int_equal(gd_scan_fit(f->d, 1, bad[i], NULL, err, sizeof err), GD_EINVAL);
        if (!strstr(err, list))
            fail_msg("refit model '%s': '%s' does not list the families '%s'", bad[i], err, list);
    }
    assert_int_equal(gd_scan_fit(f->d, 1, "off", NULL, err, sizeof err), GD_EINVAL);
    assert_int_equal(gd_scan_fit(f->d, 1, "gauss", "7", err, sizeof err), GD_EINVAL);
    assert_non_null(strstr(err, "hybrid"));
}

/* ---- states ---- */

/* Every state's name parses back to it; the names are the database's and
 * the API's text, so they are pinned here; anything else is refused. */
static void every_state_round_trips_through_its_one_name(void **s)
{
    (void)s;
    static const char *const scan[GD_SCAN_STATES] = {"idle", "homing", "reference", "measuring", "paused",
                                                     "fitting", "done", "aborted", "failed", "interrupted"};
    static const char *const fit[GD_FIT_STATES] = {"none", "queued", "running", "done", "failed", "cancelled"};
    for (int i = 0; i < GD_SCAN_STATES; i++) {
        gd_scan_state e = GD_SCAN_IDLE;
        assert_string_equal(gd_scan_state_name((gd_scan_state)i), scan[i]);
        assert_int_equal(gd_scan_state_parse(scan[i], &e), 0);
        assert_int_equal(e, i);
    }
    for (int i = 0; i < GD_FIT_STATES; i++) {
        gd_fit_state e = GD_FIT_NONE;
        assert_string_equal(gd_fit_state_name((gd_fit_state)i), fit[i]);
        assert_int_equal(gd_fit_state_parse(fit[i], &e), 0);
        assert_int_equal(e, i);
    }
    static const char *const unknown[] = {"", "Done", "done ", "running", "scanning", "invalid", "none"};
    for (size_t k = 0; k < sizeof unknown / sizeof unknown[0]; k++) {
        gd_scan_state e = GD_SCAN_PAUSED;
        if (gd_scan_state_parse(unknown[k], &e) == 0)
            fail_msg("'%s' was taken for a scan state", unknown[k]);
        assert_int_equal(e, GD_SCAN_PAUSED); /* untouched */
    }
    gd_scan_state e = GD_SCAN_PAUSED;
    gd_fit_state f = GD_FIT_QUEUED;
    assert_int_equal(gd_scan_state_parse(NULL, &e), -1);
    assert_int_equal(gd_fit_state_parse(NULL, &f), -1);
    assert_int_equal(gd_fit_state_parse("paused", &f), -1);
    assert_int_equal(gd_fit_state_parse("", &f), -1);
    assert_int_equal(f, GD_FIT_QUEUED);
    /* an int that is no state prints as such, not as a crash */
    assert_string_equal(gd_scan_state_name((gd_scan_state)GD_SCAN_STATES), "invalid");
    assert_string_equal(gd_fit_state_name((gd_fit_state)-1), "invalid");
}

/* A state the store holds that is none of ours is an error that names it
 * (its stray bytes masked), for a read of the scan and for goniod's start,
 * never a default. */
static void an_unknown_stored_state_is_an_error(void **state)
{
    (void)state;
    char db[128], err[GD_ERRLEN];
    snprintf(db, sizeof db, "%s/unknown.db", dir);
    gd_config c;
    gd_store *s;
    gd_plan p;
    long id = new_scan_in(db, &c, &s, &p);
    gd_plan_free(&p);
    gd_scan_row row;
    assert_int_equal(gd_store_scan(s, id, &row, err, sizeof err), 0);
    assert_int_equal(row.state, GD_SCAN_IDLE);
    gd_scan_row_free(&row);
    assert_int_equal(gd_store_query(s, "UPDATE scans SET state = 'warming up' WHERE id = 1", NULL, NULL, err,
                                    sizeof err),
                     0);
    assert_int_equal(gd_store_scan(s, id, &row, err, sizeof err), -1);
    assert_string_equal(err, "database: scan 1 has the unknown state 'warming up'");
    assert_int_equal(gd_store_query(s, "UPDATE scans SET state = 'x' || char(10) || 'error: forged' WHERE id = 1",
                                    NULL, NULL, err, sizeof err),
                     0);
    assert_int_equal(gd_store_scan(s, id, &row, err, sizeof err), -1);
    assert_string_equal(err, "database: scan 1 has the unknown state 'x?error: forged'");
    gd_store_close(s);
    gd_daemon *d;
    assert_int_equal(gd_daemon_open(&d, &c, err, sizeof err), -1);
    assert_non_null(strstr(err, "scan 1 has the unknown state"));
    gd_config_free(&c);
}

/* ---- scans ---- */

static void a_scan_measures_stores_and_fits_the_virtual_sample(void **state)
{
    lab_fixture *f = *state;
    char err[GD_ERRLEN], text[512];
    long id;
    assert_int_equal(gd_scan_start(f->d, request, &id, err, sizeof err), GD_OK);
    assert_int_equal(gd_daemon_wait_idle(f->d, 900), 0);
    gd_status st;
    gd_status_get(f->d, &st);
    assert_string_equal(gd_scan_state_name(st.scan_state), "done");
    assert_string_equal(gd_fit_state_name(st.fit_state), "done");
    assert_int_equal(st.done, st.total);
    long total = q_long(f->db, "SELECT total FROM scans WHERE id = %ld", id);
    assert_int_equal(total, st.total);
    assert_int_equal(q_long(f->db, "SELECT count(*) FROM points WHERE scan_id = %ld", id), total);
    assert_int_equal(q_long(f->db, "SELECT count(DISTINCT seq) FROM points WHERE scan_id = %ld", id), total);
    assert_int_equal(q_long(f->db, "SELECT count(*) FROM readings WHERE scan_id = %ld", id), 2);
    assert_int_equal(q_long(f->db, "SELECT count(*) FROM scans WHERE started IS NOT NULL AND finished IS NOT NULL"), 1);
    assert_int_equal(q_long(f->db, "SELECT travel_deg < naive_travel_deg FROM scans WHERE id = %ld", id), 1);
    assert_int_equal(q_long(f->db, "SELECT count(*) FROM points WHERE abs(arm) > 172"), 0);
    q_text(f->db, text, "PRAGMA integrity_check");
    assert_string_equal(text, "ok");
    q_text(f->db, text, "PRAGMA journal_mode");
    assert_string_equal(text, "wal");
    assert_int_equal(q_long(f->db, "PRAGMA user_version"), GD_STORE_VERSION);
    /* every stored BSDF against the virtual sample, simulated here */
    gd_store *s;
    fit_obs *obs;
    size_t n;
    assert_int_equal(gd_store_open(&s, f->db, err, sizeof err), 0);
    assert_int_equal(gd_store_observations(s, id, -1, &obs, &n, err, sizeof err), 0);
    gd_store_close(s);
    assert_int_equal((long)n, total);
    sim_scene sc;
    sim_scene_default(&sc);
    sc.divergence = 0.1 * DEG;
    sim_point *pts = malloc(n * sizeof *pts);
    for (size_t i = 0; i < n; i++)
        pts[i] = obs[i].p;
    sim_opts o = {0};
    sim_result res;
    assert_int_equal(sim_run(&sc, &o, pts, n, &res, err, sizeof err), 0);
    double chi2 = 0;
    for (size_t i = 0; i < n; i++) {
        double z = (obs[i].value - res.bsdf[i]) / obs[i].std;
        if (fabs(z) > 6)
            fail_msg("point %zu (%c %g %g): %g vs %g +- %g", i, obs[i].p.side ? 'R' : 'T', obs[i].p.theta_i / DEG,
                     obs[i].p.theta_s / DEG, obs[i].value, res.bsdf[i], obs[i].std);
        chi2 += z * z;
    }
    print_message("%zu points: chi2/n %.3f against the simulated truth\n", n, chi2 / n);
    assert_true(chi2 / n < 2.0);
    sim_result_free(&res);
    free(pts);
    free(obs);
    /* the fit: converged, sigma near the virtual sample's 10 deg */
    q_text(f->db, text, "SELECT status FROM fits");
    assert_string_equal(text, "converged");
    q_text(f->db, text, "SELECT json_extract(params, '$.sigma.value') || ' ' || json_extract(params, '$.sigma.std')"
                        " FROM fits");
    double sigma, sd;
    assert_int_equal(sscanf(text, "%lf %lf", &sigma, &sd), 2);
    print_message("fitted sigma %.4f +- %.4f deg (true 10)\n", sigma, sd);
    assert_true(fabs(sigma - 10) < 0.01 * 10);
    assert_true(fabs(sigma - 10) < 5 * sd + 0.01);
    assert_int_equal(q_long(f->db, "SELECT count(*) FROM curves"), total);
    assert_int_equal(q_long(f->db, "SELECT count(*) FROM exports WHERE length(content) > 1000"), 6);
    assert_int_equal(q_long(f->db, "SELECT count(*) FROM exports WHERE format = 'ssdd' AND"
                                   " CAST(substr(content, 1, 11) AS TEXT) = 'VERSION 0.2'"),
                     2);
}

/* The running estimate follows the scan: each time an incidence's curves
 * are complete the points so far are fitted again (here paused after each
 * of the first two incidences, so that no refit is superseded), the second
 * warm from the first (its worker's thread ends between them: the warm
 * start once never survived that), the status shows family, sigma with its
 * std and the curves it rests on, and nothing of it is stored: the scan's
 * one fit row is the final fit. */
static void the_running_estimate_follows_the_scan(void **state)
{
    lab_fixture *f = *state;
    char err[GD_ERRLEN];
    static const char req[] =
        "{\"sample\": {\"name\": \"test plate\", \"n\": 1.5, \"thickness_mm\": 2},"
        " \"incidences\": [0, 30, 60], \"averaging\": 4,"
        " \"grid\": {\"from_deg\": -60, \"to_deg\": 60, \"near_step_deg\": 2, \"far_step_deg\": 10,"
        " \"near_width_deg\": 6}}";
    long id;
    assert_int_equal(gd_scan_start(f->d, req, &id, err, sizeof err), GD_OK);
    const double next[2] = {30.0, 60.0};
    for (int k = 0; k < 2; k++) {
        gd_status st;
        double end = drv_now() + 300;
        do { /* the stage on the next incidence: this one's curves are complete */
            drv_sleep(0.005);
            gd_status_get(f->d, &st);
            assert_true(drv_now() < end);
        } while (!(st.angles_known && fabs(st.incidence_deg - next[k]) < 0.5));
        assert_int_equal(gd_scan_pause(f->d, id, err, sizeof err), GD_OK);
        do { /* its refit done: published for these curves */
            drv_sleep(0.01);
            gd_status_get(f->d, &st);
            assert_true(drv_now() < end);
        } while (st.est.running || st.est.curves < 2 * (k + 1));
        assert_int_equal(st.est.scan_id, id);
        assert_int_equal(st.est.curves, 2 * (k + 1));
        assert_string_equal(st.est.model, "gauss");
        assert_string_equal(st.est.params[0].name, "sigma");
        print_message("estimate on %d curves: sigma %.4f +- %.4f deg, rms %.3f\n", st.est.curves,
                      st.est.params[0].value, st.est.params[0].std, st.est.rms);
        assert_true(fabs(st.est.params[0].value - 10.0) < 0.1);
        assert_true(st.est.params[0].std > 0 && st.est.rms > 0.5 && st.est.rms < 2.0);
        assert_int_equal(st.est.warm, k > 0); /* the second starts from the first */
        assert_int_equal(st.est.n_history, k + 1);
        assert_int_equal(st.est.history[k].curves, 2 * (k + 1));
        assert_int_equal(q_long(f->db, "SELECT count(*) FROM fits WHERE scan_id = %ld", id), 0);
        wait_for(f->d, "paused", 0, 60);
        assert_int_equal(gd_scan_resume(f->d, id, err, sizeof err), GD_OK);
    }
    assert_int_equal(gd_daemon_wait_idle(f->d, 900), 0);
    gd_status st;
    gd_status_get(f->d, &st);
    assert_string_equal(gd_fit_state_name(st.fit_state), "done");
    assert_int_equal(q_long(f->db, "SELECT count(*) FROM fits WHERE scan_id = %ld", id), 1);
    assert_int_equal(st.est.n_history, 2); /* the last incidence's curves went to the final fit */
    assert_true(st.est.history[0].std > st.est.history[1].std); /* more curves, a tighter estimate */
    /* the final fit started from the estimate: the same result as a fit of
     * the stored points from scratch, within its std */
    char text[256];
    q_text(f->db, text, "SELECT json_extract(params, '$.sigma.value') || ' ' || json_extract(params, '$.sigma.std')"
                        " FROM fits");
    double sigma, sd;
    assert_int_equal(sscanf(text, "%lf %lf", &sigma, &sd), 2);
    gd_store *s;
    fit_obs *obs;
    size_t n;
    gd_request r;
    assert_int_equal(gd_request_parse(req, &f->cfg, &r, err, sizeof err), 0);
    assert_int_equal(gd_store_open(&s, f->db, err, sizeof err), 0);
    assert_int_equal(gd_store_observations(s, id, -1, &obs, &n, err, sizeof err), 0);
    gd_store_close(s);
    fit_obs_apply_reading_rule(obs, &n);
    sim_scene scene;
    gd_fit_scene(&f->cfg, &r, &scene);
    fit_opts o = {.model = SIM_NDF_GAUSS, .hybrid = 0, .residual = FIT_RESID_LINEAR, .scale = FIT_SCALE_NONE};
    fit_result res;
    assert_int_equal(fit_run(&scene, obs, n, &o, &res, err, sizeof err), 0);
    print_message("final fit sigma %.5f +- %.5f, from scratch %.5f +- %.5f\n", sigma, sd, res.params[0].value,
                  res.params[0].std);
    assert_true(fabs(sigma - res.params[0].value) < sd);
    /* the engine check ran on the plan the estimate's worker built during
     * the scan, and says what a check of its own says (within the ladder's
     * step between 2 and 2.2 times the fit's counts) */
    q_text(f->db, text, "SELECT json_extract(result, '$.selection.engine.check_ahead') || ' ' ||"
                        " json_extract(result, '$.selection.engine.error_vs_x2') FROM fits");
    int ahead;
    double stored_error, own_error;
    assert_int_equal(sscanf(text, "%d %lf", &ahead, &stored_error), 2);
    int own_ahead;
    assert_int_equal(fit_engine_error(&scene, obs, n, &res, NULL, &own_error, NULL, &own_ahead, err, sizeof err), 0);
    print_message("engine check on the plan built ahead: %.4f %% of peak; on its own %.4f %%\n", 100 * stored_error,
                  100 * own_error);
    assert_int_equal(ahead, 1);
    assert_false(own_ahead);
    assert_true(stored_error > 0 && fabs(stored_error - own_error) < 0.25 * own_error);
    /* a broad lobe: the default's error moves the width by less than its
     * std, so the stored fit stayed at the default and says why */
    q_text(f->db, text, "SELECT json_extract(result, '$.selection.engine.stepped') || ' ' ||"
                        " json_extract(result, '$.selection.engine.shift_std') || ' ' ||"
                        " json_extract(result, '$.selection.engine.reason') FROM fits");
    int stepped;
    double shift;
    assert_int_equal(sscanf(text, "%d %lf", &stepped, &shift), 2);
    print_message("engine: %s\n", text);
    assert_int_equal(stepped, 0);
    assert_true(shift > 0 && shift < 1);
    assert_non_null(strstr(text, "the default: its error moves no parameter by more than"));
    fit_result_free(&res);
    free(obs);
}

static void the_interlock_pauses_until_closed_and_resumed(void **state)
{
    lab_fixture *f = *state;
    char err[GD_ERRLEN];
    long id;
    assert_int_equal(gd_scan_start(f->d, request, &id, err, sizeof err), GD_OK);
    wait_for(f->d, "measuring", 5, 120);
    mock_io_set_interlock(&f->d->lab.io, 0); /* the door opens */
    wait_for(f->d, "paused", 0, 60);
    gd_status st;
    gd_status_get(f->d, &st);
    assert_non_null(strstr(st.reason, "interlock"));
    assert_false(mock_io_shutter(&f->d->lab.io));
    assert_int_equal(gd_scan_resume(f->d, id, err, sizeof err), GD_ESTATE);
    assert_non_null(strstr(err, "interlock is open"));
    /* someone in the lab turns the sample stage 5 deg meanwhile */
    mock_stage *ms = f->d->lab.sample.hw;
    long at = lround(ms->pos), logged = ms->n_log;
    ms->pos = ms->start = ms->target = (double)(at + 500);
    long frozen = st.done;
    mock_io_set_interlock(&f->d->lab.io, 1); /* closed again: still paused until asked */
    drv_sleep(0.3);
    gd_status_get(f->d, &st);
    assert_string_equal(gd_scan_state_name(st.scan_state), "paused");
    assert_int_equal(st.done, frozen);
    assert_int_equal(gd_scan_resume(f->d, id, err, sizeof err), GD_OK);
    assert_int_equal(gd_daemon_wait_idle(f->d, 600), 0);
    gd_status_get(f->d, &st);
    assert_string_equal(gd_scan_state_name(st.scan_state), "done");
    /* the first point after the resume moved it back (from above: the
     * backlash leg, then the incidence), not trusting where it was left
     * (before, the points up to the next incidence were read 5 deg off) */
    assert_true(ms->n_log >= logged + 2);
    assert_int_equal(ms->log[logged], at - 50);
    assert_int_equal(ms->log[logged + 1], at);
    long total = q_long(f->db, "SELECT total FROM scans WHERE id = %ld", id);
    assert_int_equal(q_long(f->db, "SELECT count(DISTINCT seq) FROM points WHERE scan_id = %ld", id), total);
    assert_int_equal(q_long(f->db, "SELECT count(*) FROM points WHERE scan_id = %ld", id), total);
    assert_true(q_long(f->db, "SELECT count(*) FROM events WHERE message LIKE 'interlock opened%%'") >= 1);
}

static void pause_and_abort_on_request_keep_the_points(void **state)
{
    lab_fixture *f = *state;
    char err[GD_ERRLEN];
    long id, other;
    assert_int_equal(gd_scan_start(f->d, request, &id, err, sizeof err), GD_OK);
    assert_int_equal(gd_scan_start(f->d, request, &other, err, sizeof err), GD_EBUSY);
    assert_int_equal(gd_scan_start(f->d, "{\"sample\": 3}", &other, err, sizeof err), GD_EINVAL);
    assert_int_equal(gd_scan_pause(f->d, id + 100, err, sizeof err), GD_ENOENT);
    wait_for(f->d, "measuring", 3, 120);
    assert_int_equal(gd_scan_pause(f->d, id, err, sizeof err), GD_OK);
    wait_for(f->d, "paused", 0, 60);
    gd_status st;
    gd_status_get(f->d, &st);
    long frozen = st.done;
    drv_sleep(0.3);
    gd_status_get(f->d, &st);
    assert_int_equal(st.done, frozen);
    assert_non_null(strstr(st.reason, "request"));
    assert_int_equal(gd_scan_abort(f->d, id, err, sizeof err), GD_OK);
    assert_int_equal(gd_daemon_wait_idle(f->d, 60), 0);
    gd_status_get(f->d, &st);
    assert_string_equal(gd_scan_state_name(st.scan_state), "aborted");
    assert_false(mock_io_shutter(&f->d->lab.io));
    assert_false(mock_io_source(&f->d->lab.io));
    long kept = q_long(f->db, "SELECT count(*) FROM points WHERE scan_id = %ld", id);
    assert_int_equal(kept, frozen);
    assert_true(kept < st.total);
    char text[512];
    q_text(f->db, text, "SELECT state FROM scans WHERE id = 1");
    assert_string_equal(text, "aborted");
    assert_int_equal(gd_scan_resume(f->d, id, err, sizeof err), GD_ESTATE);
    assert_int_equal(gd_scan_abort(f->d, id, err, sizeof err), GD_ESTATE);
}

static void a_driver_fault_fails_the_scan_and_keeps_its_points(void **state)
{
    lab_fixture *f = *state;
    char err[GD_ERRLEN], text[512];
    long id;
    assert_int_equal(gd_scan_start(f->d, request, &id, err, sizeof err), GD_OK);
    assert_int_equal(gd_daemon_wait_idle(f->d, 120), 0);
    gd_status st;
    gd_status_get(f->d, &st);
    assert_string_equal(gd_scan_state_name(st.scan_state), "failed");
    assert_non_null(strstr(st.reason, "unplugged"));
    assert_int_equal(st.driver_errors[GD_ERR_DETECTOR], 1);
    /* 20 readings: dark, reference, then 18 points */
    assert_int_equal(q_long(f->db, "SELECT count(*) FROM points WHERE scan_id = %ld", id), 18);
    q_text(f->db, text, "SELECT reason FROM scans WHERE id = 1");
    assert_non_null(strstr(text, "mock detector: device unplugged"));
    assert_false(mock_io_shutter(&f->d->lab.io));
}

/* A scan left "fitting" (goniod stopped during its fit) is fitted again at
 * the next start; a fit that cannot work (here: two flat points) is
 * stored as failed with its reason and the scan is done all the same. */
/* A shutter that does not close ends the scan as failed, with the io's
 * words and the points kept: the scan used to drop the close's error and
 * measure on with the light on the sample (and pause with it on). */
static void a_shutter_that_does_not_close_fails_the_scan(void **state)
{
    lab_fixture *f = *state;
    char err[GD_ERRLEN];
    long id;
    assert_int_equal(gd_scan_start(f->d, request, &id, err, sizeof err), GD_OK);
    wait_for(f->d, "measuring", 5, 120);
    mock_io_jam_shutter(&f->d->lab.io);
    assert_int_equal(gd_daemon_wait_idle(f->d, 120), 0);
    gd_status st;
    gd_status_get(f->d, &st);
    assert_string_equal(gd_scan_state_name(st.scan_state), "failed");
    if (!strstr(st.reason, "shutter does not close"))
        fail_msg("reason '%s'", st.reason);
    assert_true(st.driver_errors[GD_ERR_IO] >= 1);
    long kept = q_long(f->db, "SELECT count(*) FROM points WHERE scan_id = %ld", id);
    assert_true(kept >= 5 && kept < st.total);
    assert_true(st.done <= kept + 1);
}

static void a_failed_fit_leaves_the_scan_done(void **state)
{
    (void)state;
    char db[128], err[GD_ERRLEN];
    snprintf(db, sizeof db, "%s/refit.db", dir);
    gd_config c;
    gd_store *s;
    gd_plan p;
    long id = new_scan_in(db, &c, &s, &p);
    gd_meas m = {1e-9, 1e-12, 1e-9, 1e-3, 0, 1e-4, 0, 0};
    for (long k = 0; k < 2; k++)
        assert_int_equal(gd_store_point(s, id, k, &p.pts[k], &m, err, sizeof err), 0);
    assert_int_equal(gd_store_point(s, id, 1, &p.pts[1], &m, err, sizeof err), -1); /* never twice */
    assert_int_equal(gd_store_set_state(s, id, GD_SCAN_FITTING, NULL, err, sizeof err), 0);
    gd_store_close(s);
    gd_plan_free(&p);
    gd_daemon *d;
    assert_int_equal(gd_daemon_open(&d, &c, err, sizeof err), 0);
    assert_int_equal(gd_daemon_wait_idle(d, 120), 0);
    gd_status st;
    gd_status_get(d, &st);
    assert_string_equal(gd_fit_state_name(st.fit_state), "failed");
    assert_int_equal(gd_daemon_close(d, 10), 0);
    char row[512];
    q_text(db, row, "SELECT state FROM scans WHERE id = 1");
    assert_string_equal(row, "done");
    q_text(db, row, "SELECT status || ': ' || coalesce(message, '') FROM fits WHERE scan_id = 1");
    print_message("the fit: %s\n", row);
    assert_true(!strncmp(row, "failed: ", 8) && strlen(row) > 12);
    assert_int_equal(q_long(db, "SELECT count(*) FROM exports"), 0);
    gd_config_free(&c);
}

/* The store's readings below zero go through fit_reading, as gonio fit's
 * do: a stored scan of the virtual sample (values from the simulator, std
 * 2 %) with one point at -4.9 std (noise: fitted as 0) and one at -5.1 std
 * (an error: left out). The fit still converges; its message and the
 * scan's events count the point left out, and the curves have every other
 * point, the noise one at 0. */
static void readings_below_zero_follow_the_one_rule(void **state)
{
    (void)state;
    char db[128], err[GD_ERRLEN], row[512];
    snprintf(db, sizeof db, "%s/negative.db", dir);
    gd_config c;
    gd_store *s;
    gd_plan p;
    long id = new_scan_in(db, &c, &s, &p);
    sim_scene sc;
    sim_scene_default(&sc);
    assert_int_equal(sim_ndf_parse("gauss:sigma=10", &sc.ndf, err, sizeof err), 0);
    sc.detector = atan(2.5 / 286.5);
    sc.divergence = 0.1 * DEG;
    sim_point *pts = calloc(p.n, sizeof *pts);
    assert_non_null(pts);
    for (size_t k = 0; k < p.n; k++)
        pts[k] = (sim_point){p.pts[k].side, p.pts[k].ti_deg * DEG, p.pts[k].ts_deg * DEG, 0};
    sim_opts so = {0};
    sim_result sr;
    assert_int_equal(sim_run(&sc, &so, pts, p.n, &sr, err, sizeof err), 0);
    size_t noise = 0, bad = 0; /* the two dimmest points */
    for (size_t k = 0; k < p.n; k++)
        if (sr.bsdf[k] < sr.bsdf[noise])
            noise = k;
    bad = noise == 0;
    for (size_t k = 0; k < p.n; k++)
        if (k != noise && sr.bsdf[k] < sr.bsdf[bad])
            bad = k;
    for (size_t k = 0; k < p.n; k++) {
        double sd = 0.02 * sr.bsdf[k] + 1e-6, v = k == noise ? -4.9 * sd : k == bad ? -5.1 * sd : sr.bsdf[k];
        gd_meas m = {1e-6, 1e-9, 0, 1e-3, v, sd, 0, 0};
        assert_int_equal(gd_store_point(s, id, (long)k, &p.pts[k], &m, err, sizeof err), 0);
    }
    sim_result_free(&sr);
    free(pts);
    assert_int_equal(gd_store_set_state(s, id, GD_SCAN_FITTING, NULL, err, sizeof err), 0);
    gd_store_close(s);
    gd_daemon *d;
    assert_int_equal(gd_daemon_open(&d, &c, err, sizeof err), 0);
    assert_int_equal(gd_daemon_wait_idle(d, 600), 0);
    assert_int_equal(gd_daemon_close(d, 10), 0);
    q_text(db, row, "SELECT status || ': ' || message FROM fits WHERE scan_id = 1");
    print_message("the fit: %s\n", row);
    assert_int_equal(strncmp(row, "converged: ", 11), 0);
    assert_non_null(strstr(row, "; 1 point left out: below zero by more than 5 std of the noise"));
    q_text(db, row, "SELECT message FROM events WHERE scan_id = 1 AND level = 'warning'");
    assert_string_equal(row, "1 point left out: below zero by more than 5 std of the noise");
    assert_int_equal(q_long(db, "SELECT count(*) FROM curves"), (long)p.n - 1);
    const gd_point *pn = &p.pts[noise], *pb = &p.pts[bad];
    assert_int_equal(q_long(db, "SELECT count(*) FROM curves WHERE side = '%c' AND abs(incidence - %.17g) < 1e-9"
                                " AND abs(theta_s - %.17g) < 1e-9 AND measured = 0", pn->side == SIM_SIDE_T ? 'T' : 'R', pn->ti_deg, pn->ts_deg),
                     1);
    assert_int_equal(q_long(db, "SELECT count(*) FROM curves WHERE side = '%c' AND abs(incidence - %.17g) < 1e-9"
                                " AND abs(theta_s - %.17g) < 1e-9",
                            pb->side == SIM_SIDE_T ? 'T' : 'R', pb->ti_deg, pb->ts_deg),
                     0);
    gd_plan_free(&p);
    gd_config_free(&c);
}

/* goniod stopping during a fit cancels it at once (no 30 s wait, nothing
 * of it stored) and the scan stays "fitting"; the next start fits it. */
static void a_stop_mid_fit_cancels_it_and_the_next_start_fits(void **state)
{
    lab_fixture *f = *state;
    char err[GD_ERRLEN], text[512];
    long id;
    assert_int_equal(gd_scan_start(f->d, request, &id, err, sizeof err), GD_OK);
    gd_status st;
    double end = drv_now() + 600;
    do { /* the fit under way: a few evaluations in */
        drv_sleep(0.002);
        gd_status_get(f->d, &st);
        if (st.fit_state == GD_FIT_DONE || drv_now() > end)
            fail_msg("the fit was not caught running (fit %s)", gd_fit_state_name(st.fit_state));
    } while (st.fit_state != GD_FIT_RUNNING || st.fit_evaluations < 2);
    double t0 = drv_now();
    assert_int_equal(gd_daemon_close(f->d, 60), 0); /* 0: the fit thread ended, not left behind */
    print_message("closed %.2f s after the stop, at fit evaluation %d\n", drv_now() - t0, st.fit_evaluations);
    q_text(f->db, text, "SELECT state FROM scans WHERE id = 1");
    assert_string_equal(text, "fitting");
    assert_int_equal(q_long(f->db, "SELECT count(*) FROM fits"), 0);
    assert_int_equal(gd_daemon_open(&f->d, &f->cfg, err, sizeof err), 0);
    assert_int_equal(gd_daemon_wait_idle(f->d, 600), 0);
    q_text(f->db, text, "SELECT state FROM scans WHERE id = 1");
    assert_string_equal(text, "done");
    q_text(f->db, text, "SELECT status FROM fits WHERE scan_id = 1");
    assert_string_equal(text, "converged");
    assert_int_equal(q_long(f->db, "SELECT count(*) FROM fits"), 1);
}

/* Storing a fit and the scan's "done" are one transaction: a reader on
 * another connection never sees a fit of a scan still "fitting" (the e2e
 * test once did, between two transactions, on a slow machine). */
/* The BSDF files handed out are the latest fit's: once a later fit
 * (a refit that failed) has none, an earlier fit's are not served as the
 * scan's (they were: the newest fit that had the file won). */
static void exports_are_the_latest_fits(void **state)
{
    (void)state;
    char db[128], err[GD_ERRLEN], name[128];
    snprintf(db, sizeof db, "%s/latest.db", dir);
    gd_config c;
    gd_store *s;
    gd_plan p;
    long id = new_scan_in(db, &c, &s, &p), fit_id;
    char text[] = "VERSION 0.2\n";
    gd_export x = {"ssdd", "air-glass", "both", "first.ssdd", text, sizeof text - 1};
    assert_int_equal(gd_store_set_state(s, id, GD_SCAN_FITTING, NULL, err, sizeof err), 0);
    assert_int_equal(gd_store_fit(s, id, NULL, NULL, 0, &x, 1, FIT_CONVERGED, "ok", 0, &fit_id, err, sizeof err), 0);
    char *content = NULL;
    size_t len;
    assert_int_equal(gd_store_export(s, id, "ssdd", "air-glass", "", &content, &len, name, sizeof name, err,
                                     sizeof err), 0);
    assert_string_equal(name, "first.ssdd");
    free(content);
    content = NULL;
    assert_int_equal(gd_store_fit(s, id, NULL, NULL, 0, NULL, 0, FIT_FAILED, "refit failed", 0, &fit_id, err,
                                  sizeof err), 0);
    assert_int_equal(gd_store_export(s, id, "ssdd", "air-glass", "", &content, &len, name, sizeof name, err,
                                     sizeof err), 1);
    assert_null(content);
    gd_store_close(s);
    gd_plan_free(&p);
    gd_config_free(&c);
}

static void a_stored_fit_and_done_are_one_step(void **state)
{
    (void)state;
    char db[128], err[GD_ERRLEN], row[512];
    snprintf(db, sizeof db, "%s/onestep.db", dir);
    gd_config c;
    gd_store *s;
    gd_plan p;
    long id = new_scan_in(db, &c, &s, &p), fit_id;
    assert_int_equal(gd_store_set_state(s, id, GD_SCAN_FITTING, NULL, err, sizeof err), 0);
    assert_int_equal(gd_store_fit(s, id, NULL, NULL, 0, NULL, 0, FIT_FAILED, "no points", 0, &fit_id, err, sizeof err),
                     0);
    q_text(db, row, "SELECT state || ' ' || (finished IS NOT NULL) FROM scans WHERE id = 1");
    assert_string_equal(row, "done 1");
    assert_int_equal(q_long(db, "SELECT count(*) FROM fits WHERE scan_id = %ld", id), 1);
    gd_store_close(s);
    gd_plan_free(&p);
    gd_config_free(&c);
}

/* ---- goniod as a program: SIGKILL mid-scan, restart, resume ---- */
static void goniod_killed_mid_scan_resumes_without_loss(void **s)
{
    (void)s;
    const char *goniod = goniod_bin();
    char cfg[128], req[128], db[128];
    lab_files("kill", cfg, db);
    snprintf(req, sizeof req, "%s/kill.json", dir);
    write_text(req, request);
    const char *run[] = {goniod, "-c", cfg, "--scan", req, NULL};
    pid_t pid = spawn(run);
    long had = points_when(db, 10, 120);
    assert_true(had >= 10);
    kill(pid, SIGKILL);
    assert_int_equal(finish(pid, 10), 128 + SIGKILL);
    long kept = q_long(db, "SELECT count(*) FROM points");
    assert_true(kept >= had);
    char state[512];
    q_text(db, state, "SELECT state FROM scans WHERE id = 1");
    assert_string_equal(state, "measuring"); /* as the kill left it */
    /* a restart marks it interrupted; --resume continues it */
    const char *again[] = {goniod, "-c", cfg, "--exit-when-idle", NULL};
    assert_int_equal(finish(spawn(again), 60), 0);
    q_text(db, state, "SELECT state FROM scans WHERE id = 1");
    assert_string_equal(state, "interrupted");
    const char *resume[] = {goniod, "-c", cfg, "--resume", "1", "--exit-when-idle", NULL};
    assert_int_equal(finish(spawn(resume), 600), 0);
    q_text(db, state, "SELECT state FROM scans WHERE id = 1");
    assert_string_equal(state, "done");
    long total = q_long(db, "SELECT total FROM scans WHERE id = 1");
    assert_int_equal(q_long(db, "SELECT count(*) FROM points WHERE scan_id = 1"), total);
    assert_int_equal(q_long(db, "SELECT count(DISTINCT seq) FROM points WHERE scan_id = 1"), total);
    assert_int_equal(q_long(db, "SELECT max(seq) FROM points WHERE scan_id = 1"), total - 1);
    /* fresh dark and reference for the second segment */
    assert_int_equal(q_long(db, "SELECT count(*) FROM readings WHERE segment = 2"), 2);
    q_text(db, state, "PRAGMA integrity_check");
    assert_string_equal(state, "ok");
    print_message("killed at %ld points, resumed to %ld\n", kept, total);
    /* SIGTERM: a graceful stop that leaves the scan resumable */
    char db2[128];
    lab_files("term", cfg, db2);
    pid = spawn(run);
    assert_true(points_when(db2, 5, 120) >= 5);
    kill(pid, SIGTERM);
    assert_int_equal(finish(pid, 60), 0);
    q_text(db2, state, "SELECT state || ': ' || reason FROM scans WHERE id = 1");
    assert_non_null(strstr(state, "interrupted: goniod stopped"));
    /* a bad config: exit 2 before anything is opened */
    write_text(cfg, "[daemon]\ndatabase = x.db\nfrobnicate = 1\n");
    const char *check[] = {goniod, "-c", cfg, NULL};
    assert_int_equal(finish(spawn(check), 30), 2);
}

/* Type=notify: READY=1 once open, STOPPING=1 on the way out, to the
 * datagram socket systemd names in NOTIFY_SOCKET. */
static void goniod_notifies_systemd(void **s)
{
    (void)s;
    const char *goniod = goniod_bin();
    char sock[96], db[128], cfg[128];
    snprintf(sock, sizeof sock, "%s/notify", dir);
    lab_files("notify", cfg, db);
    int fd = socket(AF_UNIX, SOCK_DGRAM, 0);
    struct sockaddr_un sa = {.sun_family = AF_UNIX};
    snprintf(sa.sun_path, sizeof sa.sun_path, "%s", sock);
    assert_int_equal(bind(fd, (struct sockaddr *)&sa, sizeof sa), 0);
    setenv("NOTIFY_SOCKET", sock, 1);
    const char *run[] = {goniod, "-c", cfg, "--exit-when-idle", NULL};
    assert_int_equal(finish(spawn(run), 60), 0);
    unsetenv("NOTIFY_SOCKET");
    char all[1024] = "", msg[256];
    ssize_t n;
    while ((n = recv(fd, msg, sizeof msg - 1, MSG_DONTWAIT)) > 0) {
        msg[n] = '\0';
        strncat(all, msg, sizeof all - strlen(all) - 2);
        strcat(all, "|");
    }
    close(fd);
    print_message("notifications: %s\n", all);
    char *ready = strstr(all, "READY=1|"), *stopping = strstr(all, "STOPPING=1|");
    assert_non_null(ready);
    assert_non_null(stopping);
    assert_true(ready < stopping);
}

int main(void)
{
    if (td_make(dir, sizeof dir, "goniod-test"))
        return 1;
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(plans_are_serpentine_and_avoid_the_blind_zone),
        cmocka_unit_test(bad_requests_are_named),
        cmocka_unit_test(bad_configs_name_file_and_line),
        cmocka_unit_test(every_state_round_trips_through_its_one_name),
        cmocka_unit_test(an_unknown_stored_state_is_an_error),
        cmocka_unit_test_setup_teardown(the_family_table_names_the_models, setup_nofit, teardown),
        cmocka_unit_test_setup_teardown(a_scan_measures_stores_and_fits_the_virtual_sample, setup_fit, teardown),
        cmocka_unit_test_setup_teardown(the_running_estimate_follows_the_scan, setup_fit_checked, teardown),
        cmocka_unit_test_setup_teardown(the_interlock_pauses_until_closed_and_resumed, setup_nofit, teardown),
        cmocka_unit_test_setup_teardown(pause_and_abort_on_request_keep_the_points, setup_nofit, teardown),
        cmocka_unit_test_setup_teardown(a_driver_fault_fails_the_scan_and_keeps_its_points, setup_unplug, teardown),
        cmocka_unit_test_setup_teardown(a_shutter_that_does_not_close_fails_the_scan, setup_nofit, teardown),
        cmocka_unit_test(a_failed_fit_leaves_the_scan_done),
        cmocka_unit_test(readings_below_zero_follow_the_one_rule),
        cmocka_unit_test(a_stored_fit_and_done_are_one_step),
        cmocka_unit_test(exports_are_the_latest_fits),
        cmocka_unit_test_setup_teardown(a_stop_mid_fit_cancels_it_and_the_next_start_fits, setup_fit, teardown),
        cmocka_unit_test(goniod_killed_mid_scan_resumes_without_loss),
        cmocka_unit_test(goniod_notifies_systemd),
    };
    int rc = cmocka_run_group_tests(tests, NULL, NULL);
    td_remove(dir);
    return rc;
}
