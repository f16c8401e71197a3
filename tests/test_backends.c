/* test_backends.c - the one table of instrument backends
 * (daemon/backends.c): every part kind has its mock and its real driver,
 * each found by its name and only for its own kind, each mock opens in
 * check-only mode on its defaults, and the config names the kind's
 * drivers from the table when a section names none or another. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "backends.h"
#include "config.h"

static const struct {
    gd_part_kind kind;
    const char *real, *names;
} kinds[] = {{GD_KIND_STAGE, "modbus", "mock or modbus"},
             {GD_KIND_DETECTOR, "usbtmc", "mock or usbtmc"},
             {GD_KIND_IO, "gpiod", "mock or gpiod"}};

static void every_kind_has_its_mock_and_real_driver(void **st)
{
    (void)st;
    for (size_t k = 0; k < sizeof kinds / sizeof kinds[0]; k++) {
        const gd_backend *m = gd_backend_find(kinds[k].kind, "mock");
        const gd_backend *r = gd_backend_find(kinds[k].kind, kinds[k].real);
        assert_non_null(m);
        assert_non_null(r);
        assert_true(m->mock);
        assert_false(r->mock);
        assert_int_equal(m->kind, kinds[k].kind);
        /* exactly the open function of its kind */
        int nm = !!m->stage + !!m->detector + !!m->io, nr = !!r->stage + !!r->detector + !!r->io;
        assert_int_equal(nm, 1);
        assert_int_equal(nr, 1);
        char names[64];
        gd_backend_names(kinds[k].kind, names, sizeof names);
        assert_string_equal(names, kinds[k].names);
        assert_null(gd_backend_find(kinds[k].kind, "stepper"));
        /* a name of another kind is not this kind's */
        assert_null(gd_backend_find(kinds[k].kind, kinds[(k + 1) % 3].real));
    }
    char cut[8];
    gd_backend_names(GD_KIND_STAGE, cut, sizeof cut); /* cut to the buffer, terminated */
    assert_true(strlen(cut) < sizeof cut);
}

static void sections_have_their_kind(void **st)
{
    (void)st;
    gd_part_kind k;
    assert_int_equal(gd_part_kind_of("stage.sample", &k), 0);
    assert_int_equal(k, GD_KIND_STAGE);
    assert_int_equal(gd_part_kind_of("stage.detector", &k), 0);
    assert_int_equal(k, GD_KIND_STAGE);
    assert_int_equal(gd_part_kind_of("detector", &k), 0);
    assert_int_equal(k, GD_KIND_DETECTOR);
    assert_int_equal(gd_part_kind_of("io", &k), 0);
    assert_int_equal(k, GD_KIND_IO);
    assert_int_equal(gd_part_kind_of("daemon", &k), -1);
    assert_string_equal(gd_part_kind_name(GD_KIND_IO), "io");
}

static void mocks_check_on_their_defaults(void **st)
{
    (void)st;
    char err[DRV_ERRLEN];
    drv_kv kv = {.section = "test", .check_only = 1};
    drv_stage s;
    drv_detector d;
    drv_io io;
    assert_int_equal(gd_backend_find(GD_KIND_STAGE, "mock")->stage(&kv, &s, err, sizeof err), 0);
    assert_int_equal(gd_backend_find(GD_KIND_DETECTOR, "mock")->detector(&kv, &d, err, sizeof err), 0);
    assert_int_equal(gd_backend_find(GD_KIND_IO, "mock")->io(&kv, &io, err, sizeof err), 0);
}

/* The config's messages list the kind's drivers from the table. */
static void config_names_the_drivers_of_the_kind(void **st)
{
    (void)st;
    static const struct {
        const char *section, *driver, *says;
    } cases[] = {{"[io]", "driver = modbus", "[io] driver = 'modbus' is not an io driver (mock or gpiod)"},
                 {"[detector]", "; none", "[detector] needs driver = (mock or usbtmc)"}};
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        /* the built-in lab's config with that section's driver line replaced */
        static char ini[16384];
        const char *at = strstr(gd_mocklab_ini, cases[i].section);
        assert_non_null(at);
        const char *line = strstr(at, "driver = mock");
        assert_non_null(line);
        assert_true(strlen(gd_mocklab_ini) + 32 < sizeof ini);
        snprintf(ini, sizeof ini, "%.*s%s%s", (int)(line - gd_mocklab_ini), gd_mocklab_ini, cases[i].driver,
                 line + strlen("driver = mock"));
        gd_config c;
        char err[GD_ERRLEN];
        assert_int_equal(gd_config_load(&c, "t.ini", ini, err, sizeof err), -1);
        if (!strstr(err, cases[i].says))
            fail_msg("'%s' does not say '%s'", err, cases[i].says);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(every_kind_has_its_mock_and_real_driver),
        cmocka_unit_test(sections_have_their_kind),
        cmocka_unit_test(mocks_check_on_their_defaults),
        cmocka_unit_test(config_names_the_drivers_of_the_kind),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
