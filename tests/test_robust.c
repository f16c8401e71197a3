/* test_robust.c - what users send is mangled on purpose: thousands of
 * seeded random mutations (flipped bytes, cut, repeated and spliced runs,
 * special characters) of a valid goniod config, a valid scan request and
 * a valid points CSV are fed to their parsers. Each must answer with 0 or
 * a message, never crash or read out of bounds (the sanitizer build runs
 * this too), and every rejection must say something. The HTTP layer gets
 * the same treatment in test_http.c's bad requests. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>

#include "config.h"
#include "measure_csv.h"
#include "plan.h"

static unsigned long long rng = 0x243F6A8885A308D3ull;

static unsigned rnd(unsigned n)
{
    rng ^= rng << 13;
    rng ^= rng >> 7;
    rng ^= rng << 17;
    return (unsigned)(rng % n);
}

/* A mutation of src into out (at most cap - 1 bytes, NUL-terminated). */
static size_t mutate(const char *src, char *out, size_t cap)
{
    static const char specials[] = "\"\\{}[]:,=;#\n\r\t\x01\x7f\xff-0.e+9";
    size_t n = strlen(src);
    if (n >= cap)
        n = cap - 1;
    memcpy(out, src, n);
    int edits = 1 + (int)rnd(4);
    for (int e = 0; e < edits && n > 0; e++) {
        size_t at = rnd((unsigned)n), len = 1 + rnd(16);
        switch (rnd(5)) {
        case 0: /* a byte flipped */
            out[at] = (char)(out[at] ^ (1 << rnd(8)));
            break;
        case 1: /* a special character */
            out[at] = specials[rnd(sizeof specials - 1)];
            break;
        case 2: /* a run cut out */
            if (at + len > n)
                len = n - at;
            memmove(out + at, out + at + len, n - at - len);
            n -= len;
            break;
        case 3: /* a run repeated */
            if (at + len > n)
                len = n - at;
            if (n + len < cap) {
                memmove(out + at + len, out + at, n - at);
                n += len;
            }
            break;
        default: /* cut short */
            n = at;
        }
    }
    out[n] = '\0';
    return n;
}

#define ROUNDS(light) ((light) ? 5000 : 20000)

static int light(void)
{
    const char *v = getenv("GONIO_TEST_LIGHT");
    return v && *v;
}

static void mangled_configs_are_refused_with_a_message(void **s)
{
    (void)s;
    char buf[8192], err[GD_ERRLEN];
    int good = 0, bad = 0;
    for (int k = 0; k < ROUNDS(light()); k++) {
        mutate(gd_mocklab_ini, buf, sizeof buf);
        gd_config c;
        err[0] = '\0';
        if (gd_config_load(&c, "fuzz.ini", buf, err, sizeof err) == 0) {
            good++;
            gd_config_free(&c);
        } else {
            bad++;
            if (strncmp(err, "fuzz.ini", 8))
                fail_msg("a refusal without file and line: '%s'", err);
        }
    }
    print_message("configs: %d taken, %d refused\n", good, bad);
    assert_true(bad > 0);
}

static void mangled_requests_are_refused_with_a_message(void **s)
{
    (void)s;
    static const char request[] =
        "{\"sample\": {\"name\": \"p\", \"n\": 1.5, \"thickness_mm\": 2, \"absorption\": 0, \"rough\": \"back\"},"
        " \"incidences\": [0, 30, 60], \"sides\": [\"T\", \"R\"], \"averaging\": 10, \"wavelength_nm\": 632.8,"
        " \"grid\": {\"from_deg\": -80, \"to_deg\": 80, \"near_step_deg\": 1, \"far_step_deg\": 5,"
        " \"near_width_deg\": 10, \"T\": {\"far_step_deg\": 4}}, \"operator\": \"o\", \"notes\": \"n\"}";
    gd_config c;
    char buf[4096], err[GD_ERRLEN];
    assert_int_equal(gd_config_load(&c, "mock", gd_mocklab_ini, err, sizeof err), 0);
    int good = 0, bad = 0;
    for (int k = 0; k < ROUNDS(light()); k++) {
        mutate(request, buf, sizeof buf);
        gd_request r;
        err[0] = '\0';
        if (gd_request_parse(buf, &c, &r, err, sizeof err) == 0) {
            gd_plan p; /* a request that parses must plan, or say why not */
            if (gd_plan_build(&r, -175, 175, 8, &p, err, sizeof err) == 0) {
                assert_true(p.n > 0);
                gd_plan_free(&p);
            } else
                assert_true(err[0] != '\0');
            char *js = gd_request_json(&r);
            assert_non_null(js);
            gd_request again;
            if (gd_request_parse(js, &c, &again, err, sizeof err)) /* what it stores it reads back */
                fail_msg("the canonical request does not parse: %s: %s", err, js);
            free(js);
            good++;
        } else {
            bad++;
            if (strncmp(err, "request: ", 9))
                fail_msg("a refusal without its message: '%s'", err);
        }
    }
    print_message("requests: %d taken, %d refused\n", good, bad);
    assert_true(good > 0 && bad > 0);
    gd_config_free(&c);
}

