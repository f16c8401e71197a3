/* adaptive.c - the adaptive grid's next round (see adaptive.h): fit the
 * stored points, then choose greedily, by expected progress toward the
 * target per second, among the near step's angles with readings left. */
#include "adaptive.h"

#include <gsl/gsl_errno.h>
#include <gsl/gsl_linalg.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "daemon_int.h"

#define DEG (M_PI / 180.0)
#define NP_MAX (1 + SIM_HYBRID_MAX)

double gd_point_seconds(const gd_config *c, const gd_request *r, const gd_point *from, const gd_point *to)
{
    double ti = from ? from->ti_deg : 0, arm = from ? from->arm_deg : 0, sample_s = 0, arm_s = 0;
    if (fabs(to->ti_deg - ti) > 1e-9)
        sample_s = fabs(to->ti_deg - ti) / c->scan.sample_speed_deg_s + c->scan.move_s;
    if (fabs(to->arm_deg - arm) > 1e-9)
        arm_s = fabs(to->arm_deg - arm) / c->scan.arm_speed_deg_s + c->scan.move_s;
    return c->scan.reading_s * r->averaging + fmax(sample_s, arm_s); /* both stages move at once (scan.c) */
}

/* Points p[n] in order from position at (NULL: the start). */
static double path_seconds(const gd_config *c, const gd_request *r, const gd_point *at, const gd_point *p, size_t n)
{
    double t = 0;
    for (size_t i = 0; i < n; i++)
        t += gd_point_seconds(c, r, i ? &p[i - 1] : at, &p[i]);
    return t;
}

double gd_plan_seconds(const gd_config *c, const gd_request *r, const gd_point *pts, size_t n)
{
    return path_seconds(c, r, NULL, pts, n);
}

/* What one step works from: its inputs and what follows from them. */
typedef struct {
    const gd_config *c;
    const gd_request *r;
    const gd_plan *plan;
    double arm_min, arm_max, blind; /* as gd_plan_build's */
    const gd_point *at;             /* where the stages are: the plan's last point (NULL: none yet) */
    size_t measured;                /* plan->pts[measured..] are planned, not yet read (a round ahead) */
    double seconds;                 /* the plan's modelled time */
    double seconds_left;            /* what max_minutes leaves of it */
    sim_scene scene;                /* the request's, on this instrument */
} step_ctx;

void gd_adaptive_step_free(gd_adaptive_step *s)
{
    free(s->pts);
    if (s->have_fit)
        fit_result_free(&s->fit);
    memset(s, 0, sizeof *s);
}

/* How many readings of q the plan holds, measured or to be. */
static int readings_of(const gd_plan *plan, const gd_point *q)
{
    int k = 0;
    for (size_t i = 0; i < plan->n; i++)
        k += gd_point_same_place(&plan->pts[i], q);
    return k;
}

static sim_point sim_of(const gd_point *q)
{
    return (sim_point){q->side, q->ti_deg * DEG, q->ts_deg * DEG, 0};
}

/* The fit's parameters the target is on, and what their std is relative
 * to: the width's value; a node's log multiplier is relative already. */
static int target_params(const fit_result *res, double *scale)
{
    int np = 1 + res->hybrid_nodes;
    if (np > res->n_params || np > NP_MAX)
        np = 1;
    scale[0] = fabs(res->params[0].value);
    for (int k = 1; k < np; k++)
        scale[k] = 1;
    return np;
}

static void worst_param(const fit_result *res, gd_adaptive_step *out)
{
    double scale[NP_MAX];
    int np = target_params(res, scale);
    out->worst_rel_std = NAN;
    for (int k = 0; k < np; k++) {
        double rel = res->params[k].std / scale[k];
        if (!(rel <= out->worst_rel_std)) { /* NaN (no std) is the worst */
            out->worst_rel_std = rel;
            snprintf(out->worst, sizeof out->worst, "%s", res->params[k].name);
            if (isnan(rel))
                break;
        }
    }
}

