/* lsq.h - one least-squares run of one model against the data (GSL's
 * trust-region Levenberg-Marquardt, finite-difference Jacobian), and the
 * residuals it minimises. Internal to fit/. */
#ifndef FIT_LSQ_H
#define FIT_LSQ_H

#include "model.h"

#define FIT_PLANS 4

/* The data as the residual function sees it: points sorted by incidence
 * (the engine does one incidence at a time), each with its normaliser. */
typedef struct {
    sim_scene scene;       /* sample, instrument, shadowing; ndf set per evaluation */
    size_t n;
    sim_point *pts;
    size_t *order;         /* pts[k] is obs[order[k]] */
    double *meas, *sig, *peak; /* peak: of the point's curve, delta left out */
    fit_residual residual;
    int all_std;           /* every point came with its std: rms ~ 1 means a good fit */
    sim_opts sim;          /* fast engine at a fixed resolution */
    const sim_plan *plan;  /* when set: every evaluation on it (the resolution fixed as a type) */
    sim_fast_opts fast;    /* the caller's engine settings, for the plans */
    sim_plan *plans[FIT_PLANS]; /* kept plans, oldest first: bases, tables and the result share them */
    sim_fast_opts plan_res[FIT_PLANS]; /* the settings each was built with */
    int n_plans;
    sim_plan *first;       /* the first-scattering plan of the start scans (any density) */
    int evaluations;
    void (*progress)(void *ctx, double rms); /* fit_opts' hook, may be NULL */
    void *progress_ctx;
    void (*iteration)(void *ctx, int iterations, double rms); /* fit_opts' hook, may be NULL */
    int iterations;            /* of every run on this problem */
    const atomic_int *cancel;  /* fit_opts' flag, may be NULL */
    int threads;               /* Jacobian columns at once (>= 1; capped by the parameters), the
                                * threads left over going to each column's evaluation */
    int failed;
    char err[FIT_ERRLEN];
} fit_problem;

/* Normalisers: std where given, else 1 % of the curve's peak (so residuals
 * read as percent of peak); the log floor is 1e-4 of the peak. Returns 0,
 * or -1 when out of memory. */
int fit_problem_init(fit_problem *p, const sim_scene *scene, const fit_obs *obs, size_t n, fit_residual r);
void fit_problem_free(fit_problem *p);

/* The fit's one out-of-memory message into p->err. Returns -1. */
int fit_problem_oom(fit_problem *p);

/* A plan of the problem's points at engine settings res that suits
 * density spec (sim_plan_suits): a kept one, else a new one (the oldest
 * kept is dropped when FIT_PLANS are); first: the first-scattering plan.
 * The problem owns it. NULL on error (message in p->err). */
const sim_plan *fit_problem_plan(fit_problem *p, const sim_ndf_spec *spec, const sim_fast_opts *res);
const sim_plan *fit_problem_first_plan(fit_problem *p);

/* Residuals at x into r (n values); sim receives the scaled simulation
 * (may be NULL). Returns 0 or -1 (message in p->err; "cancelled", without
 * a simulation, once the cancel flag is up). */
int fit_residuals(fit_problem *p, const fit_model *m, const double *x, double *r, double *sim);

/* Whether the fit's cancel flag is up. */
int fit_cancelled(const fit_problem *p);

typedef struct {
    double chi2;             /* sum of squared residuals */
    double xstd[FIT_PARAM_MAX]; /* standard errors of x, scaled by chi2 / dof */
    int iterations;
    int gsl_status;          /* GSL_SUCCESS, GSL_EMAXITER, ... */
} fit_lsq_out;

/* Minimise from x (updated in place). Returns 0, or -1 when the simulator
 * failed, there are fewer points than parameters, no parameter changes the
 * model at the start, or GSL could not start (message in p->err). Its
 * inputs never reach GSL's error handler (only GSL running out of memory
 * can), so it works under GSL's default, aborting handler. */
int fit_lsq(fit_problem *p, const fit_model *m, double *x, int max_iter, fit_lsq_out *out);

/* How far the fit at x would move if every residual moved by e (n values,
 * problem order, in units of each point's std): the linearised shift
 * dx = argmin |J dx - e| on p->plan, each parameter's shift in units of its
 * std at the data's own weights ((J^T J)^-1, not scaled by chi2). *worst
 * gets the largest (|dx_j| / std_j) of the density's parameters (not the
 * scales, whose shift is the data's units), *which its parameter. Returns
 * 0, or -1 (p->err: out of memory, a failed simulation, fewer points than
 * parameters, a value not finite, a Jacobian of lower rank than the
 * parameters). */
int fit_lsq_shift(fit_problem *p, const fit_model *m, const double *x, const double *e, double *worst, int *which);

#endif
