/* scan.c - one scan, start to end, in the scan worker thread: home, dark
 * (shutter closed), reference (sample out, detector in the beam), then the
 * plan's points from the first one not yet stored, each committed as it is
 * read. Between points it obeys pause, abort and stop requests and the
 * interlock; any driver error ends the scan as failed with the message.
 *
 * BSDF = (S - S_dark) / ((S_ref - S_dark) Omega |cos ts|), DESIGN.md 3. */
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "adaptive.h"
#include "daemon_int.h"
#include "log.h"

#define ETA_WINDOW 20

typedef struct {
    gd_daemon *d;
    gd_store *s;
    long id;
    gd_request req;
    gd_plan plan;
    int segment;
    double dark, dark_std, ref;
    double times[ETA_WINDOW]; /* seconds per point, the last few */
    int n_times;
    char err[GD_ERRLEN];
    int err_kind;
    size_t fit_on;  /* the latest step's fit was on the first fit_on points (0: none yet) */
    int fit_nodes;  /* and had these hybrid nodes */
} scan_run;

/* What the worker must do next, from the requests (mu not held). */
enum { GO, PAUSE, ABORT, STOP };

static int request(gd_daemon *d)
{
    pthread_mutex_lock(&d->mu);
    int r = d->req_stop ? STOP : d->req_abort ? ABORT : d->req_pause ? PAUSE : GO;
    pthread_mutex_unlock(&d->mu);
    return r;
}

static int fail_kind(scan_run *r, int kind)
{
    r->err_kind = kind;
    return -1;
}

static int interlock(scan_run *r, int *closed)
{
    int rc = drv_io_interlock(&r->d->lab.io, closed, r->err, sizeof r->err);
    pthread_mutex_lock(&r->d->mu);
    r->d->st.interlock_closed = *closed;
    pthread_mutex_unlock(&r->d->mu);
    return rc ? fail_kind(r, GD_ERR_IO) : 0;
}

static int move(scan_run *r, double ti, double arm)
{
    gd_lab *lab = &r->d->lab;
    /* the stages are ours during the scan and were read after their last
     * moves: no feedback read per point to see they are still there (a
     * second reading of a place moves nothing). A new incidence moves
     * both at once (the cost model's assumption, gd_point_seconds) */
    int sample_there = lab->sample.have_last && fabs(lab->sample.last_deg - ti) <= lab->sample.p.tolerance_deg;
    int arm_there = lab->arm.have_last && fabs(lab->arm.last_deg - arm) <= lab->arm.p.tolerance_deg;
    int rc = sample_there && arm_there ? 0
             : sample_there            ? drv_stage_move(&lab->arm, arm, r->err, sizeof r->err)
             : arm_there               ? drv_stage_move(&lab->sample, ti, r->err, sizeof r->err)
                                       : drv_stage_move_pair(&lab->sample, ti, &lab->arm, arm, r->err, sizeof r->err);
    gd_status_angles(r->d);
    return rc ? fail_kind(r, GD_ERR_STAGE) : 0;
}

/* Open the shutter: 0, 1 when the door opened just now (the caller goes
 * back to the gate, which pauses), -1 on an io error. */
static int open_shutter(scan_run *r)
{
    if (gd_lab_shutter(&r->d->lab, 1, r->err, sizeof r->err) == 0)
        return 0;
    int closed;
    if (interlock(r, &closed))
        return -1;
    return closed ? fail_kind(r, GD_ERR_IO) : 1;
}

static int read_detector(scan_run *r, drv_reading *rd)
{
    return drv_detector_read(&r->d->lab.det, rd, r->err, sizeof r->err) ? fail_kind(r, GD_ERR_DETECTOR) : 0;
}

