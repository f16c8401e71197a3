/* lsq.c - residuals and one least-squares run.
 *
 * GSL's trust-region solver (Levenberg-Marquardt with More's scaling) does
 * the optimisation; its forward-difference Jacobian uses a step of 1e-4 in
 * x, far above the engine's own granularity (path orders stop at 1e-6 of
 * the energy) and far below the parameters' scale; its columns run on
 * p->threads threads, and an evaluation on the threads its column leaves
 * (a one-parameter fit evaluates on all of them). The engine resolution
 * is fixed by the caller, so the model is smooth in x.
 *
 * GSL's error handler (which by default aborts the process) is left alone:
 * what GSL complains about here, short of running out of memory, is
 * excluded before the call: fewer points than parameters (the workspace),
 * and a Jacobian that is zero at the start, which sets the
 * Levenberg-Marquardt parameter to 0, so that the QR solver asks for the
 * least-squares solution of rank 0 and GSL raises an error. */
#include <pthread.h>
#include <unistd.h>

#include <gsl/gsl_blas.h>
#include <gsl/gsl_errno.h>
#include <gsl/gsl_machine.h>
#include <gsl/gsl_multifit.h>
#include <gsl/gsl_multifit_nlinear.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lsq.h"

#define H_DF 1e-4
#define REJECT 1e6 /* residual of a point the simulator could not evaluate */
#define LOG_FLOOR 1e-4 /* of the curve's peak: log residuals of zeros stay finite */
#define STEP_STD 0.01  /* a step this far below every standard error ends a run */

int fit_problem_oom(fit_problem *p)
{
    snprintf(p->err, sizeof p->err, "out of memory in the fit");
    return -1;
}

void fit_problem_free(fit_problem *p)
{
    for (int k = 0; k < p->n_plans; k++)
        sim_plan_free(p->plans[k]);
    sim_plan_free(p->first);
    free(p->pts);
    free(p->order);
    free(p->meas);
    memset(p, 0, sizeof *p);
}

struct key { double ti; size_t i; };

static int by_incidence(const void *a, const void *b)
{
    const struct key *x = a, *y = b;
    if (x->ti != y->ti)
        return x->ti < y->ti ? -1 : 1;
    return (x->i > y->i) - (x->i < y->i); /* input order within an incidence */
}

/* Peak of each curve (side, incidence), delta neighbourhood excluded. */
static double curve_peak(const sim_scene *s, const fit_obs *obs, size_t n, const fit_obs *o)
{
    double reach = s->detector + s->divergence + 1e-9, peak = 0.0;
    int delta = s->rough == SIM_ROUGH_BACK && o->p.side == SIM_SIDE_R;
    for (size_t i = 0; i < n; i++) {
        const sim_point *p = &obs[i].p;
        if (p->side != o->p.side || fabs(p->theta_i - o->p.theta_i) > 1e-9)
            continue;
        if (delta && fabs(p->theta_s - p->theta_i) <= reach && fabs(p->phi) < 1e-9)
            continue;
        peak = fmax(peak, obs[i].value);
    }
    return peak;
}

int fit_problem_init(fit_problem *p, const sim_scene *scene, const fit_obs *obs, size_t n, fit_residual r)
{
    memset(p, 0, sizeof *p);
    p->scene = *scene;
    p->n = n;
    p->residual = r;
    p->pts = malloc(sizeof(sim_point) * n);
    p->order = malloc(sizeof(size_t) * n);
    p->meas = malloc(sizeof(double) * 3 * n);
    if (!p->pts || !p->order || !p->meas) {
        fit_problem_free(p);
        return -1;
    }
    p->sig = p->meas + n;
    p->peak = p->meas + 2 * n;
    struct key *keys = malloc(sizeof(struct key) * (n ? n : 1));
    if (!keys) {
        fit_problem_free(p);
        return -1;
    }
    for (size_t i = 0; i < n; i++)
        keys[i] = (struct key){obs[i].p.theta_i, i};
    qsort(keys, n, sizeof *keys, by_incidence);
    for (size_t i = 0; i < n; i++)
        p->order[i] = keys[i].i;
    free(keys);
    p->all_std = 1;
    for (size_t k = 0; k < n; k++) {
        const fit_obs *o = &obs[p->order[k]];
        p->all_std &= o->std > 0;
        double peak = curve_peak(scene, obs, n, o);
        if (!(peak > 0))
            peak = fmax(o->value, 1e-30);
        p->pts[k] = o->p;
        p->meas[k] = o->value;
        p->sig[k] = o->std > 0 ? o->std : 0.01 * peak;
        p->peak[k] = peak;
    }
    return 0;
}

