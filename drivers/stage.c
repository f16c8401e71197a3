/* stage.c - the motion rules every stage obeys, over any backend: soft
 * limits, backlash approach, the start handshake, waiting with a timeout,
 * settling, and the position check. Every message starts with the
 * stage's name, so an operator with two stages knows which one failed. */
#include "stage.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

int drv_stage_params_from(const drv_kv *kv, drv_stage_params *p, char *err, size_t errlen)
{
    if (drv_kv_double(kv, "steps_per_deg", 100, 1e-3, 1e9, &p->steps_per_deg, err, errlen) ||
        drv_kv_double(kv, "min_deg", -90, -360, 360, &p->min_deg, err, errlen) ||
        drv_kv_double(kv, "max_deg", 90, -360, 360, &p->max_deg, err, errlen) ||
        drv_kv_double(kv, "backlash_deg", 0.5, 0, 10, &p->backlash_deg, err, errlen) ||
        drv_kv_double(kv, "settle_s", 0.05, 0, 60, &p->settle_s, err, errlen) ||
        drv_kv_double(kv, "tolerance_deg", 0.01, 1e-6, 10, &p->tolerance_deg, err, errlen) ||
        drv_kv_double(kv, "move_timeout_s", 60, 1e-3, 3600, &p->move_timeout_s, err, errlen) ||
        drv_kv_double(kv, "start_timeout_s", 1, 1e-3, 60, &p->start_timeout_s, err, errlen) ||
        drv_kv_double(kv, "poll_s", 0.01, 1e-4, 1, &p->poll_s, err, errlen))
        return -1;
    if (p->min_deg >= p->max_deg) {
        char what[DRV_ERRLEN];
        snprintf(what, sizeof what, "must be above min_deg (%g)", p->min_deg);
        drv_kv_error(kv, "max_deg", err, errlen, what);
        return -1;
    }
    return 0;
}

void drv_stage_init(drv_stage *st, const char *name, const drv_stage_hw *ops, void *hw, const drv_stage_params *p)
{
    memset(st, 0, sizeof *st);
    st->ops = ops;
    st->hw = hw;
    st->p = *p;
    snprintf(st->name, sizeof st->name, "%s", name && *name ? name : "stage");
}

/* rc, with err prefixed by "[name] " once when rc says it failed. */
static int named(const drv_stage *st, int rc, char *err, size_t errlen)
{
    char tag[64];
    snprintf(tag, sizeof tag, "[%s] ", st->name);
    if (rc && strncmp(err, tag, strlen(tag))) {
        char inner[DRV_ERRLEN];
        snprintf(inner, sizeof inner, "%s", err);
        snprintf(err, errlen, "%s%s", tag, inner);
    }
    return rc ? -1 : 0;
}

static int read_steps(drv_stage *st, long *steps, char *err, size_t errlen)
{
    if (st->ops->read_steps(st->hw, steps, err, errlen))
        return -1;
    st->last_deg = *steps / st->p.steps_per_deg;
    st->have_last = 1;
    return 0;
}

/* The status; an alarm is an error with its code. */
static int status(drv_stage *st, const char *what, int *moving, char *err, size_t errlen)
{
    int alarm;
    long code;
    if (st->ops->status(st->hw, moving, &alarm, &code, err, errlen))
        return -1;
    if (alarm) {
        snprintf(err, errlen, "stage alarm 0x%lX during %s", (unsigned long)code, what);
        return -1;
    }
    return 0;
}

/* One stage's motion, advanced a poll at a time so that two stages can
 * move at once from one thread (they may share one bus, whose requests
 * must not interleave). A motion is up to two legs (the backlash
 * approach, then the target; or homing), each: start, the start
 * handshake, the wait for its end; then the settle time and the
 * readback check. */
typedef enum { M_START, M_STARTING, M_MOVING, M_SETTLING, M_DONE } phase;

typedef struct {
    drv_stage *st;
    int homing;          /* 1: homing (one leg to 0), 0: a move */
    double deg;          /* where it must end */
    double legs[2];      /* targets in deg; homing: one leg to 0 */
    int n_legs, leg;
    long from, target;   /* the leg's, in steps */
    phase ph;
    double t0;           /* when the phase began */
    int shown_nothing;   /* homing: a start that showed nothing, its position decides */
    char err[DRV_ERRLEN];
} mover;

/* What its messages call it. */
static const char *what(const mover *m)
{
    return m->homing ? "homing" : "move";
}

/* After a start, until the controller's status shows it busy. Controllers
 * refresh their status on a cycle of their own, so the reads right after a
 * start may still show "ready" from before it, and after a short move the
 * busy spell may come and go between two polls. So: busy seen, the motion
 * is under way (wait for its end). Nothing seen within start_timeout_s:
 * if the feedback left where it was or stands at the target, the move
 * happened unseen (the readback decides); otherwise it never started.
 * Arrival is never taken from the feedback before then: a status that
 * lags could still show this move busy at the next start. */