/* Home both stages and set up the detector. */
static int prepare(scan_run *r)
{
    gd_lab *lab = &r->d->lab;
    gd_scan_set_state(r->d, r->s, r->id, GD_SCAN_HOMING, NULL);
    if (gd_lab_shutter(lab, 0, r->err, sizeof r->err))
        return fail_kind(r, GD_ERR_IO);
    int rc = drv_stage_home(&lab->sample, r->err, sizeof r->err) || drv_stage_home(&lab->arm, r->err, sizeof r->err);
    gd_status_angles(r->d);
    if (rc)
        return fail_kind(r, GD_ERR_STAGE);
    if (drv_detector_wavelength(&lab->det, r->req.wavelength_nm, r->err, sizeof r->err) ||
        drv_detector_averaging(&lab->det, r->req.averaging, r->err, sizeof r->err) ||
        drv_detector_range(&lab->det, 0, r->err, sizeof r->err))
        return fail_kind(r, GD_ERR_DETECTOR);
    return 0;
}

/* Dark with the shutter closed, then the undeviated beam without sample.
 * 0, 1 when the door opened before the beam was read, -1. */
static int dark_and_reference(scan_run *r)
{
    gd_lab *lab = &r->d->lab;
    drv_reading rd;
    gd_scan_set_state(r->d, r->s, r->id, GD_SCAN_REFERENCE, NULL);
    if (gd_lab_shutter(lab, 0, r->err, sizeof r->err))
        return fail_kind(r, GD_ERR_IO);
    /* every point is divided by these two: average them longer */
    if (drv_detector_averaging(&lab->det, r->d->cfg->scan.reference_averaging, r->err, sizeof r->err))
        return fail_kind(r, GD_ERR_DETECTOR);
    if (move(r, lab->clear_deg, 0) || read_detector(r, &rd))
        return -1;
    r->dark = rd.value;
    r->dark_std = rd.std;
    if (gd_store_reading(r->s, r->id, "dark", r->segment, rd.value, rd.std, r->err, sizeof r->err))
        return fail_kind(r, GD_ERR_STORE);
    int open = open_shutter(r);
    if (open)
        return open;
    int rc = read_detector(r, &rd);
    char e2[DRV_ERRLEN]; /* a second error, dropped: r->err keeps the first */
    if (gd_lab_shutter(lab, 0, rc ? e2 : r->err, rc ? sizeof e2 : sizeof r->err) && !rc)
        return fail_kind(r, GD_ERR_IO);
    int closed;
    if (rc || interlock(r, &closed))
        return -1;
    if (!closed) /* the door opened during the reading: read it again once closed */
        return 1;
    r->ref = rd.value;
    if (drv_detector_averaging(&lab->det, r->req.averaging, r->err, sizeof r->err))
        return fail_kind(r, GD_ERR_DETECTOR);
    if (gd_store_reading(r->s, r->id, "reference", r->segment, rd.value, rd.std, r->err, sizeof r->err))
        return fail_kind(r, GD_ERR_STORE);
    if (rd.over_range || !(r->ref - r->dark > 10 * (rd.std + r->dark_std) && r->ref - r->dark > 0)) {
        snprintf(r->err, sizeof r->err, "reference %.4g W is not clearly above the dark %.4g W%s: is the source on?",
                 r->ref, r->dark, rd.over_range ? " (over range)" : "");
        return fail_kind(r, GD_ERR_DETECTOR);
    }
    gd_log(GD_LOG_INFO, "scan %ld: dark %.4g W, reference %.4g W", r->id, r->dark, r->ref);
    return 0;
}

