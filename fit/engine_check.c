/* engine_check.c - how far off the engine is on a fitted scene: the fit's
 * density once more at twice the fit's resolution. On a converging ladder
 * the step from x1 to x2 is about the x1 error itself (standard scene:
 * 0.101 % against 0.110 % from x4), so this is the estimate a fit's
 * summary can give for its own scene rather than a bench's. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fit.h"

/* Points on a rough back's delta (R within the detector and beam radius
 * of specular): the analytic delta, the same at any resolution, would be
 * the curve's peak there and hide the error of the rest. */
static int on_delta(const sim_scene *s, const sim_point *p)
{
    return s->rough == SIM_ROUGH_BACK && p->side == SIM_SIDE_R && s->detector > 0.0 &&
           fabs(p->theta_s - p->theta_i) <= s->detector + s->divergence + 1e-9;
}

/* The counts of r times f, rounded up (rules kept: they follow the scene,
 * not the ladder). */
static sim_fast_opts times(const sim_fast_opts *r, double f)
{
    sim_fast_opts d = *r;
    d.n_mu = (int)ceil(f * r->n_mu);
    d.n_phi = (int)ceil(f * r->n_phi);
    d.n_out = (int)ceil(f * r->n_out);
    d.n_tilt = (int)ceil(f * r->n_tilt);
    d.n_psi = (int)ceil(f * r->n_psi);
    d.scale = 0.0;
    return d;
}

struct fit_check_plan {
    sim_scene scene;
    sim_fast_opts res; /* the check's: a little more than twice its fit's */
    sim_plan *plan;
};

static int same_scene(const sim_scene *a, const sim_scene *b)
{
    return a->n == b->n && a->thickness == b->thickness && a->absorption == b->absorption && a->rough == b->rough &&
           a->shadowing == b->shadowing && a->detector == b->detector && a->divergence == b->divergence;
}

/* pre's resolution serves a check of res when its rules are res's and
 * every count at least twice res's: a finer reference only brings the
 * estimate nearer the true error. */
static int serves(const sim_fast_opts *pre, const sim_fast_opts *res)
{
    sim_fast_opts d = times(res, 2.0);
    return pre->n_mu >= d.n_mu && pre->n_phi >= d.n_phi && pre->n_out >= d.n_out && pre->n_tilt >= d.n_tilt &&
           pre->n_psi >= d.n_psi && pre->det_rule == d.det_rule && pre->beam_rule == d.beam_rule &&
           pre->tol == d.tol && pre->splat == d.splat && pre->orders == d.orders;
}

