/* test_detector.c - the detector checks (detector.c) on the mock power
 * meter of a virtual sample: readings are the simulated plate times the
 * throughput, zero removes the dark offset, averaging narrows the noise as
 * 1/sqrt(N), fixed ranges flag over-range, faults are errors. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "mock_detector.h"

#define DEG (M_PI / 180.0)

static drv_detector open_det(const char *fault)
{
    drv_kv kv = {.section = "detector.mock"};
    drv_kv_add(&kv, "ndf", "gauss:sigma=8");
    drv_kv_add(&kv, "fault", fault);
    drv_kv_add(&kv, "unplug_after", "3");
    drv_detector d;
    char err[DRV_ERRLEN];
    if (mock_detector_open(&kv, &d, err, sizeof err))
        fail_msg("open: %s", err);
    return d;
}

static void reads_the_virtual_sample(void **s)
{
    (void)s;
    drv_detector d = open_det("none");
    char err[DRV_ERRLEN], idn[128];
    assert_int_equal(drv_detector_identify(&d, idn, sizeof idn, err, sizeof err), 0);
    assert_non_null(strstr(idn, "mock"));
    assert_int_equal(drv_detector_wavelength(&d, 633, err, sizeof err), 0);
    assert_int_equal(drv_detector_wavelength(&d, 50, err, sizeof err), -1);
    assert_int_equal(drv_detector_averaging(&d, 0, err, sizeof err), -1);
    sim_point p = {SIM_SIDE_T, 30 * DEG, 25 * DEG, 0};
    mock_detector_aim(&d, p);
    double want;
    assert_int_equal(mock_detector_expected(&d, p, &want, err, sizeof err), 0);
    /* the plate itself, independently: bsdf cos ts Omega P */
    sim_scene sc;
    sim_scene_default(&sc);
    sim_ndf_parse("gauss:sigma=8", &sc.ndf, err, sizeof err);
    sim_opts o = {0};
    sim_result r;
    assert_int_equal(sim_run(&sc, &o, &p, 1, &r, err, sizeof err), 0);
    double plate = 1e-3 * r.bsdf[0] * cos(25 * DEG) * 2 * M_PI * (1 - cos(0.5 * DEG));
    sim_result_free(&r);
    /* the mock reads the simulator's plan of the incidence (its grids for
     * every angle) moved to the point, sim_run plans the point alone: the
     * same engine on two grids (1.4e-9 of the value apart here; where the
     * BSDF is 1e-4 of its peak they part by the engine's tail error) */
    print_message("mock %.12g, simulator %.12g: %.2e of it\n", want, plate, fabs(want - plate) / plate);
    assert_true(fabs(want - plate) < 1e-6 * plate);
    drv_reading rd;
    /* the dark offset (2 nW), until zeroed: averaged so the noise is below it */
    assert_int_equal(drv_detector_averaging(&d, 10000, err, sizeof err), 0);
    assert_int_equal(drv_detector_read(&d, &rd, err, sizeof err), 0);
    assert_true(fabs(rd.value - want - 2e-9) < 5 * rd.std);
    assert_int_equal(drv_detector_zero(&d, err, sizeof err), 0);
    assert_int_equal(drv_detector_read(&d, &rd, err, sizeof err), 0);
    assert_true(fabs(rd.value - want) < 5 * rd.std);
    assert_int_equal(drv_detector_averaging(&d, 1, err, sizeof err), 0);
    double sum = 0, sum2 = 0;
    int N = 200;
    for (int k = 0; k < N; k++) {
        assert_int_equal(drv_detector_read(&d, &rd, err, sizeof err), 0);
        sum += rd.value;
        sum2 += rd.value * rd.value;
    }
    double mean = sum / N, sd = sqrt(fmax(0, sum2 / N - mean * mean));
    print_message("mean %.6g (want %.6g), sd %.3g (reported %.3g)\n", mean, want, sd, rd.std);
    assert_true(fabs(mean - want) < 4 * rd.std / sqrt(N));
    assert_true(fabs(sd / rd.std - 1) < 0.25);
    assert_int_equal(drv_detector_averaging(&d, 100, err, sizeof err), 0);
    double sd1 = rd.std;
    assert_int_equal(drv_detector_read(&d, &rd, err, sizeof err), 0);
    assert_true(fabs(rd.std * 10 - sd1) < 1e-3 * sd1);
    drv_detector_close(&d);
}

static void ranges_and_over_range(void **s)
{
    (void)s;
    drv_detector d = open_det("none");
    char err[DRV_ERRLEN];
    sim_point p = {SIM_SIDE_T, 0, 0, 0}; /* straight through: the brightest point */
    mock_detector_aim(&d, p);
    double want;
    assert_int_equal(mock_detector_expected(&d, p, &want, err, sizeof err), 0);
    drv_reading rd;
    assert_int_equal(drv_detector_range(&d, want / 20, err, sizeof err), 0); /* a decade too low */
    assert_int_equal(drv_detector_read(&d, &rd, err, sizeof err), 0);
    assert_true(rd.over_range);
    assert_true(rd.value < want);
    assert_int_equal(drv_detector_range(&d, 0, err, sizeof err), 0); /* auto */
    assert_int_equal(drv_detector_read(&d, &rd, err, sizeof err), 0);
    assert_false(rd.over_range);
    assert_int_equal(drv_detector_range(&d, -1, err, sizeof err), -1);
    drv_detector_close(&d);
}

static void faults_are_errors(void **s)
{
    (void)s;
    char err[DRV_ERRLEN];
    drv_reading rd;
    drv_detector d = open_det("unplug");
    for (int k = 0; k < 3; k++)
        assert_int_equal(drv_detector_read(&d, &rd, err, sizeof err), 0);
    assert_int_equal(drv_detector_read(&d, &rd, err, sizeof err), -1);
    assert_non_null(strstr(err, "unplugged"));
    drv_detector_close(&d);
    d = open_det("timeout");
    assert_int_equal(drv_detector_read(&d, &rd, err, sizeof err), -1);
    assert_non_null(strstr(err, "timeout"));
    drv_detector_close(&d);
    drv_kv kv = {.section = "detector.mock"};
    drv_kv_add(&kv, "ndf", "gauss:sigma=-3");
    assert_int_equal(mock_detector_open(&kv, &d, err, sizeof err), -1);
}

/* The real driver without a device (here libusb sees none): a clean error
 * naming what it looked for, and bad settings named. */
static void usbtmc_without_a_device(void **s)
{
    (void)s;
    drv_kv kv = {.section = "detector.pm"};
    drv_kv_add(&kv, "timeout_s", "0.1");
    drv_detector d;
    char err[DRV_ERRLEN];
    assert_int_equal(drv_detector_usbtmc_open(&kv, &d, err, sizeof err), -1);
    print_message("no device: %s\n", err);
    assert_true(strstr(err, "no USBTMC device with vendor 0x1313") || strstr(err, "usb:"));
    drv_kv bad = {.section = "detector.pm"};
    drv_kv_add(&bad, "vendor", "0x123456");
    assert_int_equal(drv_detector_usbtmc_open(&bad, &d, err, sizeof err), -1);
    assert_non_null(strstr(err, "vendor"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(reads_the_virtual_sample),
        cmocka_unit_test(ranges_and_over_range),
        cmocka_unit_test(faults_are_errors),
        cmocka_unit_test(usbtmc_without_a_device),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