const sim_plan *fit_problem_plan(fit_problem *p, const sim_ndf_spec *spec, const sim_fast_opts *res)
{
    for (int k = p->n_plans - 1; k >= 0; k--)
        if (!memcmp(&p->plan_res[k], res, sizeof *res) && sim_plan_suits(p->plans[k], spec))
            return p->plans[k];
    sim_scene s = p->scene;
    s.ndf = *spec;
    sim_plan *plan;
    sim_fast_opts r = *res;
    r.threads = p->threads; /* the plan's rows on the fit's threads: half a single fit was its plan */
    if (sim_plan_new(&s, p->pts, p->n, &r, &plan, p->err, sizeof p->err))
        return NULL;
    if (p->n_plans == FIT_PLANS) {
        if (p->plan == p->plans[0])
            p->plan = NULL;
        sim_plan_free(p->plans[0]);
        memmove(p->plans, p->plans + 1, sizeof p->plans[0] * (FIT_PLANS - 1));
        memmove(p->plan_res, p->plan_res + 1, sizeof p->plan_res[0] * (FIT_PLANS - 1));
        p->n_plans--;
    }
    p->plan_res[p->n_plans] = *res;
    p->plans[p->n_plans++] = plan;
    return plan;
}

const sim_plan *fit_problem_first_plan(fit_problem *p)
{
    if (!p->first) {
        sim_fast_opts first = p->fast;
        first.orders = 1;
        /* a start needs the lobe's shape, not the aperture's fine
         * structure: the rules of the scene's own density (a hybrid's
         * table asks for rings of nodes) made every first-order
         * evaluation 9 ms instead of 1 to 3, for every family */
        sim_fast_opts d = sim_fast_defaults(&p->scene);
        if (first.det_rule == SIM_CAP_AUTO)
            first.det_rule = d.det_rule < SIM_CAP_DEG5 ? d.det_rule : SIM_CAP_DEG5;
        if (first.beam_rule == SIM_CAP_AUTO)
            first.beam_rule = d.beam_rule < SIM_CAP_DEG5 ? d.beam_rule : SIM_CAP_DEG5;
        if (sim_plan_new(&p->scene, p->pts, p->n, &first, &p->first, p->err, sizeof p->err))
            return NULL;
    }
    return p->first;
}

int fit_cancelled(const fit_problem *p)
{
    return p->cancel && atomic_load(p->cancel);
}

/* The model's BSDF at every point (problem order): on the run's plan, else
 * by sim_run at the problem's resolution. */
static int simulate(fit_problem *p, const sim_scene *s, double *v)
{
    if (p->plan)
        return sim_plan_eval_on(p->plan, p->threads, &s->ndf, v, NULL, p->err, sizeof p->err);
    sim_result res;
    if (sim_run(s, &p->sim, p->pts, p->n, &res, p->err, sizeof p->err))
        return -1;
    memcpy(v, res.bsdf, sizeof(double) * p->n);
    sim_result_free(&res);
    return 0;
}

int fit_residuals(fit_problem *p, const fit_model *m, const double *x, double *r, double *sim)
{
    if (fit_cancelled(p)) {
        snprintf(p->err, sizeof p->err, "cancelled");
        p->failed = 1;
        return -1;
    }
    sim_scene s = p->scene;
    double scales[FIT_CURVE_MAX];
    fit_model_apply(m, x, &s.ndf, scales);
    double *bsdf = malloc(sizeof(double) * (p->n ? p->n : 1));
    p->evaluations++;
    if (!bsdf || simulate(p, &s, bsdf)) {
        if (!bsdf)
            fit_problem_oom(p);
        free(bsdf);
        p->failed = 1;
        return -1;
    }
    for (size_t k = 0; k < p->n; k++) {
        int si = fit_model_scale_index(m, p->pts[k].theta_i);
        double v = bsdf[k] * (si >= 0 ? scales[si] : 1.0), y = p->meas[k];
        if (p->residual == FIT_RESID_LOG) {
            double e = LOG_FLOOR * p->peak[k];
            /* d ln(y + e) = dy / (y + e): the std carries over */
            r[k] = (log(v + e) - log(y + e)) * (y + e) / p->sig[k];
        } else
            r[k] = (v - y) / p->sig[k];
        if (sim)
            sim[k] = v;
    }
    free(bsdf);
    if (p->progress) {
        double ss = 0;
        for (size_t k = 0; k < p->n; k++)
            ss += r[k] * r[k];
        p->progress(p->progress_ctx, sqrt(ss / (double)p->n));
    }
    return 0;
}

