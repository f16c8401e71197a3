/* mock_io.c - the mock safety lines: a scripted interlock in simulated
 * time, edges found by polling the script, a line that can be lost. */
#include "mock_io.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static double sim_time(const mock_io *m)
{
    return (drv_now() - m->t0) * m->time_scale;
}

static int lost(const mock_io *m, char *err, size_t errlen)
{
    if (m->lose_at >= 0 && sim_time(m) >= m->lose_at) {
        snprintf(err, errlen, "mock io: interlock line lost");
        return 1;
    }
    return 0;
}

static int state_at(const mock_io *m, double t)
{
    int f = m->forced;
    if (f >= 0)
        return f;
    int s = m->closed0;
    for (int k = 0; k < m->n_events && m->at[k] <= t; k++)
        s = m->state[k];
    return s;
}

static int mi_shutter(void *hw, int open, char *err, size_t errlen)
{
    mock_io *m = hw;
    if (!open && (m->jammed || (m->jam_at >= 0 && sim_time(m) >= m->jam_at))) {
        snprintf(err, errlen, "mock io: the shutter does not close (jammed open)");
        return -1; /* and it stays as it was */
    }
    m->shutter = open;
    return 0;
}

static int mi_source(void *hw, int on, char *err, size_t errlen)
{
    mock_io *m = hw;
    (void)err;
    (void)errlen;
    m->source = on;
    return 0;
}

static int mi_interlock(void *hw, int *closed, char *err, size_t errlen)
{
    mock_io *m = hw;
    if (lost(m, err, errlen))
        return -1;
    *closed = state_at(m, sim_time(m));
    return 0;
}

static int mi_wait_edge(void *hw, double timeout_s, int *changed, int *closed, char *err, size_t errlen)
{
    mock_io *m = hw;
    double t_end = drv_now() + timeout_s;
    int s0 = state_at(m, sim_time(m));
    *changed = 0;
    for (;;) {
        if (lost(m, err, errlen))
            return -1;
        int s = state_at(m, sim_time(m));
        if (s != s0) {
            *changed = 1;
            *closed = s;
            return 0;
        }
        if (drv_now() >= t_end) {
            *closed = s;
            return 0;
        }
        drv_sleep(0.001);
    }
}

static void mi_close(void *hw)
{
    free(hw);
}

static const drv_io_hw mock_io_ops = {mi_shutter, mi_source, mi_interlock, mi_wait_edge, mi_close};

static int parse_script(const char *s, mock_io *m, const drv_kv *kv, char *err, size_t errlen)
{
    while (s && *s) {
        char *end;
        double t = strtod(s, &end);
        int st = -1;
        if (end != s && *end == ':') {
            if (!strncmp(end + 1, "open", 4))
                st = 0, end += 5;
            else if (!strncmp(end + 1, "closed", 6))
                st = 1, end += 7;
        }
        if (st < 0 || (*end && *end != ',') || (m->n_events && t < m->at[m->n_events - 1])) {
            drv_kv_error(kv, "script", err, errlen, "is not TIME:open|closed,... in time order");
            return -1;
        }
        if (m->n_events == MOCK_IO_EVENTS) {
            char what[DRV_ERRLEN];
            snprintf(what, sizeof what, "has more than %d changes", MOCK_IO_EVENTS);
            drv_kv_error(kv, "script", err, errlen, what);
            return -1;
        }
        m->at[m->n_events] = t;
        m->state[m->n_events++] = st;
        s = *end ? end + 1 : end;
    }
    return 0;
}

int mock_io_open(const drv_kv *kv, drv_io *io, char *err, size_t errlen)
{
    mock_io *m = calloc(1, sizeof *m);
    if (!m) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    const char *start = drv_kv_str(kv, "interlock", "closed");
    m->closed0 = !strcmp(start, "closed");
    if (!m->closed0 && strcmp(start, "open")) {
        drv_kv_error(kv, "interlock", err, errlen, "(closed or open)");
        free(m);
        return -1;
    }
    if (drv_kv_double(kv, "time_scale", 1, 1e-3, 1e6, &m->time_scale, err, errlen) ||
        drv_kv_double(kv, "lose_line_at", -1, -1, 1e9, &m->lose_at, err, errlen) ||
        drv_kv_double(kv, "jam_shutter_at", -1, -1, 1e9, &m->jam_at, err, errlen) ||
        parse_script(drv_kv_str(kv, "script", ""), m, kv, err, errlen)) {
        free(m);
        return -1;
    }
    if (kv->check_only) {
        free(m);
        return 0;
    }
    m->t0 = drv_now();
    m->forced = -1;
    io->ops = &mock_io_ops;
    io->hw = m;
    return 0;
}

void mock_io_set_interlock(drv_io *io, int closed)
{
    ((mock_io *)io->hw)->forced = closed;
}

void mock_io_jam_shutter(drv_io *io)
{
    ((mock_io *)io->hw)->jammed = 1;
}

int mock_io_shutter(drv_io *io)
{
    return ((mock_io *)io->hw)->shutter;
}

int mock_io_source(drv_io *io)
{
    return ((mock_io *)io->hw)->source;
}
