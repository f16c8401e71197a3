/* fitjob.c - the automatic fit: when a scan's points are all in, its
 * usable points (not over range) are fitted with the model the config
 * names, in this worker thread so status and acquisition stay live; the
 * result, the measured-vs-simulated curves and the SSDD and Zemax files go
 * into the store with the scan, which then reads "done". A fit that fails
 * is stored as failed with its reason; the scan is done all the same. A
 * fit that cannot be stored (disk full) leaves the scan "fitting": it is
 * fitted again at the next start or on request, never silently lost. */
#include <ctype.h>
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "daemon_int.h"
#include "export.h"
#include "family.h"
#include "log.h"

#define DEG (M_PI / 180.0)

void gd_fit_options(const gd_config *c, const char *model, const char *hybrid, fit_opts *o)
{
    memset(o, 0, sizeof *o);
    model = model && model[0] ? model : c->fit_model;
    hybrid = hybrid && hybrid[0] ? hybrid : c->fit_hybrid;
    const sim_family *fam = sim_family_find(model); /* else auto: the config check let nothing else in */
    o->model = fam ? (int)fam->id : FIT_MODEL_AUTO;
    o->hybrid = !strcmp(hybrid, "auto") ? FIT_HYBRID_AUTO : !strcmp(hybrid, "off") ? 0 : atoi(hybrid);
    o->residual = FIT_RESID_LINEAR;
    o->scale = FIT_SCALE_NONE;
    o->check_engine = c->fit_engine_check; /* the stored fit says how far off the engine is on it */
}

void gd_fit_scene(const gd_config *c, const gd_request *r, sim_scene *s)
{
    sim_scene_default(s);
    s->n = r->sample.n;
    s->thickness = r->sample.thickness_mm;
    s->absorption = r->sample.absorption;
    s->rough = r->sample.rough;
    s->shadowing = 1;
    s->detector = atan(c->detector_radius_mm / c->detector_distance_mm);
    s->divergence = c->divergence_deg * DEG;
}

/* A file name part from the sample's name: letters, digits, - and _. */
static void slug(const char *name, char *out, size_t cap)
{
    size_t k = 0;
    for (const char *p = name; *p && k + 1 < cap; p++)
        out[k++] = isalnum((unsigned char)*p) || *p == '-' || *p == '_' ? *p : '_';
    out[k] = '\0';
}

/* One BSDF file to write: SSDD (type < 0) or Zemax for a side. */
typedef struct {
    int from, type;
    fit_buf out;
} export_job;

typedef struct {
    const fit_face *face;
    const char *spec, *date;
    export_job *jobs;
    int n;
    atomic_int next;
} export_pool;

/* Take jobs until none is left (the face is only read). */
static void *export_worker(void *arg)
{
    export_pool *p = arg;
    for (int i; (i = atomic_fetch_add(&p->next, 1)) < p->n;) {
        export_job *j = &p->jobs[i];
        if (j->type < 0)
            fit_export_ssdd(p->face, (fit_from)j->from, p->spec, p->date, &j->out);
        else
            fit_export_zemax(p->face, (fit_from)j->from, (fit_scatter)j->type, p->date, &j->out);
    }
    return NULL;
}

/* SSDD per side and Zemax per side and type: 6 files into x, written on
 * the CPUs the process may use (a Zemax file's TIS lines are most of an
 * export: 1.5 s for the six on one CPU, the demo's gauss 10 deg), the
 * costliest first. On failure nothing is left in x. */