struct lsq_ctx {
    fit_problem *p;
    const fit_model *m;
    int started;
    double *r;                 /* residuals of the last evaluation, at xlast */
    double *sim;               /* and its scaled simulation */
    double xlast[FIT_PARAM_MAX];
    int have_last;
};

static int residual_fn(const gsl_vector *xv, void *vp, gsl_vector *f)
{
    struct lsq_ctx *c = vp;
    double x[FIT_PARAM_MAX];
    for (int j = 0; j < c->m->np; j++)
        x[j] = gsl_vector_get(xv, (size_t)j);
    /* f may be a strided view (a Jacobian column): fill it element-wise */
    if (fit_residuals(c->p, c->m, x, c->r, c->sim)) {
        if (!c->started || fit_cancelled(c->p))
            return GSL_EDOM; /* the start itself, or cancelled: stops the driver, p->failed says why */
        /* a trial step the simulator cannot evaluate: a residual so large
         * the trust region rejects the step and shrinks */
        c->p->failed = 0;
        gsl_vector_set_all(f, REJECT);
        return GSL_SUCCESS;
    }
    c->started = 1;
    for (size_t k = 0; k < c->p->n; k++) {
        if (!isfinite(c->r[k]))
            return GSL_EDOM;
        gsl_vector_set(f, k, c->r[k]);
    }
    memcpy(c->xlast, x, sizeof(double) * (size_t)c->m->np);
    c->have_last = 1;
    return GSL_SUCCESS;
}

/* Forward-difference Jacobian, its columns shared among threads: each
 * column is one full simulation, and they are independent. Every worker
 * has its own copy of the problem (the data are read-only; the counters
 * and the message are not). */
struct jac_job {
    fit_problem p;
    const fit_model *m;
    const double *x, *f0;
    gsl_matrix *J;
    int j0, step;
    double *r;
};

static void *jac_worker(void *vp)
{
    struct jac_job *jb = vp;
    double xx[FIT_PARAM_MAX];
    int nd = jb->m->np - jb->m->n_scales; /* the density's columns; scales are analytic */
    for (int j = jb->j0; j < nd; j += jb->step) {
        memcpy(xx, jb->x, sizeof(double) * (size_t)jb->m->np);
        double h = H_DF * fmax(1.0, fabs(xx[j]));
        xx[j] += h;
        int ok = fit_residuals(&jb->p, jb->m, xx, jb->r, NULL) == 0;
        for (size_t k = 0; k < jb->p.n; k++) {
            double d = ok ? (jb->r[k] - jb->f0[k]) / h : 0.0; /* a direction it cannot evaluate: none */
            gsl_matrix_set(jb->J, k, (size_t)j, isfinite(d) ? d : 0.0);
        }
    }
    return NULL;
}

/* A scale s = exp(x) multiplies the simulation v of its points: dr/dx is
 * v / sig (linear residuals) or v / (v + e) (y + e) / sig (log). */
static void scale_columns(const fit_problem *p, const fit_model *m, const double *sim, gsl_matrix *J)
{
    int first = m->np - m->n_scales;
    for (int j = first; j < m->np; j++)
        for (size_t k = 0; k < p->n; k++) {
            double d = 0.0;
            if (fit_model_scale_index(m, p->pts[k].theta_i) == j - first) {
                double v = sim[k], y = p->meas[k];
                if (p->residual == FIT_RESID_LOG) {
                    double e = LOG_FLOOR * p->peak[k];
                    d = v / (v + e) * (y + e) / p->sig[k];
                } else
                    d = v / p->sig[k];
            }
            gsl_matrix_set(J, k, (size_t)j, d);
        }
}

/* The number of threads for the Jacobian's columns: the CPUs this process
 * may use, at most the columns. */