/* The simulation f at pts[m] and its derivatives J[i * np + k] by the
 * density's width (k = 0, in its own units) and free node log
 * multipliers, central differences on one plan. */
static int sensitivities(const sim_scene *scene, const fit_result *res, int np, const sim_point *pts, size_t m,
                         double *f, double *J, char *err, size_t errlen)
{
    sim_scene s = *scene;
    s.ndf = res->ndf;
    sim_plan *plan = NULL;
    double *fp = malloc(2 * m * sizeof *fp);
    int rc = -1;
    if (!fp) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    double *fm = fp + m;
    if (sim_plan_new(&s, pts, m, &res->engine, &plan, err, errlen) ||
        sim_plan_eval(plan, &res->ndf, f, NULL, err, errlen))
        goto out;
    for (int k = 0; k < np; k++) {
        sim_ndf_spec up = res->ndf, down = res->ndf;
        double h = k == 0 ? 1e-4 * res->ndf.width : 1e-3;
        if (k == 0)
            up.width += h, down.width -= h;
        else
            up.node_logmul[k - 1] += h, down.node_logmul[k - 1] -= h;
        if (sim_plan_eval(plan, &up, fp, NULL, err, errlen) || sim_plan_eval(plan, &down, fm, NULL, err, errlen))
            goto out;
        for (size_t i = 0; i < m; i++)
            J[i * (size_t)np + (size_t)k] = (fp[i] - fm[i]) / (2 * h);
    }
    rc = 0;
out:
    sim_plan_free(plan);
    free(fp);
    return rc;
}

/* std^2 = a + b value^2 fitted to the stored points (weights 1/std^4:
 * every point counts alike), so that a candidate's noise is had from
 * its predicted value; a or b that comes out negative is dropped. */
static void noise_model(const fit_obs *obs, size_t n, double *a, double *b)
{
    double s00 = 0, s01 = 0, s11 = 0, r0 = 0, r1 = 0;
    for (size_t i = 0; i < n; i++) {
        double s2 = obs[i].std * obs[i].std, w = 1 / (s2 * s2), v2 = obs[i].value * obs[i].value;
        s00 += w, s01 += w * v2, s11 += w * v2 * v2, r0 += w * s2, r1 += w * s2 * v2;
    }
    double det = s00 * s11 - s01 * s01;
    *a = det > 0 ? (r0 * s11 - r1 * s01) / det : r0 / s00;
    *b = det > 0 ? (s00 * r1 - s01 * r0) / det : 0;
    if (*a < 0 || *b < 0) {
        int keep_a = *b < 0;
        *a = keep_a ? r0 / s00 : 0;
        *b = keep_a ? 0 : r1 / s11;
    }
}

/* C = s2 (J^T W J)^-1 over the stored points. 0, or -1 singular. */
static int covariance(const double *J, const fit_obs *obs, size_t n, int np, double s2, double *C)
{
    gsl_matrix *F = gsl_matrix_calloc((size_t)np, (size_t)np);
    if (!F)
        return -1;
    for (size_t i = 0; i < n; i++)
        for (int k = 0; k < np; k++)
            for (int l = 0; l < np; l++)
                *gsl_matrix_ptr(F, (size_t)k, (size_t)l) +=
                    J[i * (size_t)np + (size_t)k] * J[i * (size_t)np + (size_t)l] / (obs[i].std * obs[i].std);
    gsl_error_handler_t *old = gsl_set_error_handler_off();
    int rc = gsl_linalg_cholesky_decomp1(F) || gsl_linalg_cholesky_invert(F);
    gsl_set_error_handler(old);
    for (int k = 0; k < np && !rc; k++)
        for (int l = 0; l < np; l++)
            C[k * np + l] = s2 * gsl_matrix_get(F, (size_t)k, (size_t)l);
    gsl_matrix_free(F);
    return rc ? -1 : 0;
}

/* How many parameters C leaves above the target (relative variance t2). */
static int above(const double *C, int np, const double *scale, double t2)
{
    int n = 0;
    for (int k = 0; k < np; k++)
        n += C[k * np + k] / (scale[k] * scale[k]) > t2;
    return n;
}