static int exports(long id, const gd_request *r, const sim_scene *s, const fit_result *res, gd_export *x,
                   char *err, size_t errlen)
{
    fit_face face;
    if (fit_face_of(&face, res, s->n, err, errlen))
        return -1;
    char date[16], spec[512], name[64];
    time_t now = time(NULL);
    struct tm tmv;
    strftime(date, sizeof date, "%Y-%m-%d", gmtime_r(&now, &tmv));
    sim_ndf_format(&res->ndf, spec, sizeof spec);
    slug(r->sample.name, name, sizeof name);
    /* by cost, largest first (measured on gauss 10 deg: 537, 183, 322, 207, 153, 65 ms) */
    export_job jobs[6] = {{1, FIT_BRDF, {0}}, {0, FIT_BRDF, {0}}, {0, FIT_BTDF, {0}},
                          {1, -1, {0}},       {1, FIT_BTDF, {0}}, {0, -1, {0}}};
    export_pool pool = {&face, spec, date, jobs, 6, 0};
    pthread_t th[5];
    int nt = fit_machine_threads() - 1, started = 0;
    for (; started < (nt < 5 ? nt : 5); started++)
        if (pthread_create(&th[started], NULL, export_worker, &pool))
            break; /* fewer threads: this one does the rest */
    export_worker(&pool);
    for (int i = 0; i < started; i++)
        pthread_join(th[i], NULL);
    fit_face_free(&face);
    static const char *const dir[] = {"air-glass", "glass-air"}, *type[] = {"brdf", "btdf"};
    int oom = 0;
    for (int i = 0; i < 6; i++)
        oom |= jobs[i].out.oom;
    if (oom) {
        for (int i = 0; i < 6; i++)
            free(jobs[i].out.data);
        snprintf(err, errlen, "out of memory writing the BSDF files");
        return -1;
    }
    for (int i = 0; i < 6; i++) { /* x per side: the SSDD, then Zemax BRDF and BTDF */
        const export_job *j = &jobs[i];
        gd_export *e = &x[3 * j->from + j->type + 1];
        *e = (gd_export){.content = j->out.data, .len = j->out.len};
        snprintf(e->format, sizeof e->format, "%s", j->type < 0 ? "ssdd" : "zemax");
        snprintf(e->dir, sizeof e->dir, "%s", dir[j->from]);
        snprintf(e->type, sizeof e->type, "%s", j->type < 0 ? "both" : type[j->type]);
        if (j->type < 0)
            snprintf(e->filename, sizeof e->filename, "scan%ld-%s-%s.ssdd", id, name, dir[j->from]);
        else
            snprintf(e->filename, sizeof e->filename, "scan%ld-%s-%s-%s.bsdf", id, name, dir[j->from], type[j->type]);
    }
    return 0;
}

/* While the fit runs the status counts its evaluations and iterations and
 * shows the rms at the latest iteration (a trial step's rms is no state
 * of the fit). */
static void on_evaluation(void *ctx, double rms)
{
    (void)rms;
    gd_daemon *d = ctx;
    pthread_mutex_lock(&d->mu);
    d->st.fit_evaluations++;
    pthread_mutex_unlock(&d->mu);
}

static void on_iteration(void *ctx, int iterations, double rms)
{
    gd_daemon *d = ctx;
    pthread_mutex_lock(&d->mu);
    d->st.fit_iterations = iterations;
    d->st.fit_rms = rms;
    pthread_mutex_unlock(&d->mu);
}

/* A stored final state (done, failed) comes with the scan's done under
 * the same lock: the status never shows a finished fit of a scan still
 * fitting. stored 0: the fit could not be stored, the scan stays. */
static void set_fit_status(gd_daemon *d, long id, gd_fit_state state, const fit_result *res, double seconds,
                           int stored)
{
    pthread_mutex_lock(&d->mu);
    if (stored && (state == GD_FIT_DONE || state == GD_FIT_FAILED) && d->st.scan_id == id) {
        d->st.scan_state = GD_SCAN_DONE;
        d->st.reason[0] = '\0';
        pthread_cond_broadcast(&d->cv);
    }
    d->st.fit_scan_id = id;
    d->st.fit_state = state;
    if (res) {
        d->st.fit_rms = res->rms;
        d->st.fit_iterations = res->iterations;
        d->st.fit_evaluations = res->evaluations;
    } else if (state == GD_FIT_RUNNING) {
        d->st.fit_rms = 0;
        d->st.fit_iterations = 0;
        d->st.fit_evaluations = 0;
    }
    d->st.fit_seconds = seconds;
    pthread_mutex_unlock(&d->mu);
}

/* msg + "; " + note in msg (cap bytes), the note kept whole: a long
 * message is cut to make room. Nothing when note is empty. */
static void with_note(char *msg, size_t cap, const char *note)
{
    size_t nl = strlen(note), ml = strlen(msg);
    if (!nl || nl + 3 >= cap)
        return;
    if (ml + nl + 3 > cap)
        ml = cap - nl - 3;
    snprintf(msg + ml, cap - ml, "%s%s", ml ? "; " : "", note);
}

/* Fit scan id; returns 0 when a result (of any status) was stored, and
 * with it the scan's "done"; 1 when goniod's stop cancelled it (nothing
 * stored: the scan stays "fitting" and is fitted again at the next start);
 * -1 on an error. */
