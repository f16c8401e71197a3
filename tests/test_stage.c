/* test_stage.c - the motion rules every stage obeys (stage.c), on the
 * in-process mock: backlash approach from below, settle time, soft limits,
 * the position check, alarms, a stuck stage and a stage that stops
 * answering; every failure a message, none blocking past its timeout. Two
 * stages moved at once, each by the same rules. And the mock backend's
 * own status lag. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "mock_stage.h"

static drv_stage open_named(const char *section, const char *fault, const char *time_scale)
{
    drv_kv kv = {.section = section};
    drv_kv_add(&kv, "time_scale", time_scale);
    drv_kv_add(&kv, "settle_s", "0.02");
    drv_kv_add(&kv, "poll_s", "0.001");
    drv_kv_add(&kv, "move_timeout_s", "0.5");
    drv_kv_add(&kv, "fault", fault);
    drv_stage st;
    char err[DRV_ERRLEN];
    if (mock_stage_open(&kv, &st, err, sizeof err))
        fail_msg("open: %s", err);
    return st;
}

static drv_stage open_mock(const char *fault)
{
    return open_named("stage.mock", fault, "100");
}

static void backlash_and_settle(void **s)
{
    (void)s;
    drv_stage st = open_mock("none");
    mock_stage *m = st.hw;
    char err[DRV_ERRLEN];
    assert_int_equal(drv_stage_home(&st, err, sizeof err), 0);
    double t0 = drv_now();
    assert_int_equal(drv_stage_move(&st, 10, err, sizeof err), 0);
    assert_true(drv_now() - t0 >= 0.02); /* settled before the check */
    assert_int_equal(drv_stage_move(&st, 5, err, sizeof err), 0);
    assert_int_equal(drv_stage_move(&st, 7, err, sizeof err), 0);
    /* home, 10 straight up, 5 via 4.5 (from below), 7 straight up */
    long want[] = {0, 1000, 450, 500, 700};
    assert_int_equal(m->n_log, 5);
    for (int k = 0; k < 5; k++)
        assert_int_equal(m->log[k], want[k]);
    double at;
    assert_int_equal(drv_stage_position(&st, &at, err, sizeof err), 0);
    assert_true(fabs(at - 7) < 0.01);
    assert_int_equal(drv_stage_move(&st, -90.5, err, sizeof err), -1);
    assert_non_null(strstr(err, "soft limits"));
    drv_stage_close(&st);
}

static void faults_are_errors(void **s)
{
    (void)s;
    struct { const char *fault, *msg; } c[] = {
        {"stuck", "did not finish"}, {"drift", "after homing"}, {"alarm", "[stage.mock] stage alarm 0x30 during"}, {"timeout", "no answer"}};
    for (size_t k = 0; k < sizeof c / sizeof c[0]; k++) {
        drv_stage st = open_mock(c[k].fault);
        char err[DRV_ERRLEN] = "";
        double t0 = drv_now();
        int rc = drv_stage_home(&st, err, sizeof err);
        if (rc == 0)
            rc = drv_stage_move(&st, 20, err, sizeof err) || drv_stage_move(&st, 10, err, sizeof err);
        print_message("%-8s -> %s\n", c[k].fault, err);
        assert_true(rc != 0);
        assert_non_null(strstr(err, c[k].msg));
        assert_true(drv_now() - t0 < 3.0);
        drv_stage_close(&st);
    }
}

static void bad_fault_setting(void **s)
{
    (void)s;
    const char *bad[][2] = {{"fault", "gremlins"}, {"status_lag_s", "-0.1"}, {"status_lag_s", "soon"}};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        drv_kv kv = {.section = "stage.mock"};
        drv_kv_add(&kv, bad[k][0], bad[k][1]);
        drv_stage st;
        char err[DRV_ERRLEN];
        assert_int_equal(mock_stage_open(&kv, &st, err, sizeof err), -1);
        assert_non_null(strstr(err, bad[k][0]));
    }
}

/* The backend's raw status with status_lag_s: it shows the motion as it
 * was the lag ago, the position as it is. Only lower bounds on time (a
 * slow machine makes them easier to meet): the status cannot show a
 * change before the lag has passed. */