/* Wait in "paused" until resume (with the interlock closed), abort or stop. */
static int paused(scan_run *r, const char *reason)
{
    gd_daemon *d = r->d;
    if (gd_lab_shutter(&d->lab, 0, r->err, sizeof r->err)) /* not paused with the light on: failed */
        return fail_kind(r, GD_ERR_IO);
    gd_scan_set_state(d, r->s, r->id, GD_SCAN_PAUSED, reason);
    gd_store_event(r->s, r->id, "info", reason);
    gd_log(GD_LOG_INFO, "scan %ld paused: %s", r->id, reason);
    for (;;) {
        int closed;
        if (interlock(r, &closed))
            return -1;
        pthread_mutex_lock(&d->mu);
        int what = d->req_stop ? STOP : d->req_abort ? ABORT : -1;
        if (what < 0 && d->req_resume && closed) {
            d->req_resume = d->req_pause = 0;
            what = GO;
        }
        d->req_resume = 0; /* a resume refused on an open interlock is not remembered */
        if (what < 0) {
            struct timespec ts;
            clock_gettime(CLOCK_REALTIME, &ts);
            ts.tv_nsec += 100000000;
            if (ts.tv_nsec >= 1000000000)
                ts.tv_sec++, ts.tv_nsec -= 1000000000;
            pthread_cond_timedwait(&d->cv, &d->mu, &ts);
        }
        pthread_mutex_unlock(&d->mu);
        if (what == GO) {
            /* someone may have been in the lab: the next point moves and
             * reads both stages back, whatever they were known to be at */
            d->lab.sample.have_last = d->lab.arm.have_last = 0;
            gd_scan_set_state(d, r->s, r->id, GD_SCAN_MEASURING, NULL);
            gd_store_event(r->s, r->id, "info", "resumed");
            gd_log(GD_LOG_INFO, "scan %ld resumed", r->id);
            return GO;
        }
        if (what >= 0)
            return what;
    }
}

/* The ETA from the last few points' mean time: the points left of the
 * plan, or of an adaptive scan's prediction (mu held). */
static void eta(scan_run *r, long done)
{
    int m = r->n_times < ETA_WINDOW ? r->n_times : ETA_WINDOW;
    double mean = 0;
    for (int i = 0; i < m; i++)
        mean += r->times[i] / m;
    gd_status *st = &r->d->st;
    const gd_adaptive_status *a = &st->adaptive;
    long planned = (long)r->plan.n - done, more = 0;
    char what[96];
    if (!r->req.adaptive.on || a->stopped || a->scan_id != r->id)
        snprintf(what, sizeof what, "%ld points left of the plan", planned);
    else if (a->predicted_total == 0) /* no fit yet: the coarse pass is all that is known */
        snprintf(what, sizeof what, "%ld points left of the coarse pass (the rounds after it: from its fit)",
                 planned);
    else {
        more = a->predicted_total > (long)r->plan.n ? a->predicted_total - (long)r->plan.n : 0;
        snprintf(what, sizeof what, "about %ld points left (%ld planned, %ld more predicted)", planned + more,
                 planned, more);
    }
    st->eta_s = m ? mean * (double)(planned + more) : -1;
    snprintf(st->eta_basis, sizeof st->eta_basis, "%s at %.3g s each (the last %d)", what, mean, m);
}

static void progress(scan_run *r, long seq, double seconds)
{
    r->times[r->n_times++ % ETA_WINDOW] = seconds;
    pthread_mutex_lock(&r->d->mu);
    r->d->st.done = seq + 1;
    r->d->st.total = (long)r->plan.n;
    eta(r, seq + 1);
    r->d->st.points_total++;
    pthread_mutex_unlock(&r->d->mu);
}

/* One point: move, open, read, close, store. 0 stored; 1 not stored
 * because the door opened during the reading (the next pass pauses). */
