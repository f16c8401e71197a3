/* daemon.c - goniod's core API (see daemon.h): requests are checked here,
 * under the lock, and become flags the scan worker obeys between points;
 * the instrument is only ever touched by the scan worker. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "daemon_int.h"
#include "family.h"
#include "lock.h"
#include "log.h"

void gd_scan_set_state(gd_daemon *d, gd_store *s, long id, gd_scan_state state, const char *reason)
{
    char err[GD_ERRLEN];
    if (s && gd_store_set_state(s, id, state, reason, err, sizeof err)) {
        gd_log(GD_LOG_ERROR, "scan %ld: state %s not stored: %s", id, gd_scan_state_name(state), err);
        pthread_mutex_lock(&d->mu);
        d->st.driver_errors[GD_ERR_STORE]++;
        pthread_mutex_unlock(&d->mu);
    }
    pthread_mutex_lock(&d->mu);
    if (d->st.scan_id == id) {
        d->st.scan_state = state;
        snprintf(d->st.reason, sizeof d->st.reason, "%s", reason ? reason : "");
    }
    pthread_cond_broadcast(&d->cv);
    pthread_mutex_unlock(&d->mu);
}

/* The drivers' notes: a retry is a warning and counted by kind, a notice
 * is logged. Called from whichever thread uses the part. */
static void on_note(void *ctx, int part, drv_note_kind kind, const char *msg)
{
    gd_daemon *d = ctx;
    static const int kinds[GD_PARTS] = {GD_ERR_STAGE, GD_ERR_STAGE, GD_ERR_DETECTOR, GD_ERR_IO};
    if (kind == DRV_NOTE_RETRY) {
        gd_log(GD_LOG_WARNING, "%s", msg);
        pthread_mutex_lock(&d->mu);
        d->st.driver_retries[kinds[part]]++;
        pthread_mutex_unlock(&d->mu);
    } else
        gd_log(GD_LOG_INFO, "%s", msg);
}

/* The stage angles as last read, into the status. */
void gd_status_angles(gd_daemon *d)
{
    pthread_mutex_lock(&d->mu);
    d->st.incidence_deg = d->lab.sample.last_deg;
    d->st.arm_deg = d->lab.arm.last_deg;
    d->st.angles_known = d->lab.sample.have_last && d->lab.arm.have_last;
    pthread_mutex_unlock(&d->mu);
}

/* Both stage angles, read (lab_mu held). A stage that cannot be read is
 * logged when it starts and stops failing, not at every poll. */
static void read_angles(gd_daemon *d, int *failing)
{
    char err[GD_ERRLEN];
    double deg;
    int bad = drv_stage_position(&d->lab.sample, &deg, err, sizeof err) ||
              drv_stage_position(&d->lab.arm, &deg, err, sizeof err);
    if (bad && !*failing)
        gd_log(GD_LOG_WARNING, "between scans: %s", err);
    else if (!bad && *failing)
        gd_log(GD_LOG_INFO, "between scans: the stages read again");
    *failing = bad;
    gd_status_angles(d);
}

/* Between scans: the interlock and the stage angles in the status stay
 * current (angles every second, every 30 s while a stage fails, so an
 * unplugged controller does not fill the log). */
static void *monitor(void *arg)
{
    gd_daemon *d = arg;
    double next_angles = 0;
    int failing = 0;
    for (;;) {
        pthread_mutex_lock(&d->mu);
        int closing = d->closing;
        pthread_mutex_unlock(&d->mu);
        if (closing)
            return NULL;
        if (pthread_mutex_trylock(&d->lab_mu) == 0) {
            char err[DRV_ERRLEN];
            int closed;
            drv_io_interlock(&d->lab.io, &closed, err, sizeof err); /* an error reads as open */
            if (drv_now() >= next_angles) {
                read_angles(d, &failing);
                next_angles = drv_now() + (failing ? 30 : 1);
            }
            pthread_mutex_unlock(&d->lab_mu);
            pthread_mutex_lock(&d->mu);
            d->st.interlock_closed = closed;
            pthread_mutex_unlock(&d->mu);
        }
        drv_sleep(0.25);
    }
}

