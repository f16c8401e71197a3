/* io_gpiod.c - the safety lines on a GPIO chip through libgpiod as Debian 12
 * ships it (the v1 API): shutter and source as outputs, the interlock as a
 * both-edge input with debounce; lines by name or number, active-low per
 * line. Outputs are requested in their safe state (shutter closed, source
 * off). */
#include <errno.h>
#include <gpiod.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "io.h"

typedef struct {
    struct gpiod_chip *chip;
    struct gpiod_line *shutter, *source, *interlock;
    double debounce_s;
} gpio_io;

static const char *consumer = "goniolab";

/* A line by name, or by offset when the setting is a number. */
static struct gpiod_line *find_line(struct gpiod_chip *chip, const char *spec)
{
    char *end;
    long off = strtol(spec, &end, 10);
    if (*spec && !*end && off >= 0)
        return gpiod_chip_get_line(chip, (unsigned)off);
    return gpiod_chip_find_line(chip, spec);
}

static int line_of(const drv_kv *kv, struct gpiod_chip *chip, const char *key, const char *def,
                   struct gpiod_line **out, int *active_low, char *err, size_t errlen)
{
    char alkey[64];
    long al;
    snprintf(alkey, sizeof alkey, "%s_active_low", key);
    if (drv_kv_int(kv, alkey, 0, 0, 1, &al, err, errlen))
        return -1;
    const char *spec = drv_kv_str(kv, key, def);
    *out = find_line(chip, spec);
    if (!*out) {
        if (drv_kv_str(kv, key, NULL))
            drv_kv_error(kv, key, err, errlen, "is no line on the chip");
        else
            snprintf(err, errlen, "%s: no line '%s' on the chip (the default for %s; set %s =)",
                     kv->section ? kv->section : "io", spec, key, key);
        return -1;
    }
    *active_low = (int)al;
    return 0;
}

static int request_output(struct gpiod_line *l, int active_low, const char *what, char *err, size_t errlen)
{
    if (gpiod_line_request_output_flags(l, consumer, active_low ? GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW : 0, 0)) {
        snprintf(err, errlen, "gpio %s: %s", what, strerror(errno));
        return -1;
    }
    return 0;
}

static int set_line(struct gpiod_line *l, int v, const char *what, char *err, size_t errlen)
{
    if (gpiod_line_set_value(l, v)) {
        snprintf(err, errlen, "gpio %s: %s", what, strerror(errno));
        return -1;
    }
    return 0;
}

static int g_shutter(void *hw, int open, char *err, size_t errlen)
{
    return set_line(((gpio_io *)hw)->shutter, open, "shutter", err, errlen);
}

static int g_source(void *hw, int on, char *err, size_t errlen)
{
    return set_line(((gpio_io *)hw)->source, on, "source", err, errlen);
}

static int g_interlock(void *hw, int *closed, char *err, size_t errlen)
{
    int v = gpiod_line_get_value(((gpio_io *)hw)->interlock);
    if (v < 0) {
        snprintf(err, errlen, "gpio interlock: %s", strerror(errno));
        return -1;
    }
    *closed = v; /* active level = door closed */
    return 0;
}

/* The edges a bounce queued while we slept are settled by the level read
 * after them: drop them, so the next wait starts clean. */
static int drain_events(struct gpiod_line *l, char *err, size_t errlen)
{
    struct timespec zero = {0, 0};
    struct gpiod_line_event ev;
    int rc;
    while ((rc = gpiod_line_event_wait(l, &zero)) == 1)
        if (gpiod_line_event_read(l, &ev))
            break;
    if (rc < 0) {
        snprintf(err, errlen, "gpio interlock: %s", strerror(errno));
        return -1;
    }
    return 0;
}

static int g_wait_edge(void *hw, double timeout_s, int *changed, int *closed, char *err, size_t errlen)
{
    gpio_io *g = hw;
    int before;
    if (g_interlock(g, &before, err, errlen))
        return -1;
    double t_end = drv_now() + timeout_s;
    *changed = 0;
    *closed = before;
    for (;;) {
        double left = t_end - drv_now();
        if (left <= 0)
            return 0;
        struct timespec ts = {(time_t)left, (long)((left - (time_t)left) * 1e9)};
        int rc = gpiod_line_event_wait(g->interlock, &ts);
        if (rc < 0) {
            snprintf(err, errlen, "gpio interlock: %s", strerror(errno));
            return -1;
        }
        if (rc == 0)
            return 0;
        struct gpiod_line_event ev;
        if (gpiod_line_event_read(g->interlock, &ev)) {
            snprintf(err, errlen, "gpio interlock: %s", strerror(errno));
            return -1;
        }
        drv_sleep(g->debounce_s); /* a bouncing contact settles; the level then decides */
        if (drain_events(g->interlock, err, errlen))
            return -1;
        int now;
        if (g_interlock(g, &now, err, errlen))
            return -1;
        if (now != before) {
            *changed = 1;
            *closed = now;
            return 0;
        }
    }
}

static void g_close(void *hw)
{
    gpio_io *g = hw;
    if (g->chip)
        gpiod_chip_close(g->chip); /* releases the lines */
    free(g);
}

static const drv_io_hw gpio_ops = {g_shutter, g_source, g_interlock, g_wait_edge, g_close};

int drv_io_gpiod_open(const drv_kv *kv, drv_io *io, char *err, size_t errlen)
{
    gpio_io *g = calloc(1, sizeof *g);
    double debounce_ms;
    int al_sh, al_src, al_il;
    if (!g) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    const char *chip = drv_kv_str(kv, "chip", "gpiochip0");
    if (drv_kv_double(kv, "debounce_ms", 20, 0, 5000, &debounce_ms, err, errlen))
        goto fail;
    g->debounce_s = debounce_ms / 1000.0;
    if (kv->check_only) { /* the lines' names need the chip: only the keys are looked at */
        long al;
        static const char *const lines[] = {"shutter", "source", "interlock"};
        for (int i = 0; i < 3; i++) {
            char alkey[64];
            snprintf(alkey, sizeof alkey, "%s_active_low", lines[i]);
            drv_kv_str(kv, lines[i], NULL);
            if (drv_kv_int(kv, alkey, 0, 0, 1, &al, err, errlen))
                goto fail;
        }
        free(g);
        return 0;
    }
    g->chip = gpiod_chip_open_lookup(chip);
    if (!g->chip) {
        snprintf(err, errlen, "%s: chip = '%s': %s", kv->section ? kv->section : "io", chip, strerror(errno));
        goto fail;
    }
    if (line_of(kv, g->chip, "shutter", "shutter", &g->shutter, &al_sh, err, errlen) ||
        line_of(kv, g->chip, "source", "source", &g->source, &al_src, err, errlen) ||
        line_of(kv, g->chip, "interlock", "interlock", &g->interlock, &al_il, err, errlen) ||
        request_output(g->shutter, al_sh, "shutter", err, errlen) ||
        request_output(g->source, al_src, "source", err, errlen))
        goto fail;
    if (gpiod_line_request_both_edges_events_flags(g->interlock, consumer,
                                                   al_il ? GPIOD_LINE_REQUEST_FLAG_ACTIVE_LOW : 0)) {
        snprintf(err, errlen, "gpio interlock: %s", strerror(errno));
        goto fail;
    }
    io->ops = &gpio_ops;
    io->hw = g;
    return 0;
fail:
    g_close(g);
    return -1;
}