static int measure(scan_run *r, long seq)
{
    gd_lab *lab = &r->d->lab;
    const gd_point *p = &r->plan.pts[seq];
    drv_reading rd;
    if (move(r, p->ti_deg, p->arm_deg))
        return -1;
    int open = open_shutter(r);
    if (open)
        return open;
    int rc = read_detector(r, &rd);
    char e2[DRV_ERRLEN]; /* a second error, dropped: r->err keeps the first */
    if (gd_lab_shutter(lab, 0, rc ? e2 : r->err, rc ? sizeof e2 : sizeof r->err) && !rc)
        return fail_kind(r, GD_ERR_IO); /* a shutter that does not close ends the scan */
    int closed;
    if (rc || interlock(r, &closed))
        return -1;
    if (!closed) {
        char msg[GD_ERRLEN];
        snprintf(msg, sizeof msg, "point %ld discarded: the interlock opened during its reading", seq);
        gd_store_event(r->s, r->id, "warning", msg);
        return 1;
    }
    double cs = fabs(cos(p->ts_deg * M_PI / 180)), norm = (r->ref - r->dark) * lab->omega_sr * cs;
    gd_meas m = {rd.value, rd.std, r->dark, r->ref, (rd.value - r->dark) / norm,
                 sqrt(rd.std * rd.std + r->dark_std * r->dark_std) / norm, 0, rd.over_range};
    if (gd_store_point(r->s, r->id, seq, p, &m, r->err, sizeof r->err))
        return fail_kind(r, GD_ERR_STORE);
    return 0;
}

/* Before light reaches the sample: obey requests, pause on an open door.
 * GO, ABORT, STOP, or -1 on an io error. */
static int gate(scan_run *r)
{
    for (;;) {
        int what = request(r->d), closed;
        if (what == GO && interlock(r, &closed))
            return -1;
        if (what == GO && closed)
            return GO;
        if (what == GO || what == PAUSE)
            what = paused(r, what == GO ? "interlock opened: shutter closed" : "paused on request");
        if (what != GO)
            return what;
    }
}

/* After point seq: when it ends an incidence that is not the last, its
 * curves are complete and the running estimate refits on every incidence
 * so far (the plan steps through the incidences once). */
static void incidence_done(scan_run *r, long seq)
{
    const gd_point *p = r->plan.pts;
    if (r->req.adaptive.on) /* its own rounds' fits are its estimate (grow) */
        return;
    if (seq + 1 >= (long)r->plan.n || p[seq + 1].ti_deg == p[seq].ti_deg)
        return; /* the last one's curves go to the scan's own fit */
    double ti[16];
    int k = 0;
    for (long i = 0; i <= seq && k < 16; i++)
        if (k == 0 || p[i].ti_deg != ti[k - 1])
            ti[k++] = p[i].ti_deg;
    pthread_mutex_lock(&r->d->mu);
    gd_estimate_request(r->d, r->id, k, ti);
    pthread_mutex_unlock(&r->d->mu);
}

/* The step into the status (and its fit as the running estimate). */
static void show_step(scan_run *r, const gd_adaptive_step *st, const fit_obs *obs, size_t n, double seconds,
                      double idle, int ahead)
{
    gd_daemon *d = r->d;
    pthread_mutex_lock(&d->mu);
    gd_adaptive_status *a = &d->st.adaptive;
    a->choosing_s += seconds;
    a->idle_s += idle;
    a->ahead += ahead && st->n > 0;
    a->choosing = 0;
    a->stopped = st->stop;
    a->fallback = st->fallback;
    a->rounds += st->n > 0;
    snprintf(a->reason, sizeof a->reason, "%s", st->reason);
    a->worst_rel_std = st->worst_rel_std;
    snprintf(a->worst, sizeof a->worst, "%s", st->worst);
    a->minutes = st->minutes;
    a->predicted_total = st->predicted_total;
    snprintf(a->basis, sizeof a->basis, "%s", st->basis);
    if (st->have_fit && st->fit.status != FIT_FAILED) {
        gd_estimate_show(d, r->id, &st->fit, obs, n, 0);
        if (!st->stop) /* beside the next round; at the stop the fit's own check is sooner */
            gd_estimate_prepare(d, r->id);
    }
    pthread_mutex_unlock(&d->mu);
}

static void set_choosing(gd_daemon *d, int on)
{
    pthread_mutex_lock(&d->mu);
    d->st.adaptive.choosing = on;
    pthread_mutex_unlock(&d->mu);
}

