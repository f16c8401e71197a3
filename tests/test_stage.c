/* test_stage.c - the motion rules every stage obeys (stage.c), on the
 * in-process mock: backlash approach from below, settle time, soft limits,
 * the position check, alarms, a stuck stage and a stage that stops
 * answering; every failure a message, none blocking past its timeout. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "mock/mock_stage.h"

static drv_stage open_mock(const char *fault)
{
    drv_kv kv = {.section = "stage.mock"};
    drv_kv_add(&kv, "time_scale", "100");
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
    drv_kv kv = {.section = "stage.mock"};
    drv_kv_add(&kv, "fault", "gremlins");
    drv_stage st;
    char err[DRV_ERRLEN];
    assert_int_equal(mock_stage_open(&kv, &st, err, sizeof err), -1);
    assert_non_null(strstr(err, "fault"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(backlash_and_settle),
        cmocka_unit_test(faults_are_errors),
        cmocka_unit_test(bad_fault_setting),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
