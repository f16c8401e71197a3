/* fuzz_usbtmc.c - a USB power meter's answers (drivers/usbtmc.c): the
 * input is what the device sends on bulk-IN, served in transfers of the
 * size its first byte picks; two queries must each end in an answer or
 * an error, the answer a string within its buffer. */
#include <stdio.h>

#include "fuzz.h"
#include "usbtmc.h"

typedef struct {
    const uint8_t *data;
    size_t size, at, piece;
} device;

static int out_ok(void *ctx, const uint8_t *buf, size_t len, int timeout_ms, char *err, size_t errlen)
{
    (void)ctx, (void)buf, (void)len, (void)timeout_ms, (void)err, (void)errlen;
    return 0;
}

static int in_next(void *ctx, uint8_t *buf, size_t cap, size_t *got, int timeout_ms, char *err, size_t errlen)
{
    (void)timeout_ms;
    device *d = ctx;
    if (d->at >= d->size) {
        snprintf(err, errlen, "timeout");
        return -1;
    }
    size_t n = d->size - d->at;
    if (n > d->piece)
        n = d->piece;
    if (n > cap)
        n = cap;
    memcpy(buf, d->data + d->at, n);
    d->at += n;
    *got = n;
    return 0;
}

static int clear_ok(void *ctx, char *err, size_t errlen)
{
    (void)ctx, (void)err, (void)errlen;
    return 0;
}

static const usbtmc_transport fake = {out_ok, in_next, clear_ok};

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size < 1)
        return 0;
    device d = {data + 1, size - 1, 0, 1 + data[0] % 64u};
    usbtmc u;
    usbtmc_init(&u, &fake, &d, 10);
    char out[128], err[256];
    for (int q = 0; q < 2; q++) {
        err[0] = '\0';
        if (usbtmc_query(&u, "MEAS:POW?", out, sizeof out, err, sizeof err) == 0) {
            if (strnlen(out, sizeof out) >= sizeof out)
                abort();
        } else if (!err[0]) {
            abort();
        }
    }
    return 0;
}