/* A step made: its round into the plan and the store, or its stop. 0
 * grown, 1 complete, -1 failed. Frees st. */
static int apply_step(scan_run *r, gd_adaptive_step *st, const fit_obs *obs, size_t n, double seconds, double idle,
                      int ahead)
{
    gd_log(GD_LOG_INFO, "scan %ld: %s%s", r->id, st->reason, ahead ? " (chosen while the last round was measured)" : "");
    if (st->stop || st->warning) /* why it falls back is said before the round is stored */
        gd_store_event(r->s, r->id, st->warning ? "warning" : "info", st->reason);
    if (!st->stop) {
        gd_point *grown = realloc(r->plan.pts, (r->plan.n + st->n) * sizeof *grown);
        if (!grown)
            snprintf(r->err, sizeof r->err, "out of memory growing the plan");
        else
            r->plan.pts = grown;
        if (!grown || gd_store_plan_grow(r->s, r->id, st->pts, st->n, r->plan.n, r->err, sizeof r->err)) {
            gd_adaptive_step_free(st);
            set_choosing(r->d, 0);
            return fail_kind(r, GD_ERR_STORE);
        }
        memcpy(r->plan.pts + r->plan.n, st->pts, st->n * sizeof *st->pts);
        r->plan.n += st->n;
    }
    show_step(r, st, obs, n, seconds, idle, ahead); /* once stored: the status never shows a round that is not */
    int stopped = st->stop;
    gd_adaptive_step_free(st);
    if (stopped)
        return 1;
    pthread_mutex_lock(&r->d->mu);
    r->d->st.total = (long)r->plan.n;
    eta(r, r->d->st.done);
    pthread_mutex_unlock(&r->d->mu);
    return 0;
}

/* An adaptive scan whose plan is all measured: its next round into the
 * plan and the store, or its end. 0 grown, 1 complete, STOP (goniod
 * stops), -1 failed. */
static int grow(scan_run *r)
{
    gd_daemon *d = r->d;
    fit_obs *obs;
    size_t n;
    if (gd_store_observations(r->s, r->id, (long)r->plan.n, &obs, &n, r->err, sizeof r->err))
        return fail_kind(r, GD_ERR_STORE);
    set_choosing(d, 1);
    gd_adaptive_step st;
    gd_lab *lab = &d->lab;
    double t0 = drv_now();
    int rc = gd_adaptive_next(d->cfg, &r->req, &r->plan, r->plan.n, obs, n, lab->arm.p.min_deg, lab->arm.p.max_deg,
                              d->cfg->blind_zone_deg, &d->fit_cancel, &st, r->err, sizeof r->err);
    if (rc) {
        free(obs);
        set_choosing(d, 0);
        return rc > 0 ? STOP : -1; /* the simulator or memory: no part of the instrument failed */
    }
    double seconds = drv_now() - t0;
    r->fit_on = st.have_fit ? r->plan.n : 0; /* before the plan grows */
    r->fit_nodes = st.have_fit ? st.fit.hybrid_nodes : 0;
    rc = apply_step(r, &st, obs, n, seconds, seconds, 0);
    free(obs);
    return rc;
}

/* The next step chosen ahead, in a thread of its own while the last
 * round is measured: the stages need not wait for the fit (adaptive.h,
 * measured < plan->n). It reads the worker's plan, which does not change
 * until it is joined, and owns obs. Without a thread the same step is
 * made in the worker after the round: the choice never depends on it. */
typedef struct {
    scan_run *r;
    size_t measured;
    fit_obs *obs;
    size_t n;
    pthread_t th;
    int started, threaded;
    atomic_int cancel; /* raised when the choice is discarded (abort, stop, an error) */
    int rc;
    gd_adaptive_step st;
    char err[GD_ERRLEN];
    double seconds;
} ahead;