/* C in the fit's own terms: scaled so that its worst relative variance
 * is the fit's (the fit's Jacobian is analytic in its own variables, C's
 * is by differences), so that "the target is met" means the same to the
 * choice as to the stop. */
static double calibrate(const fit_result *res, int np, const double *scale, double *C)
{
    double fit_scale[NP_MAX], ratio = 0;
    target_params(res, fit_scale);
    for (int k = 0; k < np; k++) {
        double mine = C[k * np + k] / (scale[k] * scale[k]), theirs = res->params[k].std / fit_scale[k];
        if (mine > 0 && isfinite(theirs) && theirs * theirs / mine > ratio)
            ratio = theirs * theirs / mine;
    }
    for (int k = 0; ratio > 0 && k < np * np; k++)
        C[k] *= ratio;
    return ratio > 0 ? ratio : 1;
}

typedef struct {
    const gd_config *c;
    const gd_request *r;
    gd_point *cand;    /* the grid's points with readings left */
    unsigned char *left; /* how many readings each may still take */
    size_t n_cand;
    const double *f, *J; /* per candidate */
    double noise_a, noise_b, s2;
    double noise_min; /* the smallest stored std^2: a millionth of it floors sigma^2, against zero only */
    int np;
    double scale[NP_MAX];
} chooser;

/* What reading candidate i would bring under C: the share of its target
 * precision (1 / t2, relative) each parameter gains, capped at the
 * target, summed. Every parameter counts alike however far it has to go:
 * by variance removed, the ones far from it (a hybrid node the coarse
 * pass barely saw) drew the cheap points that inform them, and the last
 * parameter to reach it (node@0, whose points are few) came last, with
 * 2.7 times the points (the bench's bump). C j into cj, its denominator
 * into den. */
static double progress(const chooser *ch, const double *C, double t2, size_t i, double *cj, double *den)
{
    int np = ch->np;
    const double *j = ch->J + i * (size_t)np;
    double jcj = 0, gain = 0;
    double sig2 = fmax(1e-6 * ch->noise_min, ch->noise_a + ch->noise_b * ch->f[i] * ch->f[i]);
    for (int k = 0; k < np; k++) {
        cj[k] = 0;
        for (int l = 0; l < np; l++)
            cj[k] += C[k * np + l] * j[l];
        jcj += j[k] * cj[k];
    }
    *den = ch->s2 * sig2 + jcj;
    if (!(*den > 0))
        return 0;
    for (int k = 0; k < np; k++) {
        double s2k = ch->scale[k] * ch->scale[k], v = C[k * np + k] / s2k;
        double v1 = v - cj[k] * cj[k] / *den / s2k;
        gain += (v1 > t2 ? t2 / v1 : 1) - (v > t2 ? t2 / v : 1);
    }
    return gain;
}

/* C as if the reading whose C j and denominator these are was made. */
static void take(double *C, int np, const double *cj, double den)
{
    for (int k = 0; k < np; k++)
        for (int l = 0; l < np; l++)
            C[k * np + l] -= cj[k] * cj[l] / den;
}

/* Greedy round from position at: up to room points within seconds_left,
 * each the best progress per second, C updated as if each was read.
 * Returns how many (into out), or (size_t)-1 when out of memory. */
