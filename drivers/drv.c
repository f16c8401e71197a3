/* drv.c - driver settings lookup and the clock every timeout uses. */
#include "drv.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

int drv_kv_add(drv_kv *kv, const char *key, const char *value)
{
    if (kv->n >= DRV_KV_MAX)
        return -1;
    kv->key[kv->n] = key;
    kv->value[kv->n++] = value;
    return 0;
}

/* The index of key (the last setting wins), marking it used; -1. */
static int find(const drv_kv *kv, const char *key)
{
    for (int i = kv->n - 1; i >= 0; i--)
        if (!strcmp(kv->key[i], key)) {
            for (int j = 0; kv->used && j <= i; j++)
                if (!strcmp(kv->key[j], key))
                    kv->used[j] = 1; /* an overridden earlier setting is not "unknown" */
            return i;
        }
    return -1;
}

const char *drv_kv_str(const drv_kv *kv, const char *key, const char *def)
{
    int i = find(kv, key);
    return i < 0 ? def : kv->value[i];
}

void drv_kv_error(const drv_kv *kv, const char *key, char *err, size_t errlen, const char *what)
{
    int i = find(kv, key);
    const char *origin = i >= 0 ? kv->origin[i] : NULL, *v = i >= 0 ? kv->value[i] : "";
    size_t vlen = strlen(v);
    int cut = vlen > 80; /* a long value would push out what is wrong with it */
    snprintf(err, errlen, "%s%s%s: %s = '%.*s%s' %s", origin ? origin : "", origin ? ": " : "",
             kv->section ? kv->section : "driver", key, cut ? 72 : (int)vlen, v, cut ? "..." : "", what);
}

int drv_kv_double(const drv_kv *kv, const char *key, double def, double lo, double hi, double *out, char *err,
                  size_t errlen)
{
    const char *v = drv_kv_str(kv, key, NULL);
    if (!v) {
        *out = def;
        return 0;
    }
    char *end;
    errno = 0;
    double x = strtod(v, &end);
    if (end == v || *end || errno || !isfinite(x) || x < lo || x > hi) {
        char what[DRV_ERRLEN];
        snprintf(what, sizeof what, "is not a number in [%g, %g]", lo, hi);
        drv_kv_error(kv, key, err, errlen, what);
        return -1;
    }
    *out = x;
    return 0;
}

int drv_kv_int(const drv_kv *kv, const char *key, long def, long lo, long hi, long *out, char *err, size_t errlen)
{
    const char *v = drv_kv_str(kv, key, NULL);
    if (!v) {
        *out = def;
        return 0;
    }
    char *end;
    errno = 0;
    long x = strtol(v, &end, 0); /* 0x.. register addresses too */
    if (end == v || *end || errno || x < lo || x > hi) {
        char what[DRV_ERRLEN];
        snprintf(what, sizeof what, "is not an integer in [%ld, %ld]", lo, hi);
        drv_kv_error(kv, key, err, errlen, what);
        return -1;
    }
    *out = x;
    return 0;
}

drv_reporter drv_kv_reporter(const drv_kv *kv)
{
    return (drv_reporter){kv->section ? kv->section : "driver", kv->note, kv->note_ctx};
}

void drv_report(const drv_reporter *r, drv_note_kind kind, const char *fmt, ...)
{
    if (!r->fn)
        return;
    char msg[DRV_ERRLEN], line[DRV_ERRLEN];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    snprintf(line, sizeof line, "[%s] %.240s", r->section, msg); /* one message's length, cut */
    r->fn(r->ctx, kind, line);
}

double drv_now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

void drv_sleep(double seconds)
{
    if (!(seconds > 0))
        return;
    struct timespec t = {(time_t)seconds, (long)((seconds - floor(seconds)) * 1e9)};
    while (nanosleep(&t, &t) == -1 && errno == EINTR)
        ;
}