static int jacobian_fn(const gsl_vector *xv, void *vp, gsl_matrix *J)
{
    struct lsq_ctx *c = vp;
    int np = c->m->np, nd = np - c->m->n_scales; /* the scales' columns are analytic */
    int nt = nd < c->p->threads ? nd : c->p->threads;
    double x[FIT_PARAM_MAX];
    for (int j = 0; j < np; j++)
        x[j] = gsl_vector_get(xv, (size_t)j);
    if (!c->have_last || memcmp(x, c->xlast, sizeof(double) * (size_t)np)) {
        if (fit_residuals(c->p, c->m, x, c->r, c->sim))
            return GSL_EDOM;
        memcpy(c->xlast, x, sizeof(double) * (size_t)np);
        c->have_last = 1;
    }
    scale_columns(c->p, c->m, c->sim, J);
    if (nt < 1)
        nt = 1;
    struct jac_job jobs[FIT_PARAM_MAX];
    pthread_t tid[FIT_PARAM_MAX];
    int started[FIT_PARAM_MAX] = {0}, rc = GSL_SUCCESS;
    for (int t = 0; t < nt; t++) {
        jobs[t] = (struct jac_job){*c->p, c->m, x, c->r, J, t, nt, malloc(sizeof(double) * c->p->n)};
        jobs[t].p.evaluations = 0;
        jobs[t].p.threads = c->p->threads / nt > 1 ? c->p->threads / nt : 1; /* each column's share */
        if (!jobs[t].r)
            rc = GSL_ENOMEM;
    }
    for (int t = 1; t < nt && rc == GSL_SUCCESS; t++)
        started[t] = pthread_create(&tid[t], NULL, jac_worker, &jobs[t]) == 0;
    if (rc == GSL_SUCCESS && nt > 0)
        jac_worker(&jobs[0]);
    for (int t = 1; t < nt; t++)
        if (started[t])
            pthread_join(tid[t], NULL);
        else if (rc == GSL_SUCCESS)
            jac_worker(&jobs[t]); /* no thread: do its columns here */
    for (int t = 0; t < nt; t++) {
        c->p->evaluations += jobs[t].p.evaluations;
        free(jobs[t].r);
    }
    return rc;
}

static void standard_errors(gsl_multifit_nlinear_workspace *w, int np, size_t n, double chi2, double *xstd)
{
    gsl_matrix *cov = gsl_matrix_alloc((size_t)np, (size_t)np);
    if (!cov || gsl_multifit_nlinear_covar(gsl_multifit_nlinear_jac(w), 0.0, cov)) {
        for (int j = 0; j < np; j++)
            xstd[j] = NAN;
        gsl_matrix_free(cov);
        return;
    }
    double dof = n > (size_t)np ? (double)(n - (size_t)np) : 1.0;
    for (int j = 0; j < np; j++)
        xstd[j] = sqrt(fmax(0.0, gsl_matrix_get(cov, (size_t)j, (size_t)j) * chi2 / dof));
    gsl_matrix_free(cov);
}

/* GSL's driver calls this once before the first iteration (iter 0), then
 * after each one. */
static void iteration_done(const size_t iter, void *vp, const gsl_multifit_nlinear_workspace *w)
{
    fit_problem *p = ((struct lsq_ctx *)vp)->p;
    if (iter == 0)
        return;
    p->iterations++;
    if (p->iteration) {
        double ss;
        gsl_blas_ddot(gsl_multifit_nlinear_residual(w), gsl_multifit_nlinear_residual(w), &ss);
        p->iteration(p->progress_ctx, p->iterations, sqrt(ss / (double)p->n));
    }
}

/* Whether every entry of J is 0: no parameter moves the model. */
static int jacobian_zero(const gsl_matrix *J)
{
    for (size_t i = 0; i < J->size1; i++)
        for (size_t j = 0; j < J->size2; j++)
            if (gsl_matrix_get(J, i, j) != 0.0)
                return 0;
    return 1;
}

/* Whether the Gauss-Newton step from here would lower chi2 by less than
 * STEP_STD^2 times chi2 / dof: every parameter is within STEP_STD of its
 * standard error of the optimum. 0 when it cannot tell. */