/* The newest scan and its state into the status, so that what a restart
 * left (interrupted, fitting) is visible before anything runs. */
static int status_from_store(gd_daemon *d, char *err, size_t errlen)
{
    long id;
    gd_scan_row row;
    if (gd_store_latest_scan(d->store, &id, err, errlen))
        return -1;
    if (!id)
        return 0;
    int rc = gd_store_scan(d->store, id, &row, err, errlen);
    if (rc)
        return rc < 0 ? -1 : 0;
    d->st.scan_id = id;
    d->st.scan_state = row.state;
    snprintf(d->st.reason, sizeof d->st.reason, "%.250s", row.reason);
    d->st.done = row.done;
    d->st.total = row.total;
    gd_scan_row_free(&row);
    return 0;
}

int gd_daemon_open(gd_daemon **out, const gd_config *c, char *err, size_t errlen)
{
    gd_daemon *d = calloc(1, sizeof *d);
    if (!d) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    /* before recovery or any write: a second goniod must not touch the
     * first's scans */
    if (gd_lock_take(c->database, &d->lock_fd, err, errlen)) {
        free(d);
        return -1;
    }
    atomic_init(&d->fit_cancel, 0);
    atomic_init(&d->est_cancel, 0);
    d->cfg = c;
    pthread_mutex_init(&d->mu, NULL);
    pthread_mutex_init(&d->lab_mu, NULL);
    pthread_cond_init(&d->cv, NULL);
    d->st.fit_state = GD_FIT_NONE;
    d->st.scan_state = GD_SCAN_IDLE;
    d->st.eta_s = -1;
    d->st.started_at = drv_now();
    long *ids = NULL, *refit = NULL;
    size_t n = 0, n_refit = 0;
    if (gd_store_open(&d->store, c->database, err, errlen) ||
        gd_store_recover(d->store, &ids, &n, &refit, &n_refit, err, errlen))
        goto fail;
    for (size_t i = 0; i < n; i++) {
        gd_log(GD_LOG_WARNING, "scan %ld was running when goniod stopped: marked interrupted (resume continues it)",
               ids[i]);
        gd_store_event(d->store, ids[i], "warning", "marked interrupted at start-up");
    }
    free(ids);
    ids = NULL;
    if (status_from_store(d, err, errlen))
        goto fail;
    if (gd_lab_open(&d->lab, c, on_note, d, err, errlen))
        goto fail;
    for (int i = 0; i < GD_PARTS; i++)
        d->st.part_mock[i] = d->lab.mock[i];
    /* before any fit is queued: a fit thread would outlive the d freed below */
    if (pthread_create(&d->monitor, NULL, monitor, d)) {
        snprintf(err, errlen, "cannot start the interlock monitor");
        gd_lab_close(&d->lab);
        goto fail;
    }
    pthread_mutex_lock(&d->mu);
    for (size_t i = 0; i < n_refit; i++) {
        gd_log(GD_LOG_INFO, "scan %ld: its fit never finished or was not stored; fitting again", refit[i]);
        gd_fit_enqueue(d, refit[i], NULL, NULL);
    }
    pthread_mutex_unlock(&d->mu);
    free(refit);
    return *out = d, 0;
fail:
    free(ids);
    free(refit);
    gd_store_close(d->store);
    gd_lock_release(d->lock_fd);
    pthread_mutex_destroy(&d->lab_mu);
    pthread_mutex_destroy(&d->mu);
    pthread_cond_destroy(&d->cv);
    free(d);
    return -1;
}

static void join_scan(gd_daemon *d)
{
    if (d->scan_joinable && !d->scan_alive) {
        pthread_join(d->scan_thread, NULL);
        d->scan_joinable = 0;
    }
}

/* Start the worker on scan id (mu held). */
static int launch(gd_daemon *d, long id, long total, char *err, size_t errlen)
{
    join_scan(d);
    d->scan_id = id;
    d->req_pause = d->req_resume = d->req_abort = d->req_stop = 0;
    d->st.scan_id = id;
    d->st.total = total;
    d->st.done = 0;
    d->st.eta_s = -1;
    d->st.reason[0] = '\0';
    d->st.scan_state = GD_SCAN_IDLE;
    if (pthread_create(&d->scan_thread, NULL, gd_scan_worker, d)) {
        snprintf(err, errlen, "cannot start the scan thread");
        return GD_EIO;
    }
    d->scan_alive = d->scan_joinable = 1;
    return GD_OK;
}