static int fit_one(gd_daemon *d, gd_store *s, const gd_fit_job *job, char *err, size_t errlen)
{
    long id = job->id;
    gd_scan_row row;
    gd_request r;
    fit_obs *obs = NULL;
    size_t n = 0;
    int rc = gd_store_scan(s, id, &row, err, errlen);
    if (rc) {
        if (rc > 0)
            snprintf(err, errlen, "no scan %ld", id);
        return -1;
    }
    rc = gd_request_parse(row.request, d->cfg, &r, err, errlen);
    gd_scan_row_free(&row);
    if (rc || gd_store_observations(s, id, -1, &obs, &n, err, errlen))
        return -1;
    /* a stored scan cannot be refused: readings fit_reading calls errors
     * are left out, and the fit's message, the log and the scan's events
     * say how many */
    char dropped[GD_ERRLEN] = "";
    size_t n_bad = fit_obs_apply_reading_rule(obs, &n);
    if (n_bad) {
        snprintf(dropped, sizeof dropped, "%zu point%s left out: below zero by more than %g std of the noise", n_bad,
                 n_bad == 1 ? "" : "s", FIT_NOISE_STD);
        gd_log(GD_LOG_WARNING, "scan %ld: %s", id, dropped);
        gd_store_event(s, id, "warning", dropped);
    }
    set_fit_status(d, id, GD_FIT_RUNNING, NULL, 0, 0);
    double t0 = drv_now();
    sim_scene scene;
    gd_fit_scene(d->cfg, &r, &scene);
    fit_opts o;
    gd_fit_options(d->cfg, job->model, job->hybrid, &o);
    o.progress = on_evaluation;
    o.iteration = on_iteration;
    o.progress_ctx = d;
    o.cancel = &d->fit_cancel;
    /* the running estimate of these points' first incidences, if it is this
     * scan's: its family's base starts there (the selection still tries
     * every family the config asks for) */
    sim_ndf_spec warm = {0};
    fit_check_plan *check = NULL; /* and the engine check's plan built from it, taken over */
    pthread_mutex_lock(&d->mu);
    if (d->est_last.scan == id && d->est_last.have) {
        warm = d->est_last.ndf;
        o.warm = &warm;
    }
    while (gd_estimate_check_pending(d, id)) /* the same work as the check's own plan */
        pthread_cond_wait(&d->cv, &d->mu);
    if (d->est_last.check_scan == id && !d->est_last.building) { /* the worker still reads it while it builds */
        check = d->est_last.check;
        d->est_last.check = NULL;
        d->est_last.check_scan = 0;
    }
    pthread_mutex_unlock(&d->mu);
    o.check_plan = check;
    fit_result res;
    char why[GD_ERRLEN];
    gd_export x[6];
    int n_x = 0;
    long fit_id = 0;
    int ran = fit_run(&scene, obs, n, &o, &res, why, sizeof why);
    if (check && ran == 0)
        gd_log(GD_LOG_DEBUG, "scan %ld: the engine check's plan built ahead %s", id,
               res.check_ahead ? "served" : "did not suit the fit");
    if (ran == 0 && res.engine_stepped)
        gd_log(GD_LOG_INFO, "scan %ld: engine %s", id, res.engine_reason);
    fit_check_plan_free(check);
    if (ran && atomic_load(&d->fit_cancel)) {
        set_fit_status(d, id, GD_FIT_CANCELLED, NULL, drv_now() - t0, 0);
        gd_log(GD_LOG_INFO, "scan %ld: fit cancelled as goniod stops; it runs again at the next start", id);
        free(obs);
        return 1;
    }
    if (ran) { /* unusable input: a failed fit */
        double secs = drv_now() - t0;
        with_note(why, sizeof why, dropped);
        rc = gd_store_fit(s, id, NULL, NULL, 0, NULL, 0, FIT_FAILED, why, secs, &fit_id, err, errlen);
        if (rc == 0)
            set_fit_status(d, id, GD_FIT_FAILED, NULL, secs, 1);
        gd_log(GD_LOG_WARNING, "scan %ld: fit failed: %s", id, why);
        free(obs);
        return rc;
    }
    with_note(res.message, sizeof res.message, dropped);
    double t_x = drv_now();
    if (res.status != FIT_FAILED) {
        if (exports(id, &r, &scene, &res, x, why, sizeof why) == 0)
            n_x = 6;
        else /* the fit is stored all the same, without its files */
            gd_log(GD_LOG_WARNING, "scan %ld: no BSDF files: %s", id, why);
    }
    double secs = drv_now() - t0, x_secs = drv_now() - t_x;
    rc = gd_store_fit(s, id, &res, obs, n, x, n_x, res.status, res.message, secs, &fit_id, err, errlen);
    for (int i = 0; i < n_x; i++)
        free(x[i].content);
    if (rc == 0)
        set_fit_status(d, id, res.status == FIT_FAILED ? GD_FIT_FAILED : GD_FIT_DONE, &res, secs, 1);
    gd_log(GD_LOG_INFO, "scan %ld: fit %s (%s), rms %.3g, %d evaluations, %.2f s (fit %.2f, engine check %.2f, "
           "exports %.2f)", id, fit_status_name(res.status), res.model, res.rms, res.evaluations, secs,
           res.time_ms / 1e3, res.check_ms / 1e3, x_secs);
    fit_result_free(&res);
    free(obs);
    return rc;
}