static int poll_starting(mover *m, int *leg_done)
{
    drv_stage *st = m->st;
    int moving;
    if (status(st, what(m), &moving, m->err, sizeof m->err))
        return -1;
    if (moving) {
        m->ph = M_MOVING, m->t0 = drv_now();
        return 0;
    }
    if (drv_now() - m->t0 <= st->p.start_timeout_s)
        return 0;
    long steps;
    if (read_steps(st, &steps, m->err, sizeof m->err))
        return -1;
    if (steps != m->from || steps == m->target) {
        *leg_done = 1;
        return 0;
    }
    if (m->homing) { /* the readback after settling says why */
        m->shown_nothing = *leg_done = 1;
        return 0;
    }
    snprintf(m->err, sizeof m->err,
             "move to %.4f deg did not start within %g s (start_timeout_s): status ready, feedback at %.4f deg",
             m->legs[m->leg], st->p.start_timeout_s, m->from / st->p.steps_per_deg);
    return -1;
}

/* Until motion ends, an alarm, or the timeout (then the stage is stopped). */
static int poll_moving(mover *m, int *leg_done)
{
    drv_stage *st = m->st;
    int moving;
    if (status(st, what(m), &moving, m->err, sizeof m->err))
        return -1;
    if (!moving) {
        *leg_done = 1;
        return 0;
    }
    if (drv_now() - m->t0 <= st->p.move_timeout_s)
        return 0;
    char e2[DRV_ERRLEN];
    if (st->ops->stop(st->hw, e2, sizeof e2) == 0)
        snprintf(m->err, sizeof m->err, "stage %s did not finish within %g s (stopped)", what(m),
                 st->p.move_timeout_s);
    else /* not "stopped": it may still be moving */
        snprintf(m->err, sizeof m->err, "stage %s did not finish within %g s, and stopping it failed: %.150s", what(m),
                 st->p.move_timeout_s, e2);
    return -1;
}

/* Start the current leg; a target the stage is at (to the step) starts
 * nothing, since a start would show nothing to wait for. */
static int start_leg(mover *m, int *leg_done)
{
    drv_stage *st = m->st;
    m->target = lround(m->legs[m->leg] * st->p.steps_per_deg);
    if (m->homing) {
        char e2[DRV_ERRLEN];
        st->ops->reset_alarm(st->hw, e2, sizeof e2); /* a stale alarm blocks homing; its failure is not ours */
    }
    if (read_steps(st, &m->from, m->err, sizeof m->err))
        return -1;
    if (!m->homing && m->from == m->target) {
        *leg_done = 1;
        return 0;
    }
    if (m->homing ? st->ops->start_home(st->hw, m->err, sizeof m->err)
               : st->ops->start_move(st->hw, m->target, m->err, sizeof m->err))
        return -1;
    m->ph = M_STARTING, m->t0 = drv_now();
    return 0;
}

/* The readback after settling, against where the motion had to end. */
static int check_arrival(mover *m)
{
    drv_stage *st = m->st;
    long steps;
    if (read_steps(st, &steps, m->err, sizeof m->err))
        return -1;
    double got = steps / st->p.steps_per_deg;
    if (fabs(got - m->deg) <= st->p.tolerance_deg) {
        if (m->homing)
            st->homed = 1;
        m->ph = M_DONE;
        return 0;
    }
    if (!m->homing)
        snprintf(m->err, sizeof m->err, "stage at %.4f deg after a move to %.4f deg (tolerance %g)", got, m->deg,
                 st->p.tolerance_deg);
    else if (m->shown_nothing)
        snprintf(m->err, sizeof m->err, "homing did not start within %g s (start_timeout_s): stage reads %.4f deg",
                 st->p.start_timeout_s, got);
    else
        snprintf(m->err, sizeof m->err, "stage reads %.4f deg after homing, not 0", got);
    return -1;
}

/* One poll of m: whatever its phase allows now, without waiting. */
static int advance(mover *m)
{
    int leg_done = 0, rc = 0;
    switch (m->ph) {
    case M_START: /* the status at once, as a blocking wait would read it */
        rc = start_leg(m, &leg_done);
        if (rc == 0 && !leg_done)
            rc = poll_starting(m, &leg_done);
        break;
    case M_STARTING:
        rc = poll_starting(m, &leg_done);
        break;
    case M_MOVING:
        rc = poll_moving(m, &leg_done);
        break;
    case M_SETTLING:
        return drv_now() - m->t0 >= m->st->p.settle_s ? check_arrival(m) : 0;
    case M_DONE:
        return 0;
    }
    if (rc == 0 && leg_done) {
        if (++m->leg < m->n_legs)
            m->ph = M_START;
        else
            m->ph = M_SETTLING, m->t0 = drv_now();
    }
    return rc;
}

