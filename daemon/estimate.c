/* estimate.c - the running estimate: while a scan runs, each time an
 * incidence's curves are complete (the arm sweeps both sides of one
 * incidence at a time, daemon/plan.c) its points so far are fitted again
 * in this worker thread, and the status shows the result (family,
 * parameters with std, rms, on how many curves, how it moved). A newer
 * incidence supersedes a refit still running (cancelled, started again on
 * the newer points). Nothing of it is stored: the scan's own fit, once
 * every point is in (fitjob.c), is the result, so a crash during a refit
 * loses nothing.
 *
 * The first estimate of a scan is an auto fit (every family, no table
 * nodes: nodes are the final fit's decision on all the data); each next
 * one starts from the last at the same engine resolution and keeps its
 * family, unless the last one no longer described the data (rms above
 * 3 noise units), when every family is tried again. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "daemon_int.h"
#include "log.h"

#define DEG (M_PI / 180.0)
#define EST_REFIT_ALL_RMS 3.0 /* above: the family does not describe the data */

/* What one refit is asked to do, taken under mu. */
typedef struct {
    long scan;
    int k;
    double ti[16]; /* deg */
    unsigned gen;
    int prepare;   /* only the check's plan, from the last estimate */
} est_job;

/* The scan's observations on the job's incidences only: points of the
 * next incidence already stored are not part of its curves. */
static size_t keep_complete(const est_job *j, fit_obs *obs, size_t n)
{
    size_t m = 0;
    for (size_t i = 0; i < n; i++)
        for (int k = 0; k < j->k; k++)
            if (fabs(obs[i].p.theta_i - j->ti[k] * DEG) < 1e-9) {
                obs[m++] = obs[i];
                break;
            }
    return m;
}

/* Distinct (incidence, side) curves among the observations. */
static int count_curves(const fit_obs *obs, size_t n)
{
    int c = 0;
    for (size_t i = 0; i < n; i++) {
        int first = 1;
        for (size_t j = 0; j < i && first; j++)
            first = !(obs[j].p.side == obs[i].p.side && obs[j].p.theta_i == obs[i].p.theta_i);
        c += first;
    }
    return c;
}

/* The fit's options for an estimate: warm from the last one when it is
 * this scan's and still described the data. Returns 1 when warm. */
static int estimate_options(gd_daemon *d, long scan, fit_opts *o)
{
    memset(o, 0, sizeof *o);
    o->model = FIT_MODEL_AUTO;
    o->hybrid = 0;
    o->residual = FIT_RESID_LINEAR;
    o->scale = FIT_SCALE_NONE;
    o->cancel = &d->est_cancel;
    pthread_mutex_lock(&d->mu);
    int warm = d->est_last.scan == scan && d->est_last.have && d->est_last.rms <= EST_REFIT_ALL_RMS;
    if (warm) {
        o->model = (int)d->est_last.ndf.family;
        o->start_width = d->est_last.ndf.width;
        o->fast = d->est_last.engine;
    }
    pthread_mutex_unlock(&d->mu);
    return warm;
}

/* The result into the status, with its step of the history. */
static void publish(gd_daemon *d, long scan, const fit_result *res, size_t n, int curves, int warm)
{
    gd_estimate *e = &d->st.est;
    if (e->scan_id != scan) {
        memset(e, 0, sizeof *e);
        e->scan_id = scan;
    }
    snprintf(e->model, sizeof e->model, "%s", res->model);
    e->n_params = res->n_params < GD_EST_PARAMS ? res->n_params : GD_EST_PARAMS;
    for (int i = 0; i < e->n_params; i++) {
        snprintf(e->params[i].name, sizeof e->params[i].name, "%s", res->params[i].name);
        e->params[i].value = res->params[i].value;
        e->params[i].std = res->params[i].std;
    }
    e->rms = res->rms;
    e->warm = warm;
    e->curves = curves;
    e->points = (long)n;
    if (e->n_history == GD_EST_HISTORY)
        memmove(e->history, e->history + 1, sizeof e->history[0] * (GD_EST_HISTORY - 1));
    else
        e->n_history++;
    e->history[e->n_history - 1] = (gd_est_step){curves, e->params[0].value, e->params[0].std, res->rms};
}

