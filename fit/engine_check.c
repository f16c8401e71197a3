/* engine_check.c - how far off the engine is on a fitted scene: the fit's
 * density once more at twice the fit's resolution. On a converging ladder
 * the step from x1 to x2 is about the x1 error itself (standard scene:
 * 0.101 % against 0.110 % from x4), so this is the estimate a fit's
 * summary can give for its own scene rather than a bench's. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "fit.h"

/* Points on a rough back's delta (R within the detector and beam radius
 * of specular): the analytic delta, the same at any resolution, would be
 * the curve's peak there and hide the error of the rest. */
static int on_delta(const sim_scene *s, const sim_point *p)
{
    return s->rough == SIM_ROUGH_BACK && p->side == SIM_SIDE_R && s->detector > 0.0 &&
           fabs(p->theta_s - p->theta_i) <= s->detector + s->divergence + 1e-9;
}

/* The counts of r doubled (rules kept: they follow the scene, not the
 * ladder). */
static sim_fast_opts doubled(const sim_fast_opts *r)
{
    sim_fast_opts d = *r;
    d.n_mu *= 2;
    d.n_phi *= 2;
    d.n_out *= 2;
    d.n_tilt *= 2;
    d.n_psi *= 2;
    d.scale = 0.0;
    return d;
}

int fit_engine_error(const sim_scene *scene, const fit_obs *obs, size_t n, const fit_result *res, double *out,
                     char *err, size_t errlen)
{
    if (!res->sim || res->n_obs != n || n == 0) {
        snprintf(err, errlen, "no fitted simulation to check");
        return -1;
    }
    sim_scene s = *scene;
    s.ndf = res->ndf;
    sim_point *p = malloc(sizeof *p * n);
    size_t *cu = malloc(sizeof *cu * n); /* each point's curve */
    if (!p || !cu) {
        free(p);
        free(cu);
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    for (size_t k = 0; k < n; k++)
        p[k] = obs[k].p;
    sim_opts o = {0};
    o.fast = doubled(&res->engine);
    o.fast.threads = fit_machine_threads();
    sim_result r;
    int rc = sim_run(&s, &o, p, n, &r, err, errlen);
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
        for (size_t k = 0; k < n && rc == 0; k++)
            if (cp[cu[k]] > 0.0 && !on_delta(&s, &p[k]))
                worst = fmax(worst, fabs(r.bsdf[k] * res->scale[k] - res->sim[k]) / cp[cu[k]]);
        *out = worst;
        sim_result_free(&r);
    }
    free(p);
    free(cu);
    return rc;
}
