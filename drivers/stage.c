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

/* What a start showed. */
enum { SHOWN_BUSY, SHOWN_MOVED, SHOWN_NOTHING };

/* After a start, until the controller's status shows it busy. Controllers
 * refresh their status on a cycle of their own, so the reads right after a
 * start may still show "ready" from before it, and after a short move the
 * busy spell may come and go between two polls. So: busy seen, the motion
 * is under way (wait for its end). Nothing seen within start_timeout_s:
 * if the feedback left where it was or stands at the target, the move
 * happened unseen (the readback decides); otherwise it never started.
 * Arrival is never taken from the feedback before then: a status that
 * lags could still show this move busy at the next start. -1 on an error. */
static int wait_started(drv_stage *st, long from, long target, const char *what, char *err, size_t errlen)
{
    double t0 = drv_now();
    for (;;) {
        int moving;
        if (status(st, what, &moving, err, errlen))
            return -1;
        if (moving)
            return SHOWN_BUSY;
        if (drv_now() - t0 > st->p.start_timeout_s) {
            long steps;
            if (read_steps(st, &steps, err, errlen))
                return -1;
            return steps != from || steps == target ? SHOWN_MOVED : SHOWN_NOTHING;
        }
        drv_sleep(st->p.poll_s);
    }
}

/* Poll until motion ends, an alarm, or the timeout (then stop the stage). */
static int wait_idle(drv_stage *st, const char *what, char *err, size_t errlen)
{
    double t0 = drv_now();
    for (;;) {
        int moving;
        if (status(st, what, &moving, err, errlen))
            return -1;
        if (!moving)
            return 0;
        if (drv_now() - t0 > st->p.move_timeout_s) {
            char e2[DRV_ERRLEN];
            if (st->ops->stop(st->hw, e2, sizeof e2) == 0)
                snprintf(err, errlen, "stage %s did not finish within %g s (stopped)", what, st->p.move_timeout_s);
            else /* not "stopped": it may still be moving */
                snprintf(err, errlen, "stage %s did not finish within %g s, and stopping it failed: %s", what,
                         st->p.move_timeout_s, e2);
            return -1;
        }
        drv_sleep(st->p.poll_s);
    }
}

static int home(drv_stage *st, char *err, size_t errlen)
{
    char e2[DRV_ERRLEN];
    long from, steps;
    st->ops->reset_alarm(st->hw, e2, sizeof e2); /* a stale alarm blocks homing; its failure is not ours */
    if (read_steps(st, &from, err, errlen) || st->ops->start_home(st->hw, err, errlen))
        return -1;
    /* a stage already at its home may show no motion at all: after the
     * start timeout its position decides */
    int shown = wait_started(st, from, 0, "homing", err, errlen);
    if (shown < 0 || (shown == SHOWN_BUSY && wait_idle(st, "homing", err, errlen)))
        return -1;
    drv_sleep(st->p.settle_s);
    if (read_steps(st, &steps, err, errlen))
        return -1;
    if (fabs(steps / st->p.steps_per_deg) > st->p.tolerance_deg) {
        if (shown == SHOWN_NOTHING)
            snprintf(err, errlen, "homing did not start within %g s (start_timeout_s): stage reads %.4f deg",
                     st->p.start_timeout_s, steps / st->p.steps_per_deg);
        else
            snprintf(err, errlen, "stage reads %.4f deg after homing, not 0", steps / st->p.steps_per_deg);
        return -1;
    }
    st->homed = 1;
    return 0;
}

int drv_stage_home(drv_stage *st, char *err, size_t errlen)
{
    return named(st, home(st, err, errlen), err, errlen);
}

static int move_once(drv_stage *st, double deg, char *err, size_t errlen)
{
    long target = lround(deg * st->p.steps_per_deg), from;
    if (read_steps(st, &from, err, errlen))
        return -1;
    if (from == target)
        return 0; /* already there: a start would show nothing to wait for */
    if (st->ops->start_move(st->hw, target, err, errlen))
        return -1;
    int shown = wait_started(st, from, target, "move", err, errlen);
    if (shown == SHOWN_NOTHING)
        snprintf(err, errlen,
                 "move to %.4f deg did not start within %g s (start_timeout_s): status ready, feedback at %.4f deg",
                 deg, st->p.start_timeout_s, from / st->p.steps_per_deg);
    if (shown < 0 || shown == SHOWN_NOTHING)
        return -1;
    return shown == SHOWN_BUSY ? wait_idle(st, "move", err, errlen) : 0;
}

static int move(drv_stage *st, double deg, char *err, size_t errlen)
{
    if (!isfinite(deg) || deg < st->p.min_deg || deg > st->p.max_deg) {
        snprintf(err, errlen, "target %g deg outside the soft limits [%g, %g]", deg, st->p.min_deg, st->p.max_deg);
        return -1;
    }
    if (!st->homed) {
        snprintf(err, errlen, "stage not homed");
        return -1;
    }
    long steps;
    if (read_steps(st, &steps, err, errlen))
        return -1;
    /* backlash: arrive at every target moving upward, from at least
     * backlash below it (clipped at the lower limit) */
    double now = steps / st->p.steps_per_deg, pre = fmax(st->p.min_deg, deg - st->p.backlash_deg);
    if (st->p.backlash_deg > 0 && now > pre && move_once(st, pre, err, errlen))
        return -1;
    if (move_once(st, deg, err, errlen))
        return -1;
    drv_sleep(st->p.settle_s);
    if (read_steps(st, &steps, err, errlen))
        return -1;
    double got = steps / st->p.steps_per_deg;
    if (fabs(got - deg) > st->p.tolerance_deg) {
        snprintf(err, errlen, "stage at %.4f deg after a move to %.4f deg (tolerance %g)", got, deg,
                 st->p.tolerance_deg);
        return -1;
    }
    return 0;
}

int drv_stage_move(drv_stage *st, double deg, char *err, size_t errlen)
{
    return named(st, move(st, deg, err, errlen), err, errlen);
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
