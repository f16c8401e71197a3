/* drv.c - driver settings lookup and the clock every timeout uses. */
#include "drv.h"

#include <errno.h>
#include <math.h>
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

const char *drv_kv_str(const drv_kv *kv, const char *key, const char *def)
{
    for (int i = kv->n - 1; i >= 0; i--) /* the last setting wins */
        if (!strcmp(kv->key[i], key))
            return kv->value[i];
    return def;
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
        snprintf(err, errlen, "%s: %s = '%s' is not a number in [%g, %g]", kv->section ? kv->section : "driver",
                 key, v, lo, hi);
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
        snprintf(err, errlen, "%s: %s = '%s' is not an integer in [%ld, %ld]", kv->section ? kv->section : "driver",
                 key, v, lo, hi);
        return -1;
    }
    *out = x;
    return 0;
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