/* The estimate's simulation at its points (mu held). Out of memory keeps
 * none: the page then shows no live curve, the estimate itself stands. */
static void keep_simulation(gd_daemon *d, const fit_result *res, const fit_obs *obs, size_t n)
{
    free(d->est_last.sim);
    d->est_last.n_sim = 0;
    /* only a simulation of these very points (an adaptive step fits its
     * readings after the reading rule, which may drop some) */
    d->est_last.sim = res->sim && n && res->n_obs == n ? malloc(n * sizeof *d->est_last.sim) : NULL;
    if (!d->est_last.sim)
        return;
    for (size_t i = 0; i < n; i++)
        d->est_last.sim[i] = (gd_estimate_point){obs[i].p.side == SIM_SIDE_R ? 'R' : 'T', obs[i].p.theta_i / DEG,
                                                 obs[i].p.theta_s / DEG, res->sim[i]};
    d->est_last.n_sim = n;
}

void gd_estimate_show(gd_daemon *d, long scan, const fit_result *res, const fit_obs *obs, size_t n, int warm)
{
    if (d->est_last.check_scan != scan && !d->est_last.building) { /* an earlier scan's plan serves none */
        fit_check_plan_free(d->est_last.check);
        d->est_last.check = NULL;
    }
    d->est_last.scan = scan; /* est_last under mu too: the scan's own fit starts from it */
    d->est_last.have = 1;
    d->est_last.rms = res->rms;
    d->est_last.engine = res->engine;
    d->est_last.ndf = res->ndf;
    keep_simulation(d, res, obs, n);
    publish(d, scan, res, n, count_curves(obs, n), warm);
}

int gd_estimate_points(gd_daemon *d, long id, gd_estimate_point **pts, size_t *n)
{
    *pts = NULL;
    *n = 0;
    pthread_mutex_lock(&d->mu);
    int rc = 0;
    if (d->est_last.scan == id && d->est_last.n_sim) {
        *pts = malloc(d->est_last.n_sim * sizeof **pts);
        if (*pts) {
            memcpy(*pts, d->est_last.sim, d->est_last.n_sim * sizeof **pts);
            *n = d->est_last.n_sim;
        } else
            rc = -1;
    }
    pthread_mutex_unlock(&d->mu);
    return rc;
}

/* The engine check's plan for the scan's final fit, from this estimate's
 * density ndf (at the resolution the fit will choose from it; the
 * request's incidences), unless the one there already suits it: built
 * here, while the scan goes on, it is most of the check's time taken off
 * the time from the last point to the stored fit. The fit waits for a
 * build under way. */
static void prepare_check(gd_daemon *d, long scan, const gd_request *r, const sim_scene *scene, const sim_ndf_spec *ndf)
{
    pthread_mutex_lock(&d->mu);
    int needed = d->cfg->fit_engine_check && d->est_last.scan == scan;
    d->est_last.building = needed;
    fit_check_plan *have = d->est_last.check_scan == scan ? d->est_last.check : NULL; /* only this worker
                                                                                       * replaces it */
    pthread_mutex_unlock(&d->mu);
    if (!needed)
        return;
    double ti[16];
    for (int i = 0; i < r->n_incidence; i++)
        ti[i] = r->incidence[i] * DEG;
    /* at the resolution the scan's fit will choose starting from this
     * estimate (the estimate's own is that of its first start) */
    sim_scene s = *scene;
    s.ndf = *ndf;
    fit_opts fo;
    gd_fit_options(d->cfg, NULL, NULL, &fo);
    sim_fast_opts at = sim_fast_resolve(&s, &fo.fast);
    fit_check_plan *c = NULL;
    char err[GD_ERRLEN];
    double t0 = drv_now();
    if (fit_check_plan_suits(have, scene, ndf, &at)) /* the one there serves */
        ;
    else if (fit_check_plan_new(&s, &at, ti, r->n_incidence, &c, err, sizeof err))
        gd_log(GD_LOG_DEBUG, "scan %ld: no engine check plan ahead of the fit: %s", scan, err);
    else
        gd_log(GD_LOG_DEBUG, "scan %ld: the engine check's plan built ahead of the fit (%.2f s)", scan,
               drv_now() - t0);
    pthread_mutex_lock(&d->mu);
    if (c && d->est_last.scan == scan) {
        fit_check_plan_free(d->est_last.check);
        d->est_last.check = c;
        d->est_last.check_scan = scan;
        c = NULL;
    }
    d->est_last.building = 0;
    pthread_cond_broadcast(&d->cv);
    pthread_mutex_unlock(&d->mu);
    fit_check_plan_free(c);
}