/* Points leave the reader grouped and sorted: by incidence, T before R,
 * then by angle, none twice. */
static int sorted_set(const fit_obs *o, size_t n)
{
    for (size_t i = 1; i < n; i++) {
        const sim_point *a = &o[i - 1].p, *b = &o[i].p;
        int before = a->theta_i < b->theta_i ||
                     (a->theta_i == b->theta_i && (a->side < b->side || (a->side == b->side && a->theta_s < b->theta_s)));
        if (!before)
            return 0;
    }
    return 1;
}

static void mangled_csv_is_refused_with_its_line(void **s)
{
    (void)s;
    char src[8192] = "side,theta_i,theta_s,bsdf,std\n", buf[8192], err[512], path[] = "/tmp/gonio-robust-XXXXXX";
    /* a set written in no order: sides, incidences and angles interleaved */
    enum { N_TS = 25, N_PTS = N_TS * 2 * 2 };
    for (int k = 0; k < N_PTS; k++) {
        int q = (k * 37) % N_PTS, ts = -60 + 5 * (q % N_TS), side = (q / N_TS) % 2, ti = 30 * (q / (2 * N_TS));
        char line[96];
        snprintf(line, sizeof line, "%c,%d,%d,%.6g,%.3g\n", "TR"[side], ti, ts, 0.5 + 0.01 * ts * ts / 60, 0.005);
        strcat(src, line);
    }
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    close(fd);
    FILE *f0 = fopen(path, "wb");
    assert_non_null(f0);
    fputs(src, f0);
    fclose(f0);
    fit_obs *all = NULL;
    size_t n_all = 0;
    if (measure_csv_read(path, "T,R", &all, &n_all, err, sizeof err)) /* unmutated, it is read whole */
        fail_msg("the interleaved CSV: %s", err);
    assert_int_equal(n_all, N_PTS);
    assert_true(sorted_set(all, n_all));
    free(all);
    int good = 0, bad = 0;
    for (int k = 0; k < ROUNDS(light()) / 3; k++) {
        size_t n = mutate(src, buf, sizeof buf);
        FILE *f = fopen(path, "wb");
        assert_non_null(f);
        fwrite(buf, 1, n, f);
        fclose(f);
        fit_obs *obs = NULL;
        size_t m = 0;
        err[0] = '\0';
        if (measure_csv_read(path, "T,R", &obs, &m, err, sizeof err) == 0) {
            assert_true(m > 0);
            for (size_t i = 0; i < m; i++)
                assert_true(obs[i].value >= 0 && obs[i].std >= 0);
            if (!sorted_set(obs, m))
                fail_msg("read but not grouped and sorted:\n%s", buf);
            free(obs);
            good++;
        } else {
            bad++;
            if (strncmp(err, path, strlen(path)))
                fail_msg("a refusal without the file: '%s'", err);
        }
    }
    unlink(path);
    print_message("csv: %d taken, %d refused\n", good, bad);
    assert_true(good > 0 && bad > 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(mangled_configs_are_refused_with_a_message),
        cmocka_unit_test(mangled_requests_are_refused_with_a_message),
        cmocka_unit_test(mangled_csv_is_refused_with_its_line),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
