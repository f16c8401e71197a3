/* test_usbtmc.c - USBTMC framing over a scripted transport: headers and
 * padding, bTag sequencing and its wrap, answers in short pieces and in
 * several transfers (EOM), a wrong bTag, a timeout; every failure clears
 * the device. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "usbtmc.h"

/* A power meter at the other end of the bulk pipes. */
typedef struct {
    char last_cmd[256];
    uint8_t pending[8192];
    size_t n_pending, pos;
    size_t chunk;        /* bulk-in pieces of at most this many bytes */
    int split;           /* answer in two transfers, EOM on the second only */
    int wrong_tag, timeout, clears;
    int halves_sent;
    uint8_t last_out_tag;
} fake_dev;

static uint32_t le32(const uint8_t *p) { return p[4] | p[5] << 8 | p[6] << 16 | (uint32_t)p[7] << 24; }

static const char *answer(const char *cmd)
{
    if (!strcmp(cmd, "*IDN?"))
        return "Thorlabs,PM100USB,P1000001,1.7.0\n";
    if (!strcmp(cmd, "MEAS:POW?"))
        return "3.8759317E-06\n";
    return "\n";
}

static void queue(fake_dev *d, uint8_t tag, const char *data, size_t n, int eom)
{
    uint8_t *b = d->pending + d->n_pending;
    uint8_t t = d->wrong_tag ? (uint8_t)(tag + 1) : tag;
    size_t len = usbtmc_header(b, 2, t, (uint32_t)n, (uint8_t)eom);
    b[0] = 2;
    memcpy(b + USBTMC_HEADER, data, n);
    len = (USBTMC_HEADER + n + 3) & ~(size_t)3;
    d->n_pending += len;
}

static int f_out(void *ctx, const uint8_t *buf, size_t len, int timeout_ms, char *err, size_t errlen)
{
    fake_dev *d = ctx;
    (void)timeout_ms;
    (void)err;
    (void)errlen;
    assert_true(len >= USBTMC_HEADER && len % 4 == 0);
    assert_int_equal(buf[2], (uint8_t)~buf[1]);
    assert_true(buf[1] != 0);
    d->last_out_tag = buf[1];
    if (buf[0] == USBTMC_DEV_DEP_MSG_OUT) {
        uint32_t n = le32(buf);
        assert_int_equal(buf[8] & 1, 1); /* EOM */
        snprintf(d->last_cmd, sizeof d->last_cmd, "%.*s", (int)n, (const char *)buf + USBTMC_HEADER);
        d->halves_sent = 0;
    } else {
        assert_int_equal(buf[0], USBTMC_REQUEST_DEV_DEP_MSG_IN);
        const char *a = answer(d->last_cmd);
        size_t n = strlen(a), h = n / 2;
        if (d->split && d->halves_sent == 0) {
            queue(d, buf[1], a, h, 0);
            d->halves_sent = 1;
        } else if (d->split)
            queue(d, buf[1], a + h, n - h, 1);
        else
            queue(d, buf[1], a, n, 1);
    }
    return 0;
}

static int f_in(void *ctx, uint8_t *buf, size_t cap, size_t *got, int timeout_ms, char *err, size_t errlen)
{
    fake_dev *d = ctx;
    (void)timeout_ms;
    if (d->timeout || d->pos >= d->n_pending) {
        snprintf(err, errlen, "bulk in: timed out");
        return -1;
    }
    size_t n = d->n_pending - d->pos;
    if (d->chunk && n > d->chunk)
        n = d->chunk;
    if (n > cap)
        n = cap;
    memcpy(buf, d->pending + d->pos, n);
    d->pos += n;
    *got = n;
    if (d->pos == d->n_pending)
        d->pos = d->n_pending = 0;
    return 0;
}

static int f_clear(void *ctx, char *err, size_t errlen)
{
    fake_dev *d = ctx;
    (void)err;
    (void)errlen;
    d->clears++;
    d->pos = d->n_pending = 0;
    return 0;
}

static const usbtmc_transport FAKE = {f_out, f_in, f_clear};

static void header_layout(void **s)
{
    (void)s;
    uint8_t h[USBTMC_HEADER];
    size_t n = usbtmc_header(h, 1, 7, 5, 1);
    assert_int_equal(n, 20); /* 12 + 5, padded to 4 */
    static const uint8_t want[USBTMC_HEADER] = {1, 7, 0xF8, 0, 5, 0, 0, 0, 1, 0, 0, 0};
    assert_memory_equal(h, want, USBTMC_HEADER);
    assert_int_equal(usbtmc_header(h, 2, 9, 4096, 0), USBTMC_HEADER); /* a request has no payload */
    assert_int_equal(h[5], 0x10);
}

static void query_plain_short_and_split(void **s)
{
    (void)s;
    fake_dev d = {0};
    usbtmc u;
    usbtmc_init(&u, &FAKE, &d, 100);
    char out[256], err[256];
    assert_int_equal(usbtmc_query(&u, "*IDN?", out, sizeof out, err, sizeof err), 0);
    assert_string_equal(out, "Thorlabs,PM100USB,P1000001,1.7.0");
    d.chunk = 5; /* the answer in short bulk-in pieces */
    assert_int_equal(usbtmc_query(&u, "MEAS:POW?", out, sizeof out, err, sizeof err), 0);
    assert_string_equal(out, "3.8759317E-06");
    d.chunk = 0;
    d.split = 1; /* two transfers, EOM on the second */
    assert_int_equal(usbtmc_query(&u, "*IDN?", out, sizeof out, err, sizeof err), 0);
    assert_string_equal(out, "Thorlabs,PM100USB,P1000001,1.7.0");
    assert_int_equal(d.clears, 0);
}

static void btag_wraps_past_255(void **s)
{
    (void)s;
    fake_dev d = {0};
    usbtmc u;
    usbtmc_init(&u, &FAKE, &d, 100);
    char out[256], err[256];
    u.tag = 253;
    assert_int_equal(usbtmc_query(&u, "*IDN?", out, sizeof out, err, sizeof err), 0); /* tags 254, 255 */
    assert_int_equal(usbtmc_query(&u, "*IDN?", out, sizeof out, err, sizeof err), 0); /* 1, 2: never 0 */
    assert_int_equal(d.last_out_tag, 2);
}

static void wrong_tag_and_timeout_clear(void **s)
{
    (void)s;
    fake_dev d = {0};
    usbtmc u;
    usbtmc_init(&u, &FAKE, &d, 100);
    char out[256], err[256];
    d.wrong_tag = 1;
    assert_int_equal(usbtmc_query(&u, "*IDN?", out, sizeof out, err, sizeof err), -1);
    assert_non_null(strstr(err, "bTag"));
    assert_int_equal(d.clears, 1);
    d.wrong_tag = 0;
    d.timeout = 1;
    assert_int_equal(usbtmc_query(&u, "*IDN?", out, sizeof out, err, sizeof err), -1);
    assert_non_null(strstr(err, "timed out"));
    assert_int_equal(d.clears, 2);
    d.timeout = 0; /* and the next exchange works again */
    assert_int_equal(usbtmc_query(&u, "*IDN?", out, sizeof out, err, sizeof err), 0);
    char tiny[8];
    assert_int_equal(usbtmc_query(&u, "*IDN?", tiny, sizeof tiny, err, sizeof err), -1);
    assert_non_null(strstr(err, "does not fit"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(header_layout),
        cmocka_unit_test(query_plain_short_and_split),
        cmocka_unit_test(btag_wraps_past_255),
        cmocka_unit_test(wrong_tag_and_timeout_clear),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
