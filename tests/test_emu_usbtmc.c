/* test_emu_usbtmc.c - the real USBTMC power-meter driver (libusb) against
 * an emulated device (tests/emu/emu_usbtmc.c) under umockdev-wrapper:
 * enumeration by vendor, TMC interface and serial, the kernel driver
 * detached, SCPI settings arriving, readings with their spread, over-range,
 * short transfers, a wrong bTag, a timeout, and an unplug survived by
 * reopening. Every byte goes through libusb's usbfs backend. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "detector.h"
#include "emu/emu_usbtmc.h"

#define VENDOR 0x1313
#define POWER 2.5e-6
#define RIPPLE 3e-9

static int setup(void **state)
{
    emu_usbtmc *e = emu_usbtmc_new(VENDOR, 0x8078, "P0012345", 2);
    if (!e)
        return -1;
    emu_usbtmc_set_power(e, POWER, RIPPLE);
    *state = e;
    return 0;
}

static int teardown(void **state)
{
    emu_usbtmc_free(*state);
    return 0;
}

static int open_meter(drv_detector *d, const char *vendor, const char *serial, char *err, size_t errlen)
{
    drv_kv kv = {.section = "detector.pm"};
    drv_kv_add(&kv, "vendor", vendor);
    drv_kv_add(&kv, "serial", serial);
    drv_kv_add(&kv, "timeout_s", "0.2");
    return drv_detector_usbtmc_open(&kv, d, err, errlen);
}

static drv_detector opened(void)
{
    drv_detector d;
    char err[DRV_ERRLEN];
    if (open_meter(&d, "0x1313", "", err, sizeof err))
        fail_msg("open: %s", err);
    return d;
}

static void finds_the_meter_and_detaches_its_driver(void **state)
{
    emu_usbtmc *e = *state;
    drv_detector d;
    char err[DRV_ERRLEN], idn[128];
    assert_int_equal(open_meter(&d, "0x1314", "", err, sizeof err), -1);
    assert_non_null(strstr(err, "no USBTMC device with vendor 0x1314"));
    assert_int_equal(open_meter(&d, "0x1313", "OTHER", err, sizeof err), -1);
    assert_non_null(strstr(err, "serial OTHER"));
    assert_false(emu_usbtmc_detached(e));
    assert_int_equal(open_meter(&d, "0x1313", "P0012345", err, sizeof err), 0);
    assert_true(emu_usbtmc_detached(e)); /* the kernel's usbtmc driver let go */
    assert_int_equal(drv_detector_identify(&d, idn, sizeof idn, err, sizeof err), 0);
    assert_string_equal(idn, "Emu Instruments,PM-EMU,P0012345,1.0");
    drv_detector_close(&d);
}

static void settings_reach_the_device(void **state)
{
    emu_usbtmc *e = *state;
    drv_detector d = opened();
    char err[DRV_ERRLEN], last[256];
    assert_int_equal(drv_detector_wavelength(&d, 632.8, err, sizeof err), 0);
    assert_true(fabs(emu_usbtmc_wavelength(e) - 632.8) < 1e-9);
    emu_usbtmc_last_command(e, last, sizeof last);
    assert_string_equal(last, "SENS:CORR:WAV 632.800");
    assert_int_equal(drv_detector_averaging(&d, 25, err, sizeof err), 0);
    assert_int_equal(emu_usbtmc_averaging(e), 25);
    assert_int_equal(drv_detector_range(&d, 1e-3, err, sizeof err), 0);
    assert_false(emu_usbtmc_auto_range(e));
    assert_int_equal(drv_detector_range(&d, 0, err, sizeof err), 0);
    assert_true(emu_usbtmc_auto_range(e));
    drv_detector_close(&d);
}