static void *ahead_main(void *arg)
{
    ahead *a = arg;
    gd_daemon *d = a->r->d;
    double t0 = drv_now();
    a->rc = gd_adaptive_next(d->cfg, &a->r->req, &a->r->plan, a->measured, a->obs, a->n, d->lab.arm.p.min_deg,
                             d->lab.arm.p.max_deg, d->cfg->blind_zone_deg, &a->cancel, &a->st, a->err,
                             sizeof a->err);
    a->seconds = drv_now() - t0;
    set_choosing(d, 0);
    return NULL;
}

/* Where the last round starts, when the next one may be chosen ahead of
 * its readings: a round after the coarse pass that is not the fallback
 * (whose readings decide whether the model steers again); else plan->n. */
static size_t ahead_from(const gd_plan *p)
{
    int k = gd_plan_rounds(p);
    size_t i = p->n;
    while (k > 0 && i > 0 && p->pts[i - 1].round == k)
        i--;
    return k > 0 && i < p->n && p->pts[i].why != GD_WHY_FALLBACK ? i : p->n;
}

/* Start choosing ahead on the points before measured. 0 started or left
 * to the sequential step (no thread to be had), -1 the store failed. */
static int ahead_start(scan_run *r, ahead *a, size_t measured)
{
    *a = (ahead){.r = r, .measured = measured};
    atomic_init(&a->cancel, 0);
    if (gd_store_observations(r->s, r->id, (long)measured, &a->obs, &a->n, r->err, sizeof r->err))
        return fail_kind(r, GD_ERR_STORE);
    a->started = 1;
    set_choosing(r->d, 1);
    a->threaded = pthread_create(&a->th, NULL, ahead_main, a) == 0;
    if (!a->threaded)
        set_choosing(r->d, 0);
    return 0;
}

/* The choice ahead discarded: a resume makes it again. */
static void ahead_discard(ahead *a)
{
    if (!a->started)
        return;
    atomic_store(&a->cancel, 1);
    if (a->threaded)
        pthread_join(a->th, NULL);
    else
        a->rc = 1; /* never made */
    if (a->rc == 0)
        gd_adaptive_step_free(&a->st);
    free(a->obs);
    set_choosing(a->r->d, 0);
}

/* Join the choice made ahead (or make it, without a thread) and apply it
 * (a pending one: the step again on every reading). from: the first point
 * this goniod measured beside it. 0 grown, 1 complete, STOP, -1 failed. */
static int ahead_apply(scan_run *r, ahead *a, long from)
{
    if (a->threaded)
        pthread_join(a->th, NULL);
    else {
        set_choosing(r->d, 1);
        ahead_main(a);
    }
    int rc;
    if (a->rc) {
        snprintf(r->err, sizeof r->err, "%s", a->err);
        rc = a->rc > 0 ? STOP : -1; /* ahead_main cleared the choosing flag */
    } else if (a->st.pending) {
        gd_log(GD_LOG_INFO, "scan %ld: %s", r->id, a->st.reason);
        pthread_mutex_lock(&r->d->mu);
        r->d->st.adaptive.choosing_s += a->seconds; /* computed beside the round: no wait */
        pthread_mutex_unlock(&r->d->mu);
        gd_adaptive_step_free(&a->st);
        rc = grow(r);
    } else {
        /* the round chosen ahead was measured meanwhile: the stages waited
         * only for what the choice took beyond it */
        double round_s = a->threaded ? gd_plan_seconds(r->d->cfg, &r->req, r->plan.pts, r->plan.n) -
                                           gd_plan_seconds(r->d->cfg, &r->req, r->plan.pts, (size_t)from)
                                     : 0;
        rc = apply_step(r, &a->st, a->obs, a->n, a->seconds, fmax(0, a->seconds - round_s), a->threaded);
    }
    free(a->obs);
    a->obs = NULL;
    return rc;
}

/* The plan's points first to end - 1; returns GO when all are stored, or
 * why not. */