int gd_scan_start(gd_daemon *d, const char *json, long *id, char *err, size_t errlen)
{
    gd_request r;
    gd_plan p;
    if (gd_request_parse(json, d->cfg, &r, err, errlen))
        return GD_EINVAL;
    pthread_mutex_lock(&d->mu);
    int rc = GD_OK;
    if (d->scan_alive) {
        snprintf(err, errlen, "scan %ld is %s: one scan at a time", d->scan_id,
                 gd_scan_state_name(d->st.scan_state));
        rc = GD_EBUSY;
    } else {
        int built = gd_plan_build(&r, d->lab.arm.p.min_deg, d->lab.arm.p.max_deg, d->cfg->blind_zone_deg, &p, err,
                                  errlen);
        rc = built == 0 ? GD_OK : built == -2 ? GD_EIO : GD_EINVAL; /* -2: out of memory, not the request's fault */
    }
    if (rc) {
        pthread_mutex_unlock(&d->mu);
        return rc;
    }
    char *canon = gd_request_json(&r);
    if (!canon)
        snprintf(err, errlen, "out of memory");
    if (!canon || gd_store_new_scan(d->store, &r, canon, &p, id, err, errlen))
        rc = GD_EIO;
    free(canon);
    if (rc == GD_OK) {
        gd_log(GD_LOG_INFO,
               "scan %ld: sample '%s', %zu points (%zu in the blind zone, %zu out of reach), arm travel %.0f deg "
               "(plain order %.0f)",
               *id, r.sample.name, p.n, p.skipped_blind, p.skipped_reach, p.travel_deg, p.naive_travel_deg);
        rc = launch(d, *id, (long)p.n, err, errlen);
    }
    gd_plan_free(&p);
    pthread_mutex_unlock(&d->mu);
    return rc;
}

/* The stored state of scan id (mu held): GD_OK, GD_ENOENT, GD_EIO (the
 * store failed, or holds a state none of ours). */
static int stored_state(gd_daemon *d, long id, gd_scan_state *state, char *err, size_t errlen)
{
    gd_scan_row row;
    int rc = gd_store_scan(d->store, id, &row, err, errlen);
    if (rc > 0) {
        snprintf(err, errlen, "no scan %ld", id);
        return GD_ENOENT;
    }
    if (rc < 0)
        return GD_EIO;
    *state = row.state;
    gd_scan_row_free(&row);
    return GD_OK;
}

static int running(gd_daemon *d, long id)
{
    return d->scan_alive && d->scan_id == id;
}

int gd_scan_pause(gd_daemon *d, long id, char *err, size_t errlen)
{
    gd_scan_state state;
    pthread_mutex_lock(&d->mu);
    int rc = stored_state(d, id, &state, err, errlen);
    if (rc == GD_OK && !running(d, id)) {
        snprintf(err, errlen, "scan %ld is %s, not running", id, gd_scan_state_name(state));
        rc = GD_ESTATE;
    } else if (rc == GD_OK) {
        d->req_pause = 1;
        pthread_cond_broadcast(&d->cv);
    }
    pthread_mutex_unlock(&d->mu);
    return rc;
}