int fit_check_plan_new(const sim_scene *scene, const sim_fast_opts *res, const double *ti, int k,
                       fit_check_plan **out, char *err, size_t errlen)
{
    *out = NULL;
    fit_check_plan *c = calloc(1, sizeof *c);
    sim_point *p = malloc(sizeof *p * (size_t)(k > 0 ? 4 * k : 1));
    if (!c || !p) {
        free(c);
        free(p);
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    /* both sides at +-89.9 deg: a plan of these serves any points at its
     * incidences (sim_plan_points) */
    for (int i = 0; i < k; i++)
        for (int j = 0; j < 4; j++)
            p[4 * i + j] = (sim_point){j < 2 ? SIM_SIDE_T : SIM_SIDE_R, ti[i], (j % 2 ? 89.9 : -89.9) * M_PI / 180.0,
                                       0.0};
    c->scene = *scene;
    c->res = times(res, 2.2); /* not 2: the fit chooses its resolution from its own start (not quite the
                               * estimate's density), and a count one higher there must still be served */
    sim_fast_opts r = c->res;
    r.threads = fit_machine_threads();
    int rc = sim_plan_new(scene, p, (size_t)(4 * k), &r, &c->plan, err, errlen);
    free(p);
    if (rc) {
        free(c);
        return -1;
    }
    *out = c;
    return 0;
}

int fit_check_plan_suits(const fit_check_plan *pre, const sim_scene *scene, const sim_ndf_spec *ndf,
                         const sim_fast_opts *res)
{
    return pre && same_scene(&pre->scene, scene) && serves(&pre->res, res) && sim_plan_suits(pre->plan, ndf);
}

void fit_check_plan_free(fit_check_plan *pre)
{
    if (pre) {
        sim_plan_free(pre->plan);
        free(pre);
    }
}

/* The fitted density at twice the resolution at the n points, into x2: on
 * pre's plan when it suits, else on a plan of their own. 0, or -1 with a
 * message. */
static int simulate_doubled(const sim_scene *s, const fit_result *res, const fit_check_plan *pre, const sim_point *p,
                            size_t n, double *x2, int *ahead, char *err, size_t errlen)
{
    *ahead = 0;
    if (fit_check_plan_suits(pre, s, &res->ndf, &res->engine)) {
        sim_plan *on;
        if (sim_plan_points(pre->plan, p, n, &on, err, errlen) == 0) {
            int rc = sim_plan_eval_on(on, fit_machine_threads(), &res->ndf, x2, NULL, err, errlen);
            sim_plan_free(on);
            if (rc == 0) {
                *ahead = 1;
                return 0;
            }
        } /* a point it cannot serve, or its evaluation failed: a plan of their own */
    }
    sim_opts o = {0};
    o.fast = times(&res->engine, 2.0);
    o.fast.threads = fit_machine_threads();
    sim_result r;
    if (sim_run(s, &o, p, n, &r, err, errlen))
        return -1;
    memcpy(x2, r.bsdf, sizeof *x2 * n);
    sim_result_free(&r);
    return 0;
}

int fit_engine_error(const sim_scene *scene, const fit_obs *obs, size_t n, const fit_result *res,
                     const fit_check_plan *pre, double *out, double *step, int *ahead, char *err, size_t errlen)
{
    if (ahead)
        *ahead = 0;
    if (!res->sim || res->n_obs != n || n == 0) {
        snprintf(err, errlen, "no fitted simulation to check");
        return -1;
    }
    sim_scene s = *scene;
    s.ndf = res->ndf;
    sim_point *p = malloc(sizeof *p * n);
    size_t *cu = malloc(sizeof *cu * n); /* each point's curve */
    double *x2 = malloc(sizeof *x2 * n);
    if (!p || !cu || !x2) {
        free(p);
        free(cu);
        free(x2);
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    for (size_t k = 0; k < n; k++)
        p[k] = obs[k].p;
    int on_pre;
    int rc = simulate_doubled(&s, res, pre, p, n, x2, &on_pre, err, errlen);
    if (ahead)
        *ahead = on_pre;
    if (rc == 0) {
        /* the curves (side and incidence) and their peaks */
        enum { NC = 2 * FIT_CURVE_MAX };
        sim_side cs[NC];
        double ct[NC], cp[NC];
        int nc = 0;
        for (size_t k = 0; k < n; k++) {
            int c = 0;
            while (c < nc && !(cs[c] == p[k].side && ct[c] == p[k].theta_i))
                c++;
            if (c == nc) {
                if (nc == NC) { /* fit_run takes no more incidences than this */
                    snprintf(err, errlen, "more than %d curves", NC);
                    rc = -1;
                    break;
                }
                cs[nc] = p[k].side, ct[nc] = p[k].theta_i, cp[nc++] = 0.0;
            }
            cu[k] = (size_t)c;
            if (!on_delta(&s, &p[k]))
                cp[c] = fmax(cp[c], res->sim[k]);
        }
        double worst = 0.0;
        for (size_t k = 0; k < n && rc == 0; k++) {
            double d = x2[k] * res->scale[k] - res->sim[k];
            if (cp[cu[k]] > 0.0 && !on_delta(&s, &p[k]))
                worst = fmax(worst, fabs(d) / cp[cu[k]]);
            if (step)
                step[k] = d;
        }
        *out = worst;
    }
    free(p);
    free(cu);
    free(x2);
    return rc;
}
