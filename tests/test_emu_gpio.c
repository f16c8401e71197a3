/* test_emu_gpio.c - the real GPIO driver (libgpiod v1) against an emulated
 * chip (tests/emu/emu_gpio.c) under umockdev-wrapper: lines found by name
 * and by offset, outputs requested in the safe state, active-low lines,
 * the shutter refused on an open door, interlock edges seen through the
 * kernel's event records (with debounce), a line held by another consumer,
 * and a chip that vanishes reading as an open interlock. */
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#include <cmocka.h>

#include "drv.h"
#include "emu/emu_gpio.h"
#include "io.h"

enum { SHUTTER, SPARE, INTERLOCK, SOURCE, NLINES };
static const char *const names[NLINES] = {"shutter", "", "interlock", "source"};

static int setup(void **state)
{
    emu_gpio *e = emu_gpio_new(NLINES, names);
    if (!e)
        return -1;
    emu_gpio_drive(e, INTERLOCK, 0); /* the door switch pulls low when closed */
    *state = e;
    return 0;
}

static int teardown(void **state)
{
    emu_gpio_free(*state);
    return 0;
}

/* The usual wiring: source by offset, an active-low interlock. */
static int open_io(drv_io *io, const char *shutter_active_low, char *err, size_t errlen)
{
    drv_kv kv = {.section = "io.gpio"};
    drv_kv_add(&kv, "chip", "gpiochip0");
    drv_kv_add(&kv, "source", "3");
    drv_kv_add(&kv, "interlock_active_low", "1");
    drv_kv_add(&kv, "shutter_active_low", shutter_active_low);
    drv_kv_add(&kv, "debounce_ms", "10");
    return drv_io_gpiod_open(&kv, io, err, errlen);
}

static void lines_open_in_the_safe_state(void **state)
{
    emu_gpio *e = *state;
    drv_io io;
    char err[DRV_ERRLEN];
    int out, closed;
    assert_int_equal(open_io(&io, "1", err, sizeof err), 0);
    assert_true(emu_gpio_requested(e, SHUTTER, &out) && out);
    assert_true(emu_gpio_requested(e, SOURCE, &out) && out);
    assert_true(emu_gpio_requested(e, INTERLOCK, &out) && !out);
    assert_false(emu_gpio_requested(e, SPARE, &out));
    assert_int_equal(emu_gpio_level(e, SHUTTER), 1); /* active low: closed is high */
    assert_int_equal(emu_gpio_level(e, SOURCE), 0);
    assert_int_equal(drv_io_interlock(&io, &closed, err, sizeof err), 0);
    assert_true(closed);
    assert_int_equal(drv_io_shutter_open(&io, err, sizeof err), 0);
    assert_int_equal(emu_gpio_level(e, SHUTTER), 0);
    assert_int_equal(drv_io_source(&io, 1, err, sizeof err), 0);
    assert_int_equal(emu_gpio_level(e, SOURCE), 1);
    assert_int_equal(drv_io_shutter_close(&io, err, sizeof err), 0);
    assert_int_equal(emu_gpio_level(e, SHUTTER), 1);
    drv_io_close(&io);
}

static void shutter_stays_closed_on_an_open_door(void **state)
{
    emu_gpio *e = *state;
    drv_io io;
    char err[DRV_ERRLEN];
    int closed;
    assert_int_equal(open_io(&io, "0", err, sizeof err), 0);
    emu_gpio_drive(e, INTERLOCK, 1); /* door open */
    assert_int_equal(drv_io_interlock(&io, &closed, err, sizeof err), 0);
    assert_false(closed);
    assert_int_equal(drv_io_shutter_open(&io, err, sizeof err), -1);
    assert_non_null(strstr(err, "interlock open"));
    assert_int_equal(emu_gpio_level(e, SHUTTER), 0);
    drv_io_close(&io);
}

typedef struct {
    emu_gpio *e;
    int levels[4], n;
} edges;