/* A move's legs: within the soft limits, homed; backlash: arrive at every
 * target moving upward, from at least backlash below it (clipped at the
 * lower limit). */
static int plan_move(mover *m, drv_stage *st, double deg)
{
    memset(m, 0, sizeof *m);
    m->st = st, m->deg = deg;
    if (!isfinite(deg) || deg < st->p.min_deg || deg > st->p.max_deg) {
        snprintf(m->err, sizeof m->err, "target %g deg outside the soft limits [%g, %g]", deg, st->p.min_deg,
                 st->p.max_deg);
        return -1;
    }
    if (!st->homed) {
        snprintf(m->err, sizeof m->err, "stage not homed");
        return -1;
    }
    long steps;
    if (read_steps(st, &steps, m->err, sizeof m->err))
        return -1;
    double now = steps / st->p.steps_per_deg, pre = fmax(st->p.min_deg, deg - st->p.backlash_deg);
    if (st->p.backlash_deg > 0 && now > pre)
        m->legs[m->n_legs++] = pre;
    m->legs[m->n_legs++] = deg;
    return 0;
}

/* After m[i] failed: the others still in motion are stopped (a scan that
 * failed must not leave a stage running), their positions no longer
 * known (they may still be slowing down); err gets m[i]'s message,
 * named, and what became of each other one. */
static int failed(mover *m, int n, int i, char *err, size_t errlen)
{
    snprintf(err, errlen, "%s", m[i].err);
    named(m[i].st, -1, err, errlen);
    for (int j = 0; j < n; j++) {
        if (j == i || !(m[j].ph == M_STARTING || m[j].ph == M_MOVING))
            continue;
        char e2[DRV_ERRLEN];
        int stopped = m[j].st->ops->stop(m[j].st->hw, e2, sizeof e2) == 0;
        m[j].st->have_last = 0;
        size_t used = strlen(err);
        if (used + 1 < errlen)
            snprintf(err + used, errlen - used, stopped ? "; [%s] stopped" : "; [%s] stopping it failed: %s",
                     m[j].st->name, e2);
    }
    return -1;
}

/* Run movers m[n] to their ends, polling each in turn; on a failure see
 * failed(). */
static int run(mover *m, int n, char *err, size_t errlen)
{
    for (;;) {
        int busy = 0;
        double nap = 1;
        for (int i = 0; i < n; i++) {
            if (advance(&m[i]))
                return failed(m, n, i, err, errlen);
            if (m[i].ph != M_DONE) {
                busy = 1;
                nap = fmin(nap, m[i].ph == M_SETTLING ? fmax(0, m[i].st->p.settle_s - (drv_now() - m[i].t0))
                                : m[i].ph == M_START  ? 0
                                                       : m[i].st->p.poll_s);
            }
        }
        if (!busy)
            return 0;
        if (nap > 0)
            drv_sleep(nap);
    }
}

int drv_stage_home(drv_stage *st, char *err, size_t errlen)
{
    mover m = {.st = st, .homing = 1, .deg = 0, .legs = {0}, .n_legs = 1};
    return run(&m, 1, err, errlen);
}

int drv_stage_move(drv_stage *st, double deg, char *err, size_t errlen)
{
    mover m;
    if (plan_move(&m, st, deg)) {
        snprintf(err, errlen, "%s", m.err);
        return named(st, -1, err, errlen);
    }
    return run(&m, 1, err, errlen);
}

int drv_stage_move_pair(drv_stage *a, double deg_a, drv_stage *b, double deg_b, char *err, size_t errlen)
{
    mover m[2];
    for (int i = 0; i < 2; i++)
        if (plan_move(&m[i], i ? b : a, i ? deg_b : deg_a)) {
            snprintf(err, errlen, "%s", m[i].err);
            return named(m[i].st, -1, err, errlen);
        }
    return run(m, 2, err, errlen);
}

int drv_stage_position(drv_stage *st, double *deg, char *err, size_t errlen)
{
    long steps;
    if (named(st, read_steps(st, &steps, err, errlen), err, errlen))
        return -1;
    *deg = steps / st->p.steps_per_deg;
    return 0;
}

int drv_stage_busy(drv_stage *st, int *busy, char *err, size_t errlen)
{
    int alarm;
    long code;
    return named(st, st->ops->status(st->hw, busy, &alarm, &code, err, errlen), err, errlen);
}

int drv_stage_stop(drv_stage *st, char *err, size_t errlen)
{
    return named(st, st->ops->stop(st->hw, err, errlen), err, errlen);
}

void drv_stage_close(drv_stage *st)
{
    if (st->ops && st->ops->close)
        st->ops->close(st->hw);
    memset(st, 0, sizeof *st);
}