static int near_optimum(gsl_multifit_nlinear_workspace *w, int np, size_t n)
{
    const gsl_matrix *J = gsl_multifit_nlinear_jac(w);
    const gsl_vector *f = gsl_multifit_nlinear_residual(w);
    gsl_matrix *cov = gsl_matrix_alloc((size_t)np, (size_t)np);
    gsl_vector *g = gsl_vector_alloc((size_t)np), *s = gsl_vector_alloc((size_t)np);
    int near = 0;
    if (cov && g && s && gsl_multifit_nlinear_covar(J, 0.0, cov) == GSL_SUCCESS) {
        double chi2, gain;
        gsl_blas_ddot(f, f, &chi2);
        gsl_blas_dgemv(CblasTrans, 1.0, J, f, 0.0, g);
        gsl_blas_dgemv(CblasNoTrans, 1.0, cov, g, 0.0, s);
        gsl_blas_ddot(g, s, &gain);
        double dof = n > (size_t)np ? (double)(n - (size_t)np) : 1.0;
        near = isfinite(gain) && gain < STEP_STD * STEP_STD * chi2 / dof;
    }
    gsl_matrix_free(cov);
    gsl_vector_free(g);
    gsl_vector_free(s);
    return near;
}

/* GSL's driver, with one more way to stop: once the next step would gain
 * less than the parameters' standard errors can tell (near_optimum) the
 * fit is as good as it gets. GSL's own tests ask for 1e-6 of x, which the
 * engine's rounding never settles at: its trust region then shrinks
 * through 15 rejected trial steps, and its driver starts another such
 * round after each (10 to 15 of the 20 to 35 evaluations of a run started
 * near its optimum were such). No step improving the fit (GSL_ENOPROG) is
 * convergence too. */
static int drive(gsl_multifit_nlinear_workspace *w, int max_iter, struct lsq_ctx *c, int np, size_t n)
{
    iteration_done(0, c, w);
    for (int it = 0; it < max_iter; it++) {
        if (near_optimum(w, np, n))
            return GSL_SUCCESS;
        int st = gsl_multifit_nlinear_iterate(w);
        if (st != GSL_SUCCESS)
            return st;
        iteration_done((size_t)it + 1, c, w);
        int info;
        if (gsl_multifit_nlinear_test(1e-6, 1e-6, 1e-9, &info, w) == GSL_SUCCESS)
            return GSL_SUCCESS;
    }
    return GSL_EMAXITER;
}

int fit_lsq(fit_problem *p, const fit_model *m, double *x, int max_iter, fit_lsq_out *out)
{
    memset(out, 0, sizeof *out);
    if (p->n < (size_t)m->np) {
        snprintf(p->err, sizeof p->err, "%zu points cannot fix %d parameters", p->n, m->np);
        return -1;
    }
    struct lsq_ctx c = {p, m, 0, malloc(sizeof(double) * (p->n ? p->n : 1)), malloc(sizeof(double) * (p->n ? p->n : 1)),
                        {0}, 0};
    gsl_multifit_nlinear_fdf fdf;
    memset(&fdf, 0, sizeof fdf);
    fdf.f = residual_fn;
    fdf.df = jacobian_fn;
    fdf.n = p->n;
    fdf.p = (size_t)m->np;
    fdf.params = &c;
    gsl_multifit_nlinear_parameters par = gsl_multifit_nlinear_default_parameters();
    gsl_multifit_nlinear_workspace *w = gsl_multifit_nlinear_alloc(gsl_multifit_nlinear_trust, &par, p->n, fdf.p);
    gsl_vector *xv = gsl_vector_alloc(fdf.p);
    if (!w || !xv || !c.r || !c.sim) {
        fit_problem_oom(p);
        gsl_multifit_nlinear_free(w);
        gsl_vector_free(xv);
        free(c.r);
        free(c.sim);
        return -1;
    }
    for (int j = 0; j < m->np; j++)
        gsl_vector_set(xv, (size_t)j, x[j]);
    int rc = 0;
    p->failed = 0;
    int st = gsl_multifit_nlinear_init(xv, &fdf, w);
    if (st == GSL_SUCCESS && !p->failed && jacobian_zero(gsl_multifit_nlinear_jac(w))) {
        snprintf(p->err, sizeof p->err, "no parameter changes the simulation at the start (the model is flat there)");
        p->failed = 1;
    } else if (st == GSL_SUCCESS)
        st = drive(w, max_iter, &c, m->np, p->n);
    out->gsl_status = st;
    out->iterations = (int)gsl_multifit_nlinear_niter(w);
    if (p->failed || (st != GSL_SUCCESS && st != GSL_EMAXITER && st != GSL_ENOPROG)) {
        if (!p->failed)
            snprintf(p->err, sizeof p->err, "least squares: %s", gsl_strerror(st));
        rc = -1;
    } else {
        const gsl_vector *xb = gsl_multifit_nlinear_position(w);
        for (int j = 0; j < m->np; j++)
            x[j] = gsl_vector_get(xb, (size_t)j);
        double chi2;
        gsl_blas_ddot(gsl_multifit_nlinear_residual(w), gsl_multifit_nlinear_residual(w), &chi2);
        out->chi2 = chi2;
        standard_errors(w, m->np, p->n, chi2, out->xstd);
    }
    gsl_multifit_nlinear_free(w);
    gsl_vector_free(xv);
    free(c.r);
    free(c.sim);
    return rc;
}