/* Drives the interlock through a few levels 50 ms after the wait began,
 * 1 ms apart (a bouncing contact). */
static void *drive_later(void *arg)
{
    edges *x = arg;
    struct timespec d = {0, 50000000}, b = {0, 1000000};
    nanosleep(&d, NULL);
    for (int i = 0; i < x->n; i++) {
        emu_gpio_drive(x->e, INTERLOCK, x->levels[i]);
        nanosleep(&b, NULL);
    }
    return NULL;
}

static void wait_with(emu_gpio *e, drv_io *io, edges x, double timeout, int *changed, int *closed)
{
    pthread_t t;
    char err[DRV_ERRLEN];
    x.e = e;
    assert_int_equal(pthread_create(&t, NULL, drive_later, &x), 0);
    int rc = drv_io_wait_edge(io, timeout, changed, closed, err, sizeof err);
    pthread_join(t, NULL);
    if (rc)
        fail_msg("wait: %s", err);
}

static void interlock_edges_are_seen_and_debounced(void **state)
{
    emu_gpio *e = *state;
    drv_io io;
    char err[DRV_ERRLEN];
    int changed, closed;
    assert_int_equal(open_io(&io, "0", err, sizeof err), 0);
    double t0 = drv_now();
    wait_with(e, &io, (edges){.levels = {1}, .n = 1}, 5.0, &changed, &closed); /* the door opens */
    assert_true(changed);
    assert_false(closed);
    assert_true(drv_now() - t0 < 4.0); /* woken by the edge, not the timeout */
    wait_with(e, &io, (edges){.levels = {0, 1, 0}, .n = 3}, 5.0, &changed, &closed); /* closes, bouncing */
    assert_true(changed);
    assert_true(closed);
    /* a glitch that settles back where it was is no edge: the wait times out */
    wait_with(e, &io, (edges){.levels = {1, 0}, .n = 2}, 0.3, &changed, &closed);
    assert_false(changed);
    assert_true(closed);
    drv_io_close(&io);
}

static void busy_line_and_missing_names_are_named(void **state)
{
    emu_gpio *e = *state;
    drv_io io;
    char err[DRV_ERRLEN];
    drv_kv kv = {.section = "io.gpio"};
    drv_kv_add(&kv, "interlock", "door");
    assert_int_equal(drv_io_gpiod_open(&kv, &io, err, sizeof err), -1);
    assert_non_null(strstr(err, "interlock = 'door' is no line on the chip"));
    emu_gpio_hold(e, SHUTTER);
    assert_int_equal(open_io(&io, "0", err, sizeof err), -1);
    print_message("held line: %s\n", err);
    assert_non_null(strstr(err, "gpio shutter: Device or resource busy"));
}

static void a_vanished_chip_reads_as_an_open_door(void **state)
{
    emu_gpio *e = *state;
    drv_io io;
    char err[DRV_ERRLEN];
    int closed = 1, changed;
    assert_int_equal(open_io(&io, "0", err, sizeof err), 0);
    emu_gpio_unplug(e);
    assert_int_equal(drv_io_interlock(&io, &closed, err, sizeof err), -1);
    assert_false(closed);
    assert_non_null(strstr(err, "No such device"));
    closed = 1;
    assert_int_equal(drv_io_wait_edge(&io, 0.1, &changed, &closed, err, sizeof err), -1);
    assert_false(closed);
    assert_int_equal(drv_io_shutter_open(&io, err, sizeof err), -1);
    drv_io_close(&io);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup_teardown(lines_open_in_the_safe_state, setup, teardown),
        cmocka_unit_test_setup_teardown(shutter_stays_closed_on_an_open_door, setup, teardown),
        cmocka_unit_test_setup_teardown(interlock_edges_are_seen_and_debounced, setup, teardown),
        cmocka_unit_test_setup_teardown(busy_line_and_missing_names_are_named, setup, teardown),
        cmocka_unit_test_setup_teardown(a_vanished_chip_reads_as_an_open_door, setup, teardown),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