/* The scan's stored request (the store opened on first use). 0, 1 no
 * such scan, or -1 with a message. */
static int load_request(gd_daemon *d, gd_store **s, long scan, gd_request *r, char *err, size_t errlen)
{
    gd_scan_row row;
    if (!*s && gd_store_open(s, d->cfg->database, err, errlen))
        return -1;
    int rc = gd_store_scan(*s, scan, &row, err, errlen);
    if (rc == 0) {
        rc = gd_request_parse(row.request, d->cfg, r, err, errlen);
        gd_scan_row_free(&row);
    }
    return rc;
}

/* The check's plan alone, from the last estimate (prepare_check). */
static void prepare_only(gd_daemon *d, gd_store **s, const est_job *j)
{
    char err[GD_ERRLEN];
    gd_request r;
    int rc = load_request(d, s, j->scan, &r, err, sizeof err);
    if (rc) {
        gd_log(GD_LOG_DEBUG, "scan %ld: no engine check plan ahead of the fit: %s", j->scan,
               rc > 0 ? "no such scan" : err);
        return;
    }
    pthread_mutex_lock(&d->mu);
    int have = d->est_last.scan == j->scan && d->est_last.have;
    sim_ndf_spec ndf = d->est_last.ndf;
    pthread_mutex_unlock(&d->mu);
    if (!have)
        return;
    sim_scene scene;
    gd_fit_scene(d->cfg, &r, &scene);
    prepare_check(d, j->scan, &r, &scene, &ndf);
}

/* One refit: 0 published, 1 cancelled, -1 failed (logged). */
static int refit(gd_daemon *d, gd_store **s, const est_job *j)
{
    char err[GD_ERRLEN];
    gd_request r;
    fit_obs *obs = NULL;
    size_t n = 0;
    int rc = load_request(d, s, j->scan, &r, err, sizeof err);
    if (rc || gd_store_observations(*s, j->scan, -1, &obs, &n, err, sizeof err)) {
        gd_log(GD_LOG_WARNING, "scan %ld: no running estimate: %s", j->scan, rc > 0 ? "no such scan" : err);
        return -1;
    }
    n = keep_complete(j, obs, n);
    fit_obs_apply_reading_rule(obs, &n);
    if (n == 0) {
        gd_log(GD_LOG_DEBUG, "scan %ld: no estimate on %d incidences: no usable point", j->scan, j->k);
        free(obs);
        return -1;
    }
    sim_scene scene;
    gd_fit_scene(d->cfg, &r, &scene);
    fit_opts o;
    int warm = estimate_options(d, j->scan, &o);
    fit_result res;
    char why[FIT_ERRLEN];
    int ran = fit_run(&scene, obs, n, &o, &res, why, sizeof why);
    if (ran && atomic_load(&d->est_cancel) && !strcmp(why, "cancelled")) {
        free(obs);
        return 1;
    }
    if (ran || res.status == FIT_FAILED) {
        gd_log(GD_LOG_DEBUG, "scan %ld: no estimate on %d incidences: %s", j->scan, j->k, ran ? why : res.message);
        if (!ran)
            fit_result_free(&res);
        free(obs);
        return -1;
    }
    pthread_mutex_lock(&d->mu);
    if (d->st.est.scan_id == j->scan) /* a newer one may be asked for: this is still the latest result */
        gd_estimate_show(d, j->scan, &res, obs, n, warm);
    pthread_mutex_unlock(&d->mu);
    gd_log(GD_LOG_DEBUG, "scan %ld: estimate on %d incidences: %s %s %.6g, rms %.3g", j->scan, j->k, res.model,
           res.params[0].name, res.params[0].value, res.rms);
    if (!atomic_load(&d->est_cancel)) /* superseded: the next refit builds it */
        prepare_check(d, j->scan, &r, &scene, &res.ndf);
    fit_result_free(&res);
    free(obs);
    return 0;
}