int gd_scan_resume(gd_daemon *d, long id, char *err, size_t errlen)
{
    gd_scan_state state;
    pthread_mutex_lock(&d->mu);
    int rc = stored_state(d, id, &state, err, errlen);
    if (rc == GD_OK && running(d, id)) {
        if (d->st.scan_state != GD_SCAN_PAUSED) {
            snprintf(err, errlen, "scan %ld is %s, not paused", id, gd_scan_state_name(d->st.scan_state));
            rc = GD_ESTATE;
        } else if (!d->st.interlock_closed) {
            snprintf(err, errlen, "the interlock is open: close the door, then resume");
            rc = GD_ESTATE;
        } else {
            d->req_resume = 1;
            d->req_pause = 0;
            pthread_cond_broadcast(&d->cv);
        }
    } else if (rc == GD_OK && gd_scan_state_resumable(state)) {
        if (d->scan_alive) {
            snprintf(err, errlen, "scan %ld is %s: one scan at a time", d->scan_id,
                     gd_scan_state_name(d->st.scan_state));
            rc = GD_EBUSY;
        } else {
            gd_scan_row row;
            if (gd_store_scan(d->store, id, &row, err, errlen))
                rc = GD_EIO;
            else {
                gd_log(GD_LOG_INFO, "scan %ld: resuming from point %ld of %ld", id, row.last_seq + 2, row.total);
                gd_store_event(d->store, id, "info", "resume requested");
                rc = launch(d, id, row.total, err, errlen);
                gd_scan_row_free(&row);
            }
        }
    } else if (rc == GD_OK) {
        snprintf(err, errlen, "scan %ld is %s: only a paused, interrupted or failed scan resumes", id,
                 gd_scan_state_name(state));
        rc = GD_ESTATE;
    }
    pthread_mutex_unlock(&d->mu);
    return rc;
}

int gd_scan_abort(gd_daemon *d, long id, char *err, size_t errlen)
{
    gd_scan_state state;
    pthread_mutex_lock(&d->mu);
    int rc = stored_state(d, id, &state, err, errlen);
    if (rc == GD_OK && running(d, id)) {
        d->req_abort = 1;
        pthread_cond_broadcast(&d->cv);
    } else if (rc == GD_OK && gd_scan_state_resumable(state)) {
        if (gd_store_set_state(d->store, id, GD_SCAN_ABORTED, "aborted on request", err, errlen))
            rc = GD_EIO;
        else if (d->st.scan_id == id) {
            d->st.scan_state = GD_SCAN_ABORTED;
            snprintf(d->st.reason, sizeof d->st.reason, "aborted on request");
        }
    } else if (rc == GD_OK) {
        snprintf(err, errlen, "scan %ld is %s: nothing to abort", id, gd_scan_state_name(state));
        rc = GD_ESTATE;
    }
    pthread_mutex_unlock(&d->mu);
    return rc;
}

/* A fit of id waits or runs (mu held). */
static int fit_pending(gd_daemon *d, long id)
{
    if (d->fit_running == id)
        return 1;
    for (int i = 0; i < d->n_fit_queue; i++)
        if (d->fit_queue[i].id == id)
            return 1;
    return 0;
}

int gd_scan_fit(gd_daemon *d, long id, const char *model, const char *hybrid, char *err, size_t errlen)
{
    if (model && *model && (!gd_config_fit_model_ok(model) || !strcmp(model, "off"))) {
        char families[128];
        snprintf(err, errlen, "model '%.32s' is not auto or a family (%s)", model,
                 sim_family_list(families, sizeof families, ", "));
        return GD_EINVAL;
    }
    if (hybrid && *hybrid && !gd_config_fit_hybrid_ok(hybrid)) {
        snprintf(err, errlen, "hybrid '%.32s' is not auto, off, 2, 4 or 8", hybrid);
        return GD_EINVAL;
    }
    gd_scan_state state;
    pthread_mutex_lock(&d->mu);
    int rc = stored_state(d, id, &state, err, errlen);
    if (rc == GD_OK && fit_pending(d, id)) {
        snprintf(err, errlen, "scan %ld is being fitted already", id);
        rc = GD_ESTATE;
    } else if (rc == GD_OK && state != GD_SCAN_DONE && state != GD_SCAN_FITTING) {
        snprintf(err, errlen, "scan %ld is %s: only a done scan (or one whose fit was never stored) is fitted", id,
                 gd_scan_state_name(state));
        rc = GD_ESTATE;
    } else if (rc == GD_OK) {
        if (gd_store_set_state(d->store, id, GD_SCAN_FITTING, NULL, err, errlen))
            rc = GD_EIO;
        else if (gd_fit_enqueue(d, id, model, hybrid)) {
            gd_store_set_state(d->store, id, state, NULL, err, errlen);
            snprintf(err, errlen, "%d fits are waiting already", GD_FIT_QUEUE);
            rc = GD_EBUSY;
        } else {
            if (d->st.scan_id == id)
                d->st.scan_state = GD_SCAN_FITTING;
            gd_store_event(d->store, id, "info", "fit requested");
            gd_log(GD_LOG_INFO, "scan %ld: fit requested (model %s, hybrid %s)", id,
                   model && *model ? model : d->cfg->fit_model, hybrid && *hybrid ? hybrid : d->cfg->fit_hybrid);
        }
    }
    pthread_mutex_unlock(&d->mu);
    return rc;
}