static size_t choose(chooser *ch, double *C, const gd_point *at, size_t room, double seconds_left, double t2,
                     gd_point *out)
{
    unsigned char *taken = calloc(ch->n_cand ? ch->n_cand : 1, 1); /* readings chosen this round */
    if (!taken)
        return (size_t)-1;
    size_t n = 0;
    int np = ch->np;
    double target = t2;
    while (n < room) {
        /* once C meets the target the round ends, but not before a few
         * points (ranked toward a tighter target meanwhile): the fit's std
         * moves with the noise, and each round costs a fit */
        if (above(C, np, ch->scale, target) == 0 && n >= GD_ADAPTIVE_MIN_ROUND)
            break;
        while (above(C, np, ch->scale, t2) == 0) {
            if (!(t2 > 0))
                goto done;
            t2 /= 4;
        }
        double best_score = 0, best_gain = 0, best_cj[NP_MAX], best_den = 0, best_s = 0;
        size_t best = ch->n_cand;
        for (size_t i = 0; i < ch->n_cand; i++) {
            if (taken[i] >= ch->left[i])
                continue;
            double cj[NP_MAX], den, gain = progress(ch, C, t2, i, cj, &den);
            double secs = gd_point_seconds(ch->c, ch->r, at, &ch->cand[i]);
            if (!(gain > 0) || secs > seconds_left)
                continue;
            if (gain / secs > best_score) {
                best = i, best_score = gain / secs, best_gain = gain, best_den = den, best_s = secs;
                memcpy(best_cj, cj, sizeof cj);
            }
        }
        if (best == ch->n_cand || best_gain < 1e-9)
            break;
        take(C, np, best_cj, best_den);
        taken[best]++;
        out[n] = ch->cand[best];
        out[n].why = GD_WHY_ADAPTIVE;
        out[n].gain = best_gain;
        at = &ch->cand[best];
        seconds_left -= best_s;
        n++;
    }
done:
    free(taken);
    return n;
}

typedef struct {
    double from;  /* |incidence - the stages' incidence| */
    size_t k;     /* its place in the greedy order: readings of one place keep it (not libc's qsort) */
    gd_point p;
} sweep_item;

static int by_sweep(const void *pa, const void *pb)
{
    const sweep_item *a = pa, *b = pb;
    if (a->p.ti_deg != b->p.ti_deg)
        return a->from != b->from ? (a->from > b->from) - (a->from < b->from)
                                  : (a->p.ti_deg > b->p.ti_deg) - (a->p.ti_deg < b->p.ti_deg);
    if (a->p.arm_deg != b->p.arm_deg)
        return (a->p.arm_deg > b->p.arm_deg) - (a->p.arm_deg < b->p.arm_deg);
    return (a->k > b->k) - (a->k < b->k);
}

/* A round's points in sweeps: the incidences nearest the stages' first,
 * and at each the arm sweeping from its nearer end, unless that takes
 * longer than the time left, within which the greedy order was chosen. */
static void order_round(const step_ctx *x, gd_point *pts, size_t n)
{
    sweep_item items[GD_ADAPTIVE_ROUND];
    gd_point sweep[GD_ADAPTIVE_ROUND];
    double ti = x->at ? x->at->ti_deg : 0, arm = x->at ? x->at->arm_deg : 0;
    if (n > GD_ADAPTIVE_ROUND)
        return;
    for (size_t i = 0; i < n; i++)
        items[i] = (sweep_item){fabs(pts[i].ti_deg - ti), i, pts[i]};
    qsort(items, n, sizeof *items, by_sweep);
    for (size_t i = 0; i < n; i++)
        sweep[i] = items[i].p;
    for (size_t i = 0; i < n;) { /* each incidence's run: up or down, whichever end is nearer */
        size_t j = i;
        while (j < n && sweep[j].ti_deg == sweep[i].ti_deg)
            j++;
        if (fabs(sweep[j - 1].arm_deg - arm) < fabs(sweep[i].arm_deg - arm))
            for (size_t a = i, b = j - 1; a < b; a++, b--) {
                gd_point t = sweep[a];
                sweep[a] = sweep[b];
                sweep[b] = t;
            }
        arm = sweep[j - 1].arm_deg;
        i = j;
    }
    /* the greedy order fitted the time left; the sweep must too */
    if (path_seconds(x->c, x->r, x->at, sweep, n) <= x->seconds_left)
        memcpy(pts, sweep, n * sizeof *pts);
}

/* The choice's candidates: every angle of the near step, each with the
 * readings it may still take (left, up to GD_ADAPTIVE_READS with those
 * planned); or, for the fallback (near_only, left NULL), the fixed grid's
 * points near the lobes not yet planned. */