static void *estimate_worker(void *arg)
{
    gd_daemon *d = arg;
    gd_store *s = NULL;
    pthread_mutex_lock(&d->mu);
    while (!d->closing && d->est_taken != d->est_gen) {
        est_job j = {d->est_scan, d->est_k, {0}, d->est_gen, d->est_prepare};
        memcpy(j.ti, d->est_ti, sizeof j.ti);
        d->est_taken = j.gen;
        atomic_store(&d->est_cancel, 0);
        d->st.est.running = !j.prepare;
        d->est_last.building |= j.prepare; /* from now: the fit must not slip in before the build starts */
        pthread_mutex_unlock(&d->mu);
        int rc = 0;
        if (j.prepare)
            prepare_only(d, &s, &j);
        else
            rc = refit(d, &s, &j);
        pthread_mutex_lock(&d->mu);
        d->st.est.running = 0;
        if (j.prepare)
            d->est_last.building = 0;
        if (rc == 1 && d->st.est.scan_id == j.scan)
            d->st.est.superseded++;
        pthread_cond_broadcast(&d->cv); /* a fit may wait for this job (gd_estimate_check_pending) */
    }
    d->est_alive = 0;
    pthread_cond_broadcast(&d->cv);
    pthread_mutex_unlock(&d->mu);
    gd_store_close(s);
    return NULL;
}

/* Start the worker for the request just set, unless it runs (mu held). */
static void wake_worker(gd_daemon *d, long id)
{
    if (d->est_alive)
        return;
    if (d->est_joinable)
        pthread_join(d->est_thread, NULL);
    d->est_joinable = 0;
    if (pthread_create(&d->est_thread, NULL, estimate_worker, d) == 0)
        d->est_alive = d->est_joinable = 1;
    else
        gd_log(GD_LOG_WARNING, "scan %ld: cannot start the estimate's thread: no running estimate", id);
}

void gd_estimate_request(gd_daemon *d, long id, int k, const double *ti_deg)
{
    if (d->st.est.scan_id != id) { /* a new scan's estimates start empty */
        memset(&d->st.est, 0, sizeof d->st.est);
        d->st.est.scan_id = id;
    }
    d->est_scan = id;
    d->est_k = k < 16 ? k : 16;
    memcpy(d->est_ti, ti_deg, sizeof(double) * (size_t)d->est_k);
    d->est_prepare = 0;
    d->est_gen++;
    atomic_store(&d->est_cancel, 1); /* a refit still running is superseded */
    wake_worker(d, id);
}

void gd_estimate_prepare(gd_daemon *d, long id)
{
    if (!d->cfg->fit_engine_check)
        return;
    d->est_scan = id;
    d->est_k = 0;
    d->est_prepare = 1;
    d->est_gen++;
    wake_worker(d, id);
}

void gd_estimate_stop(gd_daemon *d, long id, int fit_follows)
{
    if (!fit_follows && d->est_last.check_scan == id && !d->est_last.building) {
        fit_check_plan_free(d->est_last.check); /* no fit of it will take it */
        d->est_last.check = NULL;
        d->est_last.check_scan = 0;
    }
    if (d->est_scan != id)
        return;
    if (!d->est_prepare || !fit_follows)
        d->est_taken = d->est_gen; /* a waiting refit is dropped; a plan for the fit to come is not */
    atomic_store(&d->est_cancel, 1);
}

int gd_estimate_check_pending(const gd_daemon *d, long id)
{
    if (d->closing || d->est_last.scan != id)
        return 0;
    return d->est_last.building || (d->est_alive && d->est_prepare && d->est_scan == id && d->est_taken != d->est_gen);
}