int gd_scan_get_state(gd_daemon *d, long id, gd_scan_state *state, char *err, size_t errlen)
{
    pthread_mutex_lock(&d->mu);
    int rc = stored_state(d, id, state, err, errlen);
    pthread_mutex_unlock(&d->mu);
    return rc;
}

void gd_status_get(gd_daemon *d, gd_status *out)
{
    pthread_mutex_lock(&d->mu);
    *out = d->st;
    out->scanning = d->scan_alive;
    out->fitting = d->fit_alive || d->n_fit_queue > 0;
    pthread_mutex_unlock(&d->mu);
}

int gd_daemon_wait_idle(gd_daemon *d, double timeout_s)
{
    double end = drv_now() + timeout_s;
    pthread_mutex_lock(&d->mu);
    while (d->scan_alive || d->fit_alive || d->n_fit_queue) {
        double left = end - drv_now();
        if (left <= 0) {
            pthread_mutex_unlock(&d->mu);
            return -1;
        }
        struct timespec ts;
        clock_gettime(CLOCK_REALTIME, &ts);
        double t = ts.tv_sec + ts.tv_nsec * 1e-9 + fmin(left, 0.2);
        ts.tv_sec = (time_t)t;
        ts.tv_nsec = (long)((t - floor(t)) * 1e9);
        pthread_cond_timedwait(&d->cv, &d->mu, &ts);
    }
    pthread_mutex_unlock(&d->mu);
    return 0;
}

const gd_config *gd_daemon_config(gd_daemon *d)
{
    return d->cfg;
}

int gd_daemon_close(gd_daemon *d, double grace_s)
{
    if (!d)
        return 0;
    pthread_mutex_lock(&d->mu);
    d->req_stop = 1;
    d->closing = 1;
    atomic_store(&d->fit_cancel, 1); /* the fit ends within one model evaluation */
    atomic_store(&d->est_cancel, 1); /* so does a refit of the running estimate */
    pthread_cond_broadcast(&d->cv);
    pthread_mutex_unlock(&d->mu);
    if (d->scan_joinable)
        pthread_join(d->scan_thread, NULL); /* bounded: a move's timeout at most */
    pthread_join(d->monitor, NULL);
    double end = drv_now() + grace_s;
    pthread_mutex_lock(&d->mu);
    while ((d->fit_alive || d->est_alive) && drv_now() < end) {
        pthread_mutex_unlock(&d->mu);
        drv_sleep(0.05);
        pthread_mutex_lock(&d->mu);
    }
    int fit_left = d->fit_alive || d->est_alive;
    pthread_mutex_unlock(&d->mu);
    gd_lab_close(&d->lab);
    if (fit_left) {
        /* an evaluation slower than the grace: the scan stays "fitting" in
         * the store and is fitted again at the next start. The thread still
         * uses d. */
        gd_log(GD_LOG_WARNING, "%s", d->fit_alive ? "a fit is still running: left to run again at the next start"
                                                  : "a refit of the running estimate is still running (nothing of it "
                                                    "is stored)");
        return 1;
    }
    if (d->fit_joinable)
        pthread_join(d->fit_thread, NULL);
    if (d->est_joinable)
        pthread_join(d->est_thread, NULL);
    fit_check_plan_free(d->est_last.check);
    free(d->est_last.sim);
    gd_store_close(d->store);
    gd_lock_release(d->lock_fd);
    pthread_mutex_destroy(&d->lab_mu);
    pthread_mutex_destroy(&d->mu);
    pthread_cond_destroy(&d->cv);
    free(d);
    return 0;
}