static int measure_plan(scan_run *r, long first, long end)
{
    for (long seq = first; seq < end;) {
        int what = gate(r);
        if (what != GO)
            return what;
        double t0 = drv_now();
        int rc = measure(r, seq);
        if (rc < 0)
            return -1;
        if (rc > 0)
            continue;
        progress(r, seq, drv_now() - t0);
        incidence_done(r, seq);
        seq++;
    }
    return GO;
}

/* The points from first on, an adaptive scan's rounds as they are
 * chosen (each next one while the last is measured, where it may be);
 * GO when the scan has all it needs, or why not. The step ahead depends
 * on the plan and the points before its last round only, so a resume
 * chooses it as the uninterrupted scan did. */
static int measure_all(scan_run *r, long first)
{
    gd_scan_set_state(r->d, r->s, r->id, GD_SCAN_MEASURING, NULL);
    for (;;) {
        long from = r->req.adaptive.on ? (long)ahead_from(&r->plan) : (long)r->plan.n;
        int what = first < from ? measure_plan(r, first, from) : GO;
        if (what != GO)
            return what;
        first = first > from ? first : from;
        ahead a = {0};
        /* a fit with nodes on these very points makes the step ahead
         * pending (adaptive.c): it is not started */
        int pending = r->fit_on == (size_t)from && r->fit_nodes > 0;
        if (from < (long)r->plan.n && !pending && ahead_start(r, &a, (size_t)from))
            return -1;
        long beside = first;
        what = measure_plan(r, first, (long)r->plan.n);
        if (what != GO || !r->req.adaptive.on) {
            ahead_discard(&a);
            return what;
        }
        first = (long)r->plan.n;
        int grown = a.started ? ahead_apply(r, &a, beside) : grow(r);
        if (grown)
            return grown == 1 ? GO : grown;
    }
}

/* Dark and reference once the door is closed (again if it opened during
 * them), then the points. GO, ABORT, STOP or -1. */
static int reference_then_points(scan_run *r, long first)
{
    for (;;) {
        int what = gate(r);
        if (what != GO)
            return what;
        int rc = dark_and_reference(r);
        if (rc < 0)
            return -1;
        if (rc == 0)
            return measure_all(r, first);
    }
}

/* The plan of a scan from schema 1, which did not store it: rebuilt from
 * its request and today's config, and refused when that gives another
 * number of points than it planned (the config changed since). */
static int rebuilt_plan(scan_run *r, long total)
{
    gd_lab *lab = &r->d->lab;
    if (gd_plan_build(&r->req, lab->arm.p.min_deg, lab->arm.p.max_deg, r->d->cfg->blind_zone_deg, &r->plan, r->err,
                      sizeof r->err))
        return -1;
    if ((long)r->plan.n != total) {
        snprintf(r->err, sizeof r->err,
                 "the scan's plan was not stored (an older goniod) and today's config makes %zu points of it, not "
                 "the %ld it planned (blind zone or arm limits changed): not resumed",
                 r->plan.n, total);
        return -1;
    }
    return 0;
}

/* Load the scan and the plan stored with it: a resume measures exactly
 * the points planned at the start, whatever the config says now. */