static int candidates(const step_ctx *x, int near_only, gd_point **out, unsigned char **left, size_t *n, char *err,
                      size_t errlen)
{
    const gd_request *r = x->r;
    gd_plan grid;
    gd_request fine = *r;
    *out = NULL;
    *n = 0;
    /* the choice may take any angle of the near step, the wings too (where a
     * width is best told under relative noise); the fallback is the grid's */
    for (int s = 0; s < 2 && !near_only; s++)
        fine.grid[s].far_step_deg = fine.grid[s].near_step_deg;
    if (gd_plan_grid(&fine, x->arm_min, x->arm_max, x->blind, &grid, err, errlen))
        return -1;
    if (left && !(*left = malloc(grid.n ? grid.n : 1))) {
        gd_plan_free(&grid);
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    for (size_t i = 0; i < grid.n; i++) {
        const gd_point *q = &grid.pts[i];
        int have = readings_of(x->plan, q);
        if (near_only ? have == 0 && fabs(q->ts_deg - q->ti_deg) <= r->grid[q->side].near_width_deg + 1e-9
                      : have < GD_ADAPTIVE_READS) {
            if (left)
                (*left)[*n] = (unsigned char)(GD_ADAPTIVE_READS - have);
            grid.pts[(*n)++] = *q;
        }
    }
    *out = grid.pts; /* the grid's own array, its first *n the candidates */
    return 0;
}

static void stop(gd_adaptive_step *out, const char *reason)
{
    out->stop = 1;
    snprintf(out->reason, sizeof out->reason, "%s", reason);
}

/* How many points the target needs at 1/sqrt(N) from the worst
 * parameter now (its fit on n_fit points), within the caps. */
static void predict(const gd_adaptive *a, size_t n_fit, size_t n_plan, double seconds, gd_adaptive_step *out)
{
    double t = a->target_rel_std, w = out->worst_rel_std;
    double need = isfinite(w) ? ceil((double)n_fit * (w / t) * (w / t)) : (double)a->max_points;
    double per_point = n_plan ? seconds / (double)n_plan : 0;
    double by_time = per_point > 0 ? floor(a->max_minutes * 60 / per_point) : (double)a->max_points;
    const char *cap = "";
    double total = need;
    if (total > (double)a->max_points)
        total = (double)a->max_points, cap = ", capped by max_points";
    if (total > by_time)
        total = by_time, cap = ", capped by max_minutes";
    if (total < (double)n_plan)
        total = (double)n_plan;
    out->predicted_total = (long)total;
    snprintf(out->basis, sizeof out->basis,
             "1/sqrt(N): %s's relative std %.3g on %zu points reaches %.3g at about %.3g points%s; %.3g s per point "
             "so far",
             out->worst, w, n_fit, t, need, cap, per_point);
}

static int fell_back(const gd_plan *plan)
{
    for (size_t i = 0; i < plan->n; i++)
        if (plan->pts[i].why == GD_WHY_FALLBACK)
            return 1;
    return 0;
}

/* The fallback round: the fixed grid near each lobe, not yet planned. */
static int fallback(const step_ctx *x, const char *why, gd_adaptive_step *out, char *err, size_t errlen)
{
    out->fallback = out->warning = 1;
    if (candidates(x, 1, &out->pts, NULL, &out->n, err, errlen))
        return -1;
    /* within the caps: no more points than max_points, no longer than max_minutes */
    const gd_adaptive *a = &x->r->adaptive;
    double left = x->seconds_left;
    size_t keep = 0, room = a->max_points > (long)x->plan->n ? (size_t)(a->max_points - (long)x->plan->n) : 0;
    for (const gd_point *at = x->at; keep < out->n && keep < room; keep++) {
        left -= gd_point_seconds(x->c, x->r, at, &out->pts[keep]);
        if (left < 0)
            break;
        at = &out->pts[keep];
    }
    out->n = keep;
    int round = gd_plan_rounds(x->plan) + 1;
    for (size_t i = 0; i < out->n; i++)
        out->pts[i].why = GD_WHY_FALLBACK, out->pts[i].round = round;
    snprintf(out->reason, sizeof out->reason, "fallback: %.160s; measuring the fixed grid near each lobe (%zu points)",
             why, out->n);
    if (out->n == 0) {
        free(out->pts);
        out->pts = NULL;
        char msg[GD_TEXT];
        snprintf(msg, sizeof msg, "fallback: %.160s; no grid point near a lobe is left within the caps", why);
        stop(out, msg);
    }
    return 0;
}

/* The fit of the stored points: 0 fitted (maybe FAILED), 1 cancelled,
 * 2 the fit refused the points (why says so). */
static int fit_stored(const step_ctx *x, const fit_obs *obs, size_t n, const atomic_int *cancel, fit_obs **used,
                      gd_adaptive_step *out, char *why, size_t whylen)
{
    *used = malloc((n ? n : 1) * sizeof **used);
    if (!*used) {
        snprintf(why, whylen, "out of memory");
        return -1;
    }
    memcpy(*used, obs, n * sizeof *obs);
    out->n_used = n;
    fit_obs_apply_reading_rule(*used, &out->n_used);
    fit_opts o;
    gd_fit_options(x->c, NULL, NULL, &o); /* the engine check too: its step, when the default's error is
                                            * more than the data's std allow, keeps the scan from following
                                            * the engine's bias */
    o.step_only = 1; /* a stepped round's x4 check would be most of its time (gauss 1: 7 s) */
    o.cancel = cancel;
    if (fit_run(&x->scene, *used, out->n_used, &o, &out->fit, why, whylen))
        return cancel && atomic_load(cancel) && !strcmp(why, "cancelled") ? 1 : !strcmp(why, "out of memory") ? -1 : 2;
    out->have_fit = 1;
    return 0;
}

static double max_gain(const gd_point *p, size_t n)
{
    double g = 0;
    for (size_t i = 0; i < n; i++)
        g = fmax(g, p[i].gain);
    return g;
}

/* The next round: the candidates ranked by expected gain per second. */
static int next_points(const step_ctx *x, const fit_obs *used, gd_adaptive_step *out, char *err, size_t errlen)
{
    const gd_adaptive *a = &x->r->adaptive;
    chooser ch = {.c = x->c, .r = x->r, .s2 = out->fit.rms * out->fit.rms};
    ch.np = target_params(&out->fit, ch.scale);
    ch.scale[0] = out->fit.ndf.width; /* J's units (the fit shows an angle in degrees) */
    if (candidates(x, 0, &ch.cand, &ch.left, &ch.n_cand, err, errlen))
        return -1;
    if (ch.n_cand == 0) {
        free(ch.cand);
        free(ch.left);
        char msg[GD_TEXT];
        snprintf(msg, sizeof msg, "grid exhausted: every point of the grid has %d readings planned", GD_ADAPTIVE_READS);
        stop(out, msg);
        return 0;
    }
    size_t pend = x->plan->n - x->measured, m = out->n_used + ch.n_cand + pend, np = (size_t)ch.np;
    sim_point *pts = malloc(m * sizeof *pts);
    double *f = malloc(m * sizeof *f), *J = malloc(m * np * sizeof *J), C[NP_MAX * NP_MAX];
    out->pts = malloc(GD_ADAPTIVE_ROUND * sizeof *out->pts);
    int rc = -1;
    if (!pts || !f || !J || !out->pts) {
        snprintf(err, errlen, "out of memory");
        goto out;
    }
    for (size_t i = 0; i < out->n_used; i++)
        pts[i] = used[i].p;
    for (size_t i = 0; i < ch.n_cand; i++)
        pts[out->n_used + i] = sim_of(&ch.cand[i]);
    for (size_t i = 0; i < pend; i++)
        pts[out->n_used + ch.n_cand + i] = sim_of(&x->plan->pts[x->measured + i]);
    if (sensitivities(&x->scene, &out->fit, ch.np, pts, m, f, J, err, errlen))
        goto out;
    noise_model(used, out->n_used, &ch.noise_a, &ch.noise_b);
    ch.noise_min = INFINITY;
    for (size_t i = 0; i < out->n_used; i++)
        ch.noise_min = fmin(ch.noise_min, used[i].std * used[i].std);
    if (covariance(J, used, out->n_used, ch.np, ch.s2, C)) {
        free(out->pts);
        out->pts = NULL;
        rc = fallback(x, "the fitted parameters' covariance is singular", out, err, errlen);
        goto out;
    }
    ch.s2 *= calibrate(&out->fit, ch.np, ch.scale, C); /* a new reading's weight in the same terms */
    ch.f = f + out->n_used;
    ch.J = J + out->n_used * np;
    double t2 = a->target_rel_std * a->target_rel_std;
    /* the round being measured, as if read (its f and J after the
     * candidates'); if that meets the target, the next step is decided on
     * its readings, not chosen ahead */
    for (size_t i = 0; i < pend; i++) {
        double cj[NP_MAX], den;
        progress(&ch, C, t2, ch.n_cand + i, cj, &den);
        if (den > 0)
            take(C, ch.np, cj, den);
    }
    if (pend && above(C, ch.np, ch.scale, t2) == 0) {
        out->pending = 1;
        snprintf(out->reason, sizeof out->reason,
                 "round %d is expected to meet the target: the next step waits for its readings",
                 gd_plan_rounds(x->plan));
        rc = 0;
        goto out;
    }
    size_t room = (size_t)(a->max_points - (long)x->plan->n); /* the caller saw plan->n < max_points */
    room = room < GD_ADAPTIVE_ROUND ? room : GD_ADAPTIVE_ROUND;
    out->n = choose(&ch, C, x->at, room, x->seconds_left, t2, out->pts);
    if (out->n == (size_t)-1) {
        out->n = 0;
        snprintf(err, errlen, "out of memory");
        goto out;
    }
    order_round(x, out->pts, out->n);
    int round = gd_plan_rounds(x->plan) + 1;
    for (size_t i = 0; i < out->n; i++)
        out->pts[i].round = round;
    if (out->n == 0) {
        double cheapest = INFINITY;
        for (size_t i = 0; i < ch.n_cand; i++)
            cheapest = fmin(cheapest, gd_point_seconds(x->c, x->r, x->at, &ch.cand[i]));
        char msg[GD_TEXT];
        if (cheapest > x->seconds_left)
            snprintf(msg, sizeof msg,
                     "cap reached: max_minutes %g (no point fits in the time left; worst relative std: %s, %.3g)",
                     a->max_minutes, out->worst, out->worst_rel_std);
        else
            snprintf(msg, sizeof msg,
                     "no grid point left that reduces the parameters' variance (worst relative std: %s, %.3g)",
                     out->worst, out->worst_rel_std);
        stop(out, msg);
    } else
        snprintf(out->reason, sizeof out->reason,
                 "round %d: %zu points, each expected to bring the parameters up to %.3g of the way to the target",
                 round, out->n, max_gain(out->pts, out->n));
    rc = 0;
out:
    if (out->n == 0) {
        free(out->pts);
        out->pts = NULL;
    }
    free(ch.cand);
    free(ch.left);
    free(pts);
    free(f);
    free(J);
    return rc;
}

int gd_adaptive_next(const gd_config *c, const gd_request *r, const gd_plan *plan, size_t measured, const fit_obs *obs,
                     size_t n, double arm_min, double arm_max, double blind, const atomic_int *cancel,
                     gd_adaptive_step *out, char *err, size_t errlen)
{
    memset(out, 0, sizeof *out);
    out->worst_rel_std = NAN;
    const gd_adaptive *a = &r->adaptive;
    step_ctx x = {.c = c, .r = r, .plan = plan, .arm_min = arm_min, .arm_max = arm_max, .blind = blind,
                  .at = plan->n ? &plan->pts[plan->n - 1] : NULL,
                  .measured = measured < plan->n ? measured : plan->n};
    x.seconds = gd_plan_seconds(c, r, plan->pts, plan->n);
    x.seconds_left = a->max_minutes * 60 - x.seconds;
    gd_fit_scene(c, r, &x.scene);
    out->minutes = x.seconds / 60;
    fit_obs *used = NULL;
    char why[GD_TEXT], msg[GD_TEXT];
    int rc = fit_stored(&x, obs, n, cancel, &used, out, why, sizeof why);
    if (rc == 1 || rc < 0) {
        free(used);
        gd_adaptive_step_free(out);
        if (rc < 0)
            snprintf(err, errlen, "%s", why);
        return rc < 0 ? -1 : 1;
    }
    int failed = rc == 2 || out->fit.status == FIT_FAILED;
    if (!failed && x.measured < plan->n && out->fit.hybrid_nodes > 0) {
        /* nodes come and go with the readings (2, 4, 8 as the bump's
         * rounds come in): chosen ahead on the fit before, the bump took
         * 297 points against 261; the step waits, whatever it would be */
        out->pending = 1;
        snprintf(out->reason, sizeof out->reason,
                 "a model with nodes chooses on every reading: the next step waits for round %d's",
                 gd_plan_rounds(plan));
        free(used);
        return 0;
    }
    out->fallback = fell_back(plan);
    if (out->fallback && (failed || out->fit.rms > GD_ADAPTIVE_FALLBACK_RMS)) {
        /* the fixed grid near the lobes did not help: no model steers; it
         * did help (nodes found, say): the choice goes on */
        char what[160];
        if (failed)
            snprintf(what, sizeof what, "%.150s", rc == 2 ? why : out->fit.message);
        else {
            worst_param(&out->fit, out);
            snprintf(what, sizeof what, "%s, rms %.3g > %g", out->fit.model, out->fit.rms, GD_ADAPTIVE_FALLBACK_RMS);
        }
        snprintf(msg, sizeof msg,
                 "fallback: the fixed grid near each lobe is measured and the model still does not describe the "
                 "data (%.140s)",
                 what);
        stop(out, msg);
        out->warning = 1;
        rc = 0;
        goto done;
    }
    if (failed) {
        snprintf(msg, sizeof msg, "no fit of the stored points (%.130s)", rc == 2 ? why : out->fit.message);
        rc = fallback(&x, msg, out, err, errlen);
        goto done;
    }
    worst_param(&out->fit, out);
    predict(a, x.measured, plan->n, x.seconds, out);
    if (out->fit.rms > GD_ADAPTIVE_FALLBACK_RMS) {
        snprintf(msg, sizeof msg, "the model does not describe the data (%s, rms %.3g > %g)", out->fit.model,
                 out->fit.rms, GD_ADAPTIVE_FALLBACK_RMS);
        rc = fallback(&x, msg, out, err, errlen);
        goto done;
    }
    rc = 0;
    if (out->worst_rel_std <= a->target_rel_std) {
        snprintf(msg, sizeof msg, "target met: every parameter's relative std is at most %g (worst: %s, %.3g)",
                 a->target_rel_std, out->worst, out->worst_rel_std);
        stop(out, msg);
    } else if ((long)plan->n >= a->max_points) {
        snprintf(msg, sizeof msg, "cap reached: max_points %ld (worst relative std: %s, %.3g)", a->max_points,
                 out->worst, out->worst_rel_std);
        stop(out, msg);
    } else if (out->minutes >= a->max_minutes) {
        snprintf(msg, sizeof msg, "cap reached: max_minutes %g (worst relative std: %s, %.3g)", a->max_minutes,
                 out->worst, out->worst_rel_std);
        stop(out, msg);
    } else
        rc = next_points(&x, used, out, err, errlen);
done:
    free(used);
    if (rc)
        gd_adaptive_step_free(out);
    return rc;
}