static void readings_zero_and_over_range(void **state)
{
    emu_usbtmc *e = *state;
    drv_detector d = opened();
    char err[DRV_ERRLEN];
    drv_reading r;
    /* three answers P + r, P - r, P (+ 1 nW dark): mean P + dark, std r / sqrt(3) */
    assert_int_equal(drv_detector_read(&d, &r, err, sizeof err), 0);
    assert_true(fabs(r.value - (POWER + 1e-9)) < 1e-15);
    assert_true(fabs(r.std - RIPPLE / sqrt(3.0)) < 1e-3 * RIPPLE);
    assert_false(r.over_range);
    assert_int_equal(drv_detector_zero(&d, err, sizeof err), 0);
    emu_usbtmc_set_power(e, POWER, RIPPLE);
    assert_int_equal(drv_detector_read(&d, &r, err, sizeof err), 0);
    assert_true(fabs(r.value - POWER) < 1e-15);
    assert_int_equal(drv_detector_range(&d, 1e-6, err, sizeof err), 0); /* below the power */
    assert_int_equal(drv_detector_read(&d, &r, err, sizeof err), 0);
    assert_true(r.over_range);
    drv_detector_close(&d);
}

static void short_transfers_are_collected(void **state)
{
    emu_usbtmc *e = *state;
    drv_detector d = opened();
    char err[DRV_ERRLEN], idn[128];
    emu_usbtmc_set_fault(e, EMU_SHORT); /* the answer in pieces of 3 bytes */
    assert_int_equal(drv_detector_identify(&d, idn, sizeof idn, err, sizeof err), 0);
    assert_string_equal(idn, "Emu Instruments,PM-EMU,P0012345,1.0");
    assert_int_equal(emu_usbtmc_clears(e), 0);
    drv_detector_close(&d);
}

static void wrong_tag_and_timeout_clear_the_device(void **state)
{
    emu_usbtmc *e = *state;
    drv_detector d = opened();
    char err[DRV_ERRLEN], idn[128];
    drv_reading r;
    emu_usbtmc_set_fault(e, EMU_WRONG_TAG);
    assert_int_equal(drv_detector_identify(&d, idn, sizeof idn, err, sizeof err), -1);
    assert_non_null(strstr(err, "bTag"));
    assert_int_equal(emu_usbtmc_clears(e), 1);
    assert_int_equal(drv_detector_identify(&d, idn, sizeof idn, err, sizeof err), 0);
    emu_usbtmc_set_fault(e, EMU_SILENT);
    assert_int_equal(drv_detector_read(&d, &r, err, sizeof err), -1);
    print_message("silent device: %s\n", err);
    assert_non_null(strstr(err, "timed out"));
    assert_int_equal(emu_usbtmc_clears(e), 2);
    assert_int_equal(drv_detector_read(&d, &r, err, sizeof err), 0); /* the next exchange is clean */
    drv_detector_close(&d);
}

static void unplug_is_survived_by_reopening(void **state)
{
    emu_usbtmc *e = *state;
    drv_detector d = opened();
    char err[DRV_ERRLEN], idn[128];
    drv_reading r;
    emu_usbtmc_set_fault(e, EMU_BLIP); /* gone for one transfer: reopened within the call */
    assert_int_equal(drv_detector_identify(&d, idn, sizeof idn, err, sizeof err), 0);
    assert_string_equal(idn, "Emu Instruments,PM-EMU,P0012345,1.0");
    emu_usbtmc_set_fault(e, EMU_UNPLUGGED); /* stays away: a clean error */
    assert_int_equal(drv_detector_read(&d, &r, err, sizeof err), -1);
    print_message("unplugged: %s\n", err);
    assert_non_null(strstr(err, "no USBTMC device"));
    emu_usbtmc_set_fault(e, EMU_OK); /* plugged back: the next call finds it */
    emu_usbtmc_set_power(e, POWER, RIPPLE);
    assert_int_equal(drv_detector_read(&d, &r, err, sizeof err), 0);
    assert_true(fabs(r.value - (POWER + 1e-9)) < 1e-15);
    drv_detector_close(&d);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup_teardown(finds_the_meter_and_detaches_its_driver, setup, teardown),
        cmocka_unit_test_setup_teardown(settings_reach_the_device, setup, teardown),
        cmocka_unit_test_setup_teardown(readings_zero_and_over_range, setup, teardown),
        cmocka_unit_test_setup_teardown(short_transfers_are_collected, setup, teardown),
        cmocka_unit_test_setup_teardown(wrong_tag_and_timeout_clear_the_device, setup, teardown),
        cmocka_unit_test_setup_teardown(unplug_is_survived_by_reopening, setup, teardown),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