static int load(scan_run *r, long *first)
{
    gd_scan_row row;
    int rc = gd_store_scan(r->s, r->id, &row, r->err, sizeof r->err);
    if (rc)
        return fail_kind(r, GD_ERR_STORE);
    rc = gd_request_parse(row.request, r->d->cfg, &r->req, r->err, sizeof r->err);
    if (rc == 0) {
        rc = gd_store_plan(r->s, r->id, &r->plan, r->err, sizeof r->err);
        if (rc > 0)
            rc = rebuilt_plan(r, row.total);
    }
    *first = row.last_seq + 1;
    gd_scan_row_free(&row);
    pthread_mutex_lock(&r->d->mu);
    r->d->st.total = (long)r->plan.n;
    r->d->st.done = *first;
    r->d->st.adaptive = (gd_adaptive_status){0};
    r->d->st.adaptive.worst_rel_std = NAN;
    if (rc == 0 && r->req.adaptive.on) {
        gd_adaptive_status *a = &r->d->st.adaptive;
        a->scan_id = r->id;
        a->target_rel_std = r->req.adaptive.target_rel_std;
        a->max_points = r->req.adaptive.max_points;
        a->max_minutes = r->req.adaptive.max_minutes;
        a->rounds = gd_plan_rounds(&r->plan);
        a->minutes = gd_plan_seconds(r->d->cfg, &r->req, r->plan.pts, r->plan.n) / 60;
        if (a->rounds)
            snprintf(a->reason, sizeof a->reason, "resumed in round %d", a->rounds);
        else
            snprintf(a->reason, sizeof a->reason, "coarse pass");
    }
    pthread_mutex_unlock(&r->d->mu);
    return rc ? fail_kind(r, GD_ERR_STORE) : 0;
}

void *gd_scan_worker(void *arg)
{
    gd_daemon *d = arg;
    scan_run r = {.d = d, .err_kind = -1};
    pthread_mutex_lock(&d->mu);
    r.id = d->scan_id;
    pthread_mutex_unlock(&d->mu);
    long first = 0;
    int outcome = -1;
    pthread_mutex_lock(&d->lab_mu); /* the instrument is ours until the scan ends */
    if (gd_store_open(&r.s, d->cfg->database, r.err, sizeof r.err) == 0 && load(&r, &first) == 0 &&
        gd_store_segments(r.s, r.id, &r.segment, r.err, sizeof r.err) == 0) {
        r.segment++;
        gd_lab_segment(&d->lab, r.id, r.segment);
        if (first > 0)
            gd_log(GD_LOG_INFO, "scan %ld: resuming at point %ld of %zu", r.id, first + 1, r.plan.n);
        if (prepare(&r) == 0)
            outcome = reference_then_points(&r, first);
    } else if (r.err_kind < 0)
        r.err_kind = GD_ERR_STORE;
    gd_lab_safe(&d->lab);
    pthread_mutex_unlock(&d->lab_mu);
    if (outcome == GO) {
        gd_log(GD_LOG_INFO, "scan %ld: %zu points measured", r.id, r.plan.n);
        gd_scan_set_state(d, r.s, r.id, GD_SCAN_FITTING, NULL);
        pthread_mutex_lock(&d->mu);
        gd_fit_enqueue(d, r.id, NULL, NULL); /* full: it stays fitting, fitted at the next start */
        pthread_mutex_unlock(&d->mu);
    } else if (outcome == ABORT)
        gd_scan_set_state(d, r.s, r.id, GD_SCAN_ABORTED, "aborted on request");
    else if (outcome == STOP)
        gd_scan_set_state(d, r.s, r.id, GD_SCAN_INTERRUPTED, "goniod stopped; resume to continue");
    else {
        gd_log(GD_LOG_ERROR, "scan %ld failed: %s", r.id, r.err);
        pthread_mutex_lock(&d->mu);
        if (r.err_kind >= 0)
            d->st.driver_errors[r.err_kind]++;
        snprintf(d->st.last_error, sizeof d->st.last_error, "scan %ld: %.400s", r.id, r.err);
        pthread_mutex_unlock(&d->mu);
        gd_scan_set_state(d, r.s, r.id, GD_SCAN_FAILED, r.err);
    }
    gd_plan_free(&r.plan);
    gd_store_close(r.s);
    pthread_mutex_lock(&d->mu);
    gd_estimate_stop(d, r.id, outcome == GO); /* however it ended: no refit of it is wanted now */
    d->scan_alive = 0;
    d->req_pause = d->req_resume = d->req_abort = 0;
    pthread_cond_broadcast(&d->cv);
    pthread_mutex_unlock(&d->mu);
    return NULL;
}