static void status_lags_the_motion(void **s)
{
    (void)s;
    const double lag = 0.3, scale = 10, T = 3.25 / scale; /* 6000 steps at 2000 Hz, ramps of 0.25 s */
    drv_kv kv = {.section = "stage.mock"};
    drv_kv_add(&kv, "time_scale", "10");
    drv_kv_add(&kv, "status_lag_s", "0.3");
    drv_stage st;
    char err[DRV_ERRLEN];
    if (mock_stage_open(&kv, &st, err, sizeof err))
        fail_msg("open: %s", err);
    const drv_stage_hw *hw = st.ops;
    double w0 = drv_now(), first_moving = 0, stopped = 0;
    assert_int_equal(hw->start_move(st.hw, 6000, err, sizeof err), 0);
    int early = 0, early_moved = 0, moving, alarm;
    long code, x;
    for (;;) {
        assert_int_equal(hw->status(st.hw, &moving, &alarm, &code, err, sizeof err), 0);
        assert_int_equal(hw->read_steps(st.hw, &x, err, sizeof err), 0);
        double r1 = drv_now();
        if (r1 < w0 + lag) {
            early++;
            assert_false(moving); /* still the time before the start */
            early_moved += x > 0;
        }
        if (moving && !first_moving)
            first_moving = r1;
        if (first_moving && !moving) {
            stopped = r1;
            assert_int_equal(x, 6000);
            break;
        }
        assert_true(r1 - w0 < 10);
        drv_sleep(0.002);
    }
    print_message("lag %.0f ms: %d readings inside it (%d moved), moving seen after %.3f s, stopped after %.3f s\n",
                  lag * 1e3, early, early_moved, first_moving - w0, stopped - w0);
    assert_true(first_moving - w0 >= lag);
    assert_true(stopped - w0 >= T + lag);
    assert_true(early_moved > 0);
    drv_stage_close(&st);

    /* an alarm shows late too */
    drv_kv_add(&kv, "fault", "alarm");
    if (mock_stage_open(&kv, &st, err, sizeof err))
        fail_msg("open: %s", err);
    hw = st.ops;
    assert_int_equal(hw->start_home(st.hw, err, sizeof err), 0);
    w0 = drv_now();
    assert_int_equal(hw->start_move(st.hw, 100, err, sizeof err), 0);
    do {
        assert_int_equal(hw->status(st.hw, &moving, &alarm, &code, err, sizeof err), 0);
        assert_true(drv_now() - w0 < 10);
    } while (!alarm);
    assert_true(drv_now() - w0 >= lag);
    assert_int_equal(code, 0x30);
    drv_stage_close(&st);
}

/* The driver's start handshake on a stage whose status lags its motion
 * (20 ms, as controllers on their own cycle do): every move arrives; and
 * a start that never shows is an error after start_timeout_s. */
static void moves_wait_for_a_lagging_status(void **s)
{
    (void)s;
    drv_kv kv = {.section = "stage.lag"};
    drv_kv_add(&kv, "time_scale", "20");
    drv_kv_add(&kv, "status_lag_s", "0.02");
    drv_kv_add(&kv, "settle_s", "0");
    drv_kv_add(&kv, "poll_s", "0.001");
    drv_kv_add(&kv, "start_timeout_s", "0.2");
    drv_kv_add(&kv, "start_deg", "12.32");
    drv_stage st;
    char err[DRV_ERRLEN];
    if (mock_stage_open(&kv, &st, err, sizeof err))
        fail_msg("open: %s", err);
    if (drv_stage_home(&st, err, sizeof err))
        fail_msg("home from 12.32 deg: %s", err);
    assert_true(fabs(st.last_deg) < 0.01);
    if (drv_stage_home(&st, err, sizeof err)) /* from home: no motion shows, the position decides */
        fail_msg("home from 0: %s", err);
    double targets[] = {10, 10.02, 9.5, -30, -30, 45.01};
    for (size_t k = 0; k < sizeof targets / sizeof targets[0]; k++) {
        double at;
        if (drv_stage_move(&st, targets[k], err, sizeof err))
            fail_msg("move to %g: %s", targets[k], err);
        assert_int_equal(drv_stage_position(&st, &at, err, sizeof err), 0);
        assert_true(fabs(at - targets[k]) <= 0.01);
    }
    drv_stage_close(&st);
    /* a controller that takes the start and never begins it */
    drv_kv deaf = kv;
    drv_kv_add(&deaf, "fault", "deaf");
    assert_int_equal(mock_stage_open(&deaf, &st, err, sizeof err), 0);
    assert_int_equal(drv_stage_home(&st, err, sizeof err), -1);
    print_message("deaf homing: %s\n", err);
    assert_non_null(strstr(err, "[stage.lag] homing did not start within 0.2 s (start_timeout_s)"));
    st.homed = 1;
    double t0 = drv_now();
    assert_int_equal(drv_stage_move(&st, 20, err, sizeof err), -1);
    print_message("deaf move: %s\n", err);
    assert_non_null(strstr(err, "[stage.lag] move to 20.0000 deg did not start within 0.2 s"));
    assert_true(drv_now() - t0 < 3); /* bounded by the start timeout, not the move timeout */
    drv_stage_close(&st);
}