void *gd_fit_worker(void *arg)
{
    gd_daemon *d = arg;
    gd_store *s = NULL;
    char err[GD_ERRLEN];
    if (gd_store_open(&s, d->cfg->database, err, sizeof err))
        gd_log(GD_LOG_ERROR, "fit: %s", err);
    for (;;) {
        pthread_mutex_lock(&d->mu);
        if (d->n_fit_queue == 0 || d->req_stop || !s) {
            d->fit_alive = 0;
            d->fit_running = 0;
            pthread_cond_broadcast(&d->cv);
            pthread_mutex_unlock(&d->mu);
            break;
        }
        gd_fit_job job = d->fit_queue[0];
        memmove(d->fit_queue, d->fit_queue + 1, (size_t)--d->n_fit_queue * sizeof *d->fit_queue);
        d->fit_running = job.id;
        pthread_mutex_unlock(&d->mu);
        int model_off = !job.model[0] && !strcmp(d->cfg->fit_model, "off");
        if (model_off)
            gd_scan_set_state(d, s, job.id, GD_SCAN_DONE, NULL);
        else if (fit_one(d, s, &job, err, sizeof err) < 0) { /* 1, cancelled: the scan stays "fitting" */
            gd_log(GD_LOG_ERROR,
                   "scan %ld: the fit could not be stored: %s; the scan stays fitting and is fitted again at the "
                   "next start (or POST /api/v1/scans/%ld/fit)",
                   job.id, err, job.id);
            set_fit_status(d, job.id, GD_FIT_FAILED, NULL, 0, 0);
            pthread_mutex_lock(&d->mu);
            d->st.driver_errors[GD_ERR_STORE]++;
            snprintf(d->st.last_error, sizeof d->st.last_error, "fit of scan %ld not stored (it stays fitting): %.380s",
                     job.id, err);
            pthread_mutex_unlock(&d->mu);
        }
    }
    gd_store_close(s);
    return NULL;
}

int gd_fit_enqueue(gd_daemon *d, long id, const char *model, const char *hybrid)
{
    if (d->n_fit_queue >= GD_FIT_QUEUE) {
        gd_log(GD_LOG_ERROR, "scan %ld: %d fits wait already; it stays fitting until the next start", id,
               GD_FIT_QUEUE);
        return -1;
    }
    gd_estimate_stop(d, id, 1); /* the fit of all its points takes the CPUs */
    gd_fit_job *job = &d->fit_queue[d->n_fit_queue++];
    job->id = id;
    snprintf(job->model, sizeof job->model, "%s", model ? model : "");
    snprintf(job->hybrid, sizeof job->hybrid, "%s", hybrid ? hybrid : "");
    d->st.fit_scan_id = id;
    d->st.fit_state = GD_FIT_QUEUED;
    if (d->fit_alive)
        return 0;
    if (d->fit_joinable)
        pthread_join(d->fit_thread, NULL);
    d->fit_joinable = 0;
    if (pthread_create(&d->fit_thread, NULL, gd_fit_worker, d) == 0) {
        d->fit_alive = 1;
        d->fit_joinable = 1;
    } else
        gd_log(GD_LOG_ERROR, "scan %ld: cannot start the fit thread", id);
    return 0;
}
