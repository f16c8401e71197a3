/* mock_stage.c - the in-process mock stage backend: a trapezoidal move
 * profile in simulated time, the faults a lab stage shows, and a status
 * that may lag the motion (mock_lag.h). */
#include "mock_stage.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Distance covered after t simulated seconds of a trapezoid over d. */
static double covered(double d, double v, double a, double t)
{
    double ta = v / a, da = 0.5 * a * ta * ta;
    if (2 * da > d) { /* triangle */
        ta = sqrt(d / a);
        return t < ta ? 0.5 * a * t * t : t < 2 * ta ? d - 0.5 * a * (2 * ta - t) * (2 * ta - t) : d;
    }
    double tc = (d - 2 * da) / v;
    if (t < ta)
        return 0.5 * a * t * t;
    if (t < ta + tc)
        return da + v * (t - ta);
    double td = t - ta - tc;
    return td < ta ? d - 0.5 * a * (ta - td) * (ta - td) : d;
}

/* Simulated seconds the trapezoid over d takes. */
static double duration(double d, double v, double a)
{
    double ta = v / a, da = 0.5 * a * ta * ta;
    return 2 * da > d ? 2 * sqrt(d / a) : 2 * ta + (d - 2 * da) / v;
}

/* The status changed at real time t: moving bit 1, alarm bit 2. */
static void note(mock_stage *m, double t)
{
    mock_lag_note(&m->lag, t, (m->moving ? 1u : 0u) | (m->alarm ? 2u : 0u), m->alarm ? m->alarm_code : 0);
}

static void advance(mock_stage *m)
{
    if (!m->moving || m->stuck)
        return;
    double t = (drv_now() - m->t0) * m->time_scale, d = fabs(m->target - m->start);
    double c = covered(d, m->speed, m->accel, t);
    m->pos = m->start + (m->target > m->start ? c : -c);
    if (c >= d) {
        m->pos = m->target + m->drift_steps;
        m->moving = 0;
        note(m, m->t0 + duration(d, m->speed, m->accel) / m->time_scale); /* when it arrived */
    }
}

static int fault(mock_stage *m, char *err, size_t errlen)
{
    if (m->fail_after > 0 && ++m->calls > m->fail_after) {
        snprintf(err, errlen, "mock stage: no answer (injected timeout)");
        return -1;
    }
    return 0;
}

static int begin(mock_stage *m, double target)
{
    if (m->n_log < MOCK_STAGE_LOG)
        m->log[m->n_log++] = lround(target);
    if (m->deaf)
        return 0; /* the start is lost between the write and the motion */
    if (m->alarm_code) { /* homing works; the first move alarms */
        m->alarm = m->n_log > 1;
        note(m, drv_now());
        return 0;
    }
    advance(m);
    m->start = m->pos;
    m->target = target;
    m->t0 = drv_now();
    m->moving = 1;
    note(m, m->t0);
    return 0;
}

static int ms_start_move(void *hw, long steps, char *err, size_t errlen)
{
    mock_stage *m = hw;
    return fault(m, err, errlen) ? -1 : begin(m, (double)steps);
}

static int ms_start_home(void *hw, char *err, size_t errlen)
{
    mock_stage *m = hw;
    return fault(m, err, errlen) ? -1 : begin(m, 0.0);
}

static int ms_status(void *hw, int *moving, int *alarm, long *code, char *err, size_t errlen)
{
    mock_stage *m = hw;
    if (fault(m, err, errlen))
        return -1;
    advance(m);
    unsigned w;
    mock_lag_read(&m->lag, drv_now(), &w, code);
    *moving = (w & 1) != 0;
    *alarm = (w & 2) != 0;
    return 0;
}

static int ms_read_steps(void *hw, long *steps, char *err, size_t errlen)
{
    mock_stage *m = hw;
    if (fault(m, err, errlen))
        return -1;
    advance(m);
    *steps = lround(m->pos);
    return 0;
}

static int ms_stop(void *hw, char *err, size_t errlen)
{
    mock_stage *m = hw;
    (void)err;
    (void)errlen;
    advance(m);
    m->moving = 0;
    note(m, drv_now());
    return 0;
}

static int ms_reset_alarm(void *hw, char *err, size_t errlen)
{
    (void)hw;
    (void)err;
    (void)errlen;
    return 0;
}

static void ms_close(void *hw)
{
    free(hw);
}

static const drv_stage_hw mock_ops = {ms_start_move, ms_start_home, ms_status, ms_read_steps,
                                      ms_stop,       ms_reset_alarm, ms_close};

int mock_stage_open(const drv_kv *kv, drv_stage *st, char *err, size_t errlen)
{
    drv_stage_params p;
    mock_stage *m = calloc(1, sizeof *m);
    long drift, code, fail_after;
    double start_deg;
    double lag;
    if (!m) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    const char *f = drv_kv_str(kv, "fault", "none");
    if (drv_stage_params_from(kv, &p, err, errlen) ||
        drv_kv_double(kv, "speed", 2000, 1, 1e9, &m->speed, err, errlen) ||
        drv_kv_double(kv, "accel", 8000, 1, 1e12, &m->accel, err, errlen) ||
        drv_kv_double(kv, "time_scale", 1, 1e-3, 1e6, &m->time_scale, err, errlen) ||
        drv_kv_int(kv, "drift_steps", 50, -100000, 100000, &drift, err, errlen) ||
        drv_kv_int(kv, "alarm_code", 0x30, 1, 0xFFFF, &code, err, errlen) ||
        drv_kv_int(kv, "fail_after", 5, 1, 1000000, &fail_after, err, errlen) ||
        drv_kv_double(kv, "status_lag_s", 0, 0, 10, &lag, err, errlen) ||
        drv_kv_double(kv, "start_deg", 0, -360, 360, &start_deg, err, errlen)) {
        free(m);
        return -1;
    }
    if (!strcmp(f, "stuck"))
        m->stuck = 1;
    else if (!strcmp(f, "drift"))
        m->drift_steps = drift;
    else if (!strcmp(f, "alarm"))
        m->alarm_code = code;
    else if (!strcmp(f, "timeout"))
        m->fail_after = (int)fail_after;
    else if (!strcmp(f, "deaf"))
        m->deaf = 1;
    else if (strcmp(f, "none")) {
        drv_kv_error(kv, "fault", err, errlen, "(none, stuck, drift, alarm, timeout, deaf)");
        free(m);
        return -1;
    }
    if (kv->check_only) {
        free(m);
        return 0;
    }
    mock_lag_init(&m->lag, lag, drv_now(), 0, 0);
    m->pos = m->start = m->target = start_deg * p.steps_per_deg; /* where it was left, not homed */
    drv_stage_init(st, kv->section, &mock_ops, m, &p);
    return 0;
}