/* Two stages at once: both started before either finished (the second
 * start within a few ms of the first, each move taking about 0.4 s),
 * each by the one-stage rules (a higher target straight up, a lower one
 * approached from below), and a target outside one stage's limits moves
 * neither. */
static void a_pair_moves_both_at_once(void **s)
{
    (void)s;
    drv_stage a = open_named("stage.a", "none", "5"), b = open_named("stage.b", "none", "5");
    mock_stage *ma = a.hw, *mb = b.hw;
    char err[DRV_ERRLEN];
    assert_int_equal(drv_stage_home(&a, err, sizeof err), 0);
    assert_int_equal(drv_stage_home(&b, err, sizeof err), 0);
    double t0 = drv_now();
    if (drv_stage_move_pair(&a, 40, &b, 30, err, sizeof err))
        fail_msg("pair: %s", err);
    double took = drv_now() - t0;
    print_message("pair of moves: %.3f s, starts %.4f s apart\n", took, fabs(ma->t0 - mb->t0));
    assert_true(took >= 0.3);               /* 40 deg at 20 deg/s, time scale 5: the motion was waited for */
    assert_true(fabs(ma->t0 - mb->t0) < 0.1); /* started together, not one after the other */
    double at;
    assert_int_equal(drv_stage_position(&a, &at, err, sizeof err), 0);
    assert_true(fabs(at - 40) <= 0.01);
    assert_int_equal(drv_stage_position(&b, &at, err, sizeof err), 0);
    assert_true(fabs(at - 30) <= 0.01);
    assert_int_equal(drv_stage_move_pair(&a, 50, &b, 5, err, sizeof err), 0);
    long want_a[] = {0, 4000, 5000}, want_b[] = {0, 3000, 450, 500};
    assert_int_equal(ma->n_log, 3);
    assert_int_equal(mb->n_log, 4);
    for (int k = 0; k < 3; k++)
        assert_int_equal(ma->log[k], want_a[k]);
    for (int k = 0; k < 4; k++)
        assert_int_equal(mb->log[k], want_b[k]);
    assert_int_equal(drv_stage_move_pair(&a, 10, &b, 500, err, sizeof err), -1);
    print_message("out of limits: %s\n", err);
    assert_non_null(strstr(err, "[stage.b] target 500 deg outside the soft limits"));
    assert_int_equal(ma->n_log, 3); /* a did not start */
    drv_stage_close(&a);
    drv_stage_close(&b);
}

/* One of a pair fails (an alarm): the error names it, and the other,
 * still under way, is stopped short of its target. */
static void a_pair_failure_stops_the_other(void **s)
{
    (void)s;
    drv_stage a = open_named("stage.a", "none", "5"), b = open_named("stage.b", "alarm", "5");
    mock_stage *ma = a.hw;
    char err[DRV_ERRLEN];
    assert_int_equal(drv_stage_home(&a, err, sizeof err), 0);
    assert_int_equal(drv_stage_home(&b, err, sizeof err), 0);
    assert_int_equal(drv_stage_move_pair(&a, 60, &b, 30, err, sizeof err), -1);
    print_message("pair with an alarm: %s\n", err);
    assert_non_null(strstr(err, "[stage.b] stage alarm 0x30 during move; [stage.a] stopped"));
    assert_false(a.have_last); /* where it stopped is not known until read */
    double at;
    assert_int_equal(drv_stage_position(&a, &at, err, sizeof err), 0);
    assert_false(ma->moving);
    assert_true(at < 59);
    drv_stage_close(&a);
    drv_stage_close(&b);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(backlash_and_settle),
        cmocka_unit_test(faults_are_errors),
        cmocka_unit_test(bad_fault_setting),
        cmocka_unit_test(status_lags_the_motion),
        cmocka_unit_test(moves_wait_for_a_lagging_status),
        cmocka_unit_test(a_pair_moves_both_at_once),
        cmocka_unit_test(a_pair_failure_stops_the_other),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