int fit_lsq_shift(fit_problem *p, const fit_model *m, const double *x, const double *e, double *worst, int *which)
{
    size_t n = p->n, np = (size_t)m->np;
    *worst = NAN;
    *which = -1;
    if (n <= np) {
        snprintf(p->err, sizeof p->err, "%zu points cannot fix %d parameters", n, m->np);
        return -1;
    }
    struct lsq_ctx c = {p, m, 0, malloc(sizeof(double) * n), malloc(sizeof(double) * n), {0}, 0};
    gsl_matrix *J = gsl_matrix_alloc(n, np), *cov = gsl_matrix_alloc(np, np);
    gsl_vector *xv = gsl_vector_alloc(np), *w = gsl_vector_alloc(n), *dx = gsl_vector_alloc(np);
    gsl_vector_const_view ev = gsl_vector_const_view_array(e, n);
    gsl_multifit_linear_workspace *ws = gsl_multifit_linear_alloc(n, np);
    int rc = -1;
    if (!c.r || !c.sim || !J || !cov || !xv || !w || !dx || !ws) {
        fit_problem_oom(p);
        goto out;
    }
    for (size_t j = 0; j < np; j++)
        gsl_vector_set(xv, j, x[j]);
    if (jacobian_fn(xv, &c, J) != GSL_SUCCESS) {
        if (!p->failed)
            snprintf(p->err, sizeof p->err, "the Jacobian for the engine's shift failed");
        goto out;
    }
    /* the SVD below calls GSL's error handler on a NaN or an infinity */
    for (size_t k = 0; k < n; k++) {
        int finite = isfinite(e[k]);
        for (size_t j = 0; j < np && finite; j++)
            finite = isfinite(gsl_matrix_get(J, k, j));
        if (!finite) {
            snprintf(p->err, sizeof p->err, "the engine's shift: a value that is not finite at point %zu", k + 1);
            goto out;
        }
    }
    gsl_vector_set_all(w, 1.0); /* residuals are already in units of each point's std */
    double chi2;
    size_t rank;
    if (gsl_multifit_wlinear_tsvd(J, w, &ev.vector, GSL_DBL_EPSILON, dx, cov, &chi2, &rank, ws) != GSL_SUCCESS ||
        rank < np) {
        snprintf(p->err, sizeof p->err, "the engine's shift: a singular Jacobian");
        goto out;
    }
    int nd = m->np - m->n_scales; /* a scale's shift is the data's units, not the density's */
    for (int j = 0; j < nd; j++) {
        double sd = sqrt(gsl_matrix_get(cov, (size_t)j, (size_t)j)), z = fabs(gsl_vector_get(dx, (size_t)j)) / sd;
        if (isfinite(z) && (*which < 0 || z > *worst)) {
            *worst = z;
            *which = j;
        }
    }
    if (*which < 0) {
        snprintf(p->err, sizeof p->err, "the engine's shift: no density parameter's shift is finite");
        goto out;
    }
    rc = 0;
out:
    free(c.r);
    free(c.sim);
    gsl_matrix_free(J);
    gsl_matrix_free(cov);
    gsl_vector_free(xv);
    gsl_vector_free(w);
    gsl_vector_free(dx);
    gsl_multifit_linear_free(ws);
    return rc;
}
