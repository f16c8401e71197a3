/* test_io.c - the safety rules (io.c) on the mock io: the shutter opens
 * only on a closed interlock, edges arrive within their timeout, a lost
 * line reads as an open interlock, bad scripts are refused. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "mock_io.h"

static drv_io open_io(const char *start, const char *script, const char *lose)
{
    drv_kv kv = {.section = "io.mock"};
    drv_kv_add(&kv, "interlock", start);
    drv_kv_add(&kv, "script", script);
    drv_kv_add(&kv, "time_scale", "10");
    if (lose)
        drv_kv_add(&kv, "lose_line_at", lose);
    drv_io io;
    char err[DRV_ERRLEN];
    if (mock_io_open(&kv, &io, err, sizeof err))
        fail_msg("open: %s", err);
    return io;
}

static void shutter_follows_interlock(void **s)
{
    (void)s;
    drv_io io = open_io("open", "1:closed,3:open", NULL);
    mock_io *m = io.hw;
    char err[DRV_ERRLEN];
    assert_int_equal(drv_io_shutter_open(&io, err, sizeof err), -1); /* door open */
    assert_non_null(strstr(err, "interlock open"));
    assert_int_equal(m->shutter, 0);
    int changed, closed;
    assert_int_equal(drv_io_wait_edge(&io, 1.0, &changed, &closed, err, sizeof err), 0);
    assert_true(changed && closed); /* at 0.1 s real */
    assert_int_equal(drv_io_shutter_open(&io, err, sizeof err), 0);
    assert_int_equal(m->shutter, 1);
    assert_int_equal(drv_io_wait_edge(&io, 1.0, &changed, &closed, err, sizeof err), 0);
    assert_true(changed && !closed); /* the door opens at 0.3 s */
    assert_int_equal(drv_io_shutter_close(&io, err, sizeof err), 0);
    assert_int_equal(m->shutter, 0);
    double t0 = drv_now();
    assert_int_equal(drv_io_wait_edge(&io, 0.05, &changed, &closed, err, sizeof err), 0);
    assert_false(changed); /* no more edges: the timeout, not forever */
    assert_true(drv_now() - t0 < 0.5);
    assert_int_equal(drv_io_source(&io, 1, err, sizeof err), 0);
    assert_int_equal(m->source, 1);
    drv_io_close(&io);
}

static void lost_line_reads_open(void **s)
{
    (void)s;
    drv_io io = open_io("closed", "", "0.5");
    char err[DRV_ERRLEN];
    int closed = -1, changed;
    assert_int_equal(drv_io_interlock(&io, &closed, err, sizeof err), 0);
    assert_int_equal(closed, 1);
    assert_int_equal(drv_io_wait_edge(&io, 1.0, &changed, &closed, err, sizeof err), -1); /* lost at 0.05 s */
    assert_int_equal(closed, 0);
    closed = 1;
    assert_int_equal(drv_io_interlock(&io, &closed, err, sizeof err), -1);
    assert_int_equal(closed, 0);
    assert_int_equal(drv_io_shutter_open(&io, err, sizeof err), -1);
    assert_non_null(strstr(err, "lost"));
    drv_io_close(&io);
}

static void bad_scripts_refused(void **s)
{
    (void)s;
    const char *bad[] = {"1:ajar", "2:open,1:closed", "x:open", "1:open;2:closed"};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        drv_kv kv = {.section = "io.mock"};
        drv_kv_add(&kv, "script", bad[k]);
        drv_io io;
        char err[DRV_ERRLEN];
        assert_int_equal(mock_io_open(&kv, &io, err, sizeof err), -1);
        assert_non_null(strstr(err, "script"));
    }
}

/* The real driver without a GPIO chip (this kernel has none): a clean
 * error naming the chip; a bad setting named. */
static void gpiod_without_a_chip(void **s)
{
    (void)s;
    drv_kv kv = {.section = "io.gpio"};
    drv_kv_add(&kv, "chip", "gpiochip7");
    drv_io io;
    char err[DRV_ERRLEN];
    assert_int_equal(drv_io_gpiod_open(&kv, &io, err, sizeof err), -1);
    print_message("no chip: %s\n", err);
    assert_non_null(strstr(err, "gpiochip7"));
    drv_kv bad = {.section = "io.gpio"};
    drv_kv_add(&bad, "debounce_ms", "-3");
    assert_int_equal(drv_io_gpiod_open(&bad, &io, err, sizeof err), -1);
    assert_non_null(strstr(err, "debounce_ms"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(shutter_follows_interlock),
        cmocka_unit_test(lost_line_reads_open),
        cmocka_unit_test(bad_scripts_refused),
        cmocka_unit_test(gpiod_without_a_chip),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
