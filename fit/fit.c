/* fit.c - the reconstruction procedure of DESIGN.md section 5.
 *
 * Check the data, start each base from the measured lobe width, fit it at a
 * resolution fixed from that start (refitting once if the result asks for a
 * different one), keep the base with the smaller chi2, then, when the
 * residuals in the lobe cores are structured, add hybrid nodes near tilt 0
 * (2, 4, 8, each start from the last table) while the BIC falls by more
 * than 2. */
#include <gsl/gsl_errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "family.h"
#include "hybrid.h"
#include "lsq.h"

#define DEG (M_PI / 180.0)
#define RUNS_Z_STRUCTURED (-3.0)
#define POOR_RMS 3.0 /* rms of std-normalised residuals beyond which a fit is poor */
#define BIC_GAIN 2.0 /* Kass and Raftery's "positive evidence" */
#define FIRST_ORDER_ITER 20 /* the start's refinement: it converges in 6 to 8 */

/* One fitted model. */
typedef struct {
    fit_model m;
    double x[FIT_PARAM_MAX];
    fit_lsq_out out;
    sim_fast_opts fast;
    int ok;
} candidate;

const char *fit_status_name(fit_status s)
{
    static const char *names[] = {"converged", "stopped at a bound", "iteration limit", "failed"};
    return s >= FIT_CONVERGED && s <= FIT_FAILED ? names[s] : "unknown";
}

const char *fit_family_name(sim_ndf_family f)
{
    const sim_family *fam = sim_family_of(f);
    return fam ? fam->name : "unknown";
}

void fit_result_free(fit_result *res)
{
    free(res->sim);
    memset(res, 0, sizeof *res);
}

static int check_obs(const fit_obs *obs, size_t n, char *err, size_t errlen)
{
    if (n < 3) {
        snprintf(err, errlen, "need at least 3 measured points, got %zu", n);
        return -1;
    }
    for (size_t i = 0; i < n; i++) {
        const fit_obs *o = &obs[i];
        if (!(o->p.theta_i >= 0 && o->p.theta_i < 0.5 * M_PI) || !(fabs(o->p.theta_s) < 0.5 * M_PI) ||
            !isfinite(o->p.phi)) {
            snprintf(err, errlen, "point %zu: angles out of range", i + 1);
            return -1;
        }
        if (!(o->value >= 0 && isfinite(o->value)) || !(o->std >= 0 && isfinite(o->std))) {
            snprintf(err, errlen, "point %zu: bsdf and std must be finite and >= 0", i + 1);
            return -1;
        }
    }
    return 0;
}

/* Scales that best match the data at x (least squares per incidence). */
static int start_scales(fit_problem *p, candidate *c)
{
    if (c->m.n_scales == 0)
        return 0;
    double *r = malloc(sizeof(double) * 2 * p->n);
    if (!r)
        return fit_problem_oom(p);
    double *sim = r + p->n;
    int first = c->m.np - c->m.n_scales;
    for (int j = first; j < c->m.np; j++)
        c->x[j] = 0.0;
    if (fit_residuals(p, &c->m, c->x, r, sim)) {
        free(r);
        return -1;
    }
    double num[FIT_CURVE_MAX] = {0}, den[FIT_CURVE_MAX] = {0};
    for (size_t k = 0; k < p->n; k++) {
        int si = fit_model_scale_index(&c->m, p->pts[k].theta_i);
        double w = 1.0 / (p->sig[k] * p->sig[k]);
        num[si] += w * sim[k] * p->meas[k];
        den[si] += w * sim[k] * sim[k];
    }
    for (int k = 0; k < c->m.n_scales; k++)
        c->x[first + k] = num[k] > 0 && den[k] > 0 ? log(num[k] / den[k]) : 0.0;
    free(r);
    return 0;
}

/* Fit c from where it stands on a plan at resolution res built for its
 * density (scales first when start); refit once on a new plan when the
 * result has moved out of the first plan's reach (a width the plan's
 * quadratures were not adapted to): within a run the model is one smooth
 * function. */
static int run_candidate(fit_problem *p, const fit_opts *o, const sim_fast_opts *res, int start, candidate *c)
{
    int max_iter = o->max_iter > 0 ? o->max_iter : 60;
    sim_ndf_spec spec;
    fit_model_apply(&c->m, c->x, &spec, NULL);
    for (int pass = 0; pass < 2; pass++) {
        sim_scene s = p->scene;
        s.ndf = spec;
        const sim_plan *plan = fit_problem_plan(p, &spec, res);
        if (!plan)
            return -1;
        c->fast = sim_fast_resolve(&s, res);
        p->plan = plan;
        int rc = (pass == 0 && start && start_scales(p, c)) || fit_lsq(p, &c->m, c->x, max_iter, &c->out);
        p->plan = NULL;
        fit_model_apply(&c->m, c->x, &spec, NULL);
        int suits = sim_plan_suits(plan, &spec);
        if (rc)
            return -1;
        if (suits)
            break;
    }
    c->ok = 1;
    return 0;
}

/* The start: the misfit at widths from a sixteenth to sixteen times the
 * first guess, on one plan of the first scattering alone (closed forms:
 * any width, a millisecond each; it has the lobe's shape, which is what
 * picks the basin, and the multiply scattered rest is a broad background).
 * The misfit is measured in log residuals, whatever the fit uses: with
 * relative errors a far too narrow lobe costs a bounded amount per point
 * and a too wide one an unbounded amount, so linear chi2 has a false basin
 * at small widths, while log ratios treat both alike. */
static int scan_start(fit_problem *p, candidate *c, double width)
{
    static const double factor[] = {1.0, 1.0 / 16, 0.125, 0.25, 0.5, 2.0, 4.0, 8.0, 16.0};
    const sim_plan *plan = fit_problem_first_plan(p);
    if (!plan)
        return -1;
    double *r = malloc(sizeof(double) * p->n), best = INFINITY, bw = width;
    if (!r)
        return fit_problem_oom(p);
    fit_residual kept = p->residual;
    p->residual = FIT_RESID_LOG;
    p->plan = plan;
    for (size_t k = 0; k < sizeof factor / sizeof factor[0]; k++) {
        sim_ndf_spec spec;
        fit_model_start(&c->m, width * factor[k], 0.0, c->x);
        fit_model_apply(&c->m, c->x, &spec, NULL);
        if (start_scales(p, c) || fit_residuals(p, &c->m, c->x, r, NULL))
            continue; /* a width the engine cannot do: not a start */
        double chi2 = 0.0;
        for (size_t i = 0; i < p->n; i++)
            chi2 += r[i] * r[i];
        if (chi2 < best) {
            best = chi2;
            bw = spec.width;
        }
    }
    free(r);
    p->plan = NULL;
    p->failed = 0;
    p->residual = kept;
    fit_model_start(&c->m, bw, 0.0, c->x);
    return 0;
}

/* The start refined by a least-squares fit of the first scattering alone
 * (on scan_start's plan, the fit's own residuals): its optimum lies 2 to
 * 14 % below the full engine's (measured: cauchy 6 -> 5.2, gauss 10 ->
 * 9.8, beckmann 0.15 -> 0.148, ggx 0.1 -> 0.095), so the plan built for it
 * is the one the fit ends on (a plan serves wider densities up to 25 %;
 * scan_start's factor-2 grid alone was up to 1.8 times off: a second
 * plan) and the full engine's run is short. Returns its chi2; NAN when it
 * failed, and c keeps scan_start's start. */
static double first_order_start(fit_problem *p, const fit_opts *o, candidate *c)
{
    const sim_plan *plan = fit_problem_first_plan(p);
    if (!plan)
        return NAN;
    double x[FIT_PARAM_MAX], chi2 = NAN;
    memcpy(x, c->x, sizeof x);
    p->plan = plan;
    fit_lsq_out out;
    int max_iter = o->max_iter > 0 && o->max_iter < FIRST_ORDER_ITER ? o->max_iter : FIRST_ORDER_ITER;
    if (start_scales(p, c) == 0 && fit_lsq(p, &c->m, c->x, max_iter, &out) == 0 && !fit_cancelled(p))
        chi2 = out.chi2;
    else
        memcpy(c->x, x, sizeof x);
    p->plan = NULL;
    p->failed = 0;
    return chi2;
}

/* Family f's start (scan_start, then first_order_start) in c; *first gets
 * the first-order fit's chi2 (NAN when it failed). */
static int start_base(fit_problem *p, const fit_opts *o, sim_ndf_family f, const double *incid, int n_incid,
                      const fit_obs *obs, size_t n, candidate *c, double *first)
{
    memset(c, 0, sizeof *c);
    double width = o->start_width;
    if (!(width > 0) && o->warm && o->warm->family == f && o->warm->width > 0)
        width = o->warm->width;
    if (!(width > 0) && fit_guess_width(&p->scene, obs, n, f, &width, p->err, sizeof p->err))
        return -1;
    fit_model_init(&c->m, f, o->theta0, 0, 0.0, o->scale, incid, n_incid);
    if (scan_start(p, c, width))
        return -1;
    *first = first_order_start(p, o, c);
    return 0;
}

/* The lobe cores: points at or above a tenth of their curve's peak, away
 * from a rough-back plate's delta; and where each curve starts. */
static void lobe_cores(const fit_problem *p, int *core, int *newcurve)
{
    const sim_scene *s = &p->scene;
    double reach = s->detector + s->divergence + 1e-9;
    for (size_t k = 0; k < p->n; k++) {
        const sim_point *q = &p->pts[k];
        int delta = s->rough == SIM_ROUGH_BACK && q->side == SIM_SIDE_R && fabs(q->theta_s - q->theta_i) <= reach;
        core[k] = !delta && p->meas[k] >= 0.1 * p->peak[k];
        newcurve[k] = k == 0 || q->side != p->pts[k - 1].side || q->theta_i != p->pts[k - 1].theta_i;
    }
}

/* Table span: the base's tilt scale, where a near-specular excess lives;
 * the nodes sit evenly below it. */
static double node_span(const candidate *base)
{
    sim_ndf_spec spec;
    fit_model_apply(&base->m, base->x, &spec, NULL);
    return fmin(sim_ndf_tilt_scale(&spec), 80.0 * DEG);
}

/* base's table (all multipliers 1 without one) at tilt t, as its density
 * has it: a larger table started there is the smaller one's curve
 * sampled at more nodes, so it starts where the smaller one ended. */
static double table_at(const candidate *base, double t)
{
    sim_ndf_spec spec;
    fit_model_apply(&base->m, base->x, &spec, NULL);
    return sim_ndf_logmul(&spec, t);
}

/* base refitted with K free nodes, starting from base's own table. */
static int with_nodes(fit_problem *p, const fit_opts *o, const candidate *base, int K, candidate *c)
{
    *c = *base;
    c->ok = 0;
    c->m.n_nodes = K;
    /* the span comes from the pure base: a table's own narrowness must
     * not shrink the next one */
    c->m.span = base->m.n_nodes ? base->m.span : node_span(base);
    c->m.np = 1 + c->m.theta0 + K + c->m.n_scales;
    int nb = 1 + base->m.theta0;
    for (int k = 0; k < K; k++) {
        c->x[nb + k] = fit_model_node_x(table_at(base, c->m.span * k / K));
    }
    for (int k = 0; k < base->m.n_scales; k++)
        c->x[nb + K + k] = base->x[nb + base->m.n_nodes + k];
    return run_candidate(p, o, &o->fast, 0, c);
}

/* The kept plan that suits candidate c's density. */
static const sim_plan *plan_of(fit_problem *p, const candidate *c)
{
    sim_ndf_spec spec;
    fit_model_apply(&c->m, c->x, &spec, NULL);
    return fit_problem_plan(p, &spec, &p->fast);
}

/* Hybrid refinement from the best base: returns the model to keep in *best. */
static void note_table(fit_result *res, const fit_problem *p, const candidate *c, int kept)
{
    if (res->n_tables == FIT_TRIED_MAX)
        return;
    fit_tried *t = &res->tables[res->n_tables++];
    *t = (fit_tried){.nodes = c->m.n_nodes, .ok = 1, .chi2 = c->out.chi2, .bic = fit_bic(c->out.chi2, p->n, c->m.np),
                     .kept = kept, .first_chi2 = NAN};
    snprintf(t->model, sizeof t->model, "%s", fit_family_name(c->m.family));
}

/* Hybrid refinement from the best base: the kept model in *best; every
 * step in res (tables, runs_z) and in words in res->hybrid_reason. Each
 * larger table starts from the last kept one's solution, so its chi2 can
 * only go down from there. */
static int refine(fit_problem *p, const fit_opts *o, candidate *best, fit_result *res)
{
    char *reason = res->hybrid_reason;
    size_t rlen = sizeof res->hybrid_reason;
    res->runs_z = NAN;
    if (o->hybrid == 0) {
        snprintf(reason, rlen, "hybrid refinement off");
        return 0;
    }
    double *r = malloc(sizeof(double) * p->n);
    int *core = malloc(sizeof(int) * 2 * p->n);
    if (!r || !core)
        fit_problem_oom(p);
    if (!r || !core || !(p->plan = plan_of(p, best)) || fit_residuals(p, &best->m, best->x, r, NULL)) {
        free(r);
        free(core);
        return -1;
    }
    lobe_cores(p, core, core + p->n);
    double z = fit_runs_z(r, core, core + p->n, p->n);
    free(r);
    free(core);
    res->runs_z = z;
    note_table(res, p, best, 1);
    if (o->hybrid > 0) {
        candidate c;
        if (with_nodes(p, o, best, o->hybrid, &c))
            return -1;
        res->tables[0].kept = 0;
        *best = c;
        note_table(res, p, best, 1);
        snprintf(reason, rlen, "%d nodes as asked (runs test in the lobe cores: z = %.2f)", o->hybrid, z);
        return 0;
    }
    /* the runs test sees the lobe cores only, and with a few points there
     * (an adaptive scan's coarse pass: five a curve) misses a bump that
     * leaves the base far off the data; a base that poor is offered nodes
     * too, and the BIC decides as for structure */
    double base_rms = sqrt(best->out.chi2 / (double)p->n);
    int poor = p->all_std && p->residual == FIT_RESID_LINEAR && base_rms > POOR_RMS;
    if (!(z < RUNS_Z_STRUCTURED) && !poor) {
        snprintf(reason, rlen, "residuals in the lobe cores look like noise (runs test z = %.2f >= %.0f): no nodes",
                 z, RUNS_Z_STRUCTURED);
        return 0;
    }
    static const int steps[] = {2, 4, 8};
    double bic = fit_bic(best->out.chi2, p->n, best->m.np);
    int len = z < RUNS_Z_STRUCTURED
                  ? snprintf(reason, rlen, "runs test z = %.2f: structured; BIC %.1f with no nodes", z, bic)
                  : snprintf(reason, rlen, "runs test z = %.2f, but rms %.3g > %g without nodes; BIC %.1f", z,
                             base_rms, POOR_RMS, bic);
    for (size_t s = 0; s < sizeof steps / sizeof steps[0]; s++) {
        candidate c;
        if (with_nodes(p, o, best, steps[s], &c))
            return -1;
        double b = fit_bic(c.out.chi2, p->n, c.m.np);
        int keep = b < bic - BIC_GAIN;
        note_table(res, p, &c, keep);
        if (len >= 0 && (size_t)len < rlen)
            len += snprintf(reason + len, rlen - (size_t)len, "; %d nodes: BIC %.1f (%s)", steps[s], b,
                            keep ? "kept" : "not worth it, stop");
        if (!keep)
            break;
        for (int k = 0; k + 1 < res->n_tables; k++)
            res->tables[k].kept = 0;
        *best = c;
        bic = b;
    }
    return 0;
}

/* An auto fit at the default resolution weighs every family twice: a
 * coarse pass (x0.5, four times cheaper) from each family's own start, then
 * the default from where the coarse pass ended, for the families within
 * SCREEN_MARGIN of the coarse pass's lowest chi2 only. The coarse engine's
 * error inflates every chi2 alike (gauss data: 50 times at 1 % noise), so
 * it cannot rank close families, but a family 10 times worse there is
 * hopeless (gauss data: cauchy 2800 times, ggx 300 times, the next family
 * 1.7 times). Measured: the auto fit 3.5 -> 1.5 s on the standard scene. */
#define SCREEN_MARGIN 10.0
/* Before that, the first-order starts (first_order_start) already tell
 * the hopeless: the first scattering alone misses a fifth of the light
 * for every family alike, which compresses the families' chi2 ratios but
 * keeps their order. Measured on data of each family (gauss 3 and 10,
 * cauchy 3 and 6, beckmann 0.15, ggx 0.1 deg/alpha, a gauss with a bump):
 * the true family's first-order chi2 was the lowest or within 2 % of it,
 * and every other family's ratio to the lowest was smaller there than
 * after the coarse pass (1.1 -> 84, 3.7 -> 3250, 5.6 -> 15000, 8.3 ->
 * 7700, 10.2 -> 19600, 12.9 -> 90, 52 -> 2800 times). A family 10 times
 * worse at first order is left out before its coarse pass: cauchy on
 * gauss data runs to gamma 1.8 deg, the costliest width, and was 1.2 of
 * the auto fit's 1.6 s. */
#define SCREEN_FIRST 10.0

/* Nothing of the resolution asked for (threads aside): the defaults, which
 * the coarse pass may halve. */
static int default_resolution(const sim_fast_opts *f)
{
    return !f->n_mu && !f->n_phi && !f->n_out && !f->n_tilt && !f->det_rule && !f->beam_rule && !(f->tol > 0) &&
           !f->splat && !f->n_psi && !f->orders && (f->scale == 0.0 || f->scale == 1.0);
}

/* Every family (or the one asked for) fitted from its own start; the
 * lowest BIC is kept (the families have the same parameters, so this is
 * the lowest chi2 unless theta0 is fitted). reason gets every family's
 * chi2 and BIC; why the last failure. */
static void choose_family(fit_problem *p, const fit_opts *o, const double *incid, int n_incid, const fit_obs *obs,
                          size_t n, candidate *best, char *why, fit_result *res)
{
    char *reason = res->model_reason;
    size_t rlen = sizeof res->model_reason;
    static const sim_ndf_family all[] = {SIM_NDF_GAUSS, SIM_NDF_CAUCHY, SIM_NDF_BECKMANN, SIM_NDF_GGX};
    enum { NF = sizeof all / sizeof all[0] };
    sim_ndf_family fams[NF];
    int nf = 0;
    if (o->model == FIT_MODEL_AUTO)
        for (int k = 0; k < NF; k++)
            fams[nf++] = all[k];
    else
        fams[nf++] = (sim_ndf_family)o->model;
    int screen = nf > 1 && default_resolution(&o->fast);
    sim_fast_opts coarse = o->fast;
    if (screen)
        coarse.scale = 0.5;
    double bic[NF] = {0}, chi2[NF] = {0}, first[NF], low = INFINITY, first_low = INFINITY;
    int ok[NF] = {0}, out[NF] = {0}, kept = -1;
    candidate c[NF];
    for (int k = 0; k < nf && !fit_cancelled(p); k++) {
        first[k] = NAN;
        if (start_base(p, o, fams[k], incid, n_incid, obs, n, &c[k], &first[k])) {
            snprintf(why, FIT_ERRLEN, "%s: %.200s", fit_family_name(fams[k]), p->err);
            continue;
        }
        ok[k] = 1;
        first_low = fmin(first_low, first[k]);
    }
    for (int k = 0; k < nf && !fit_cancelled(p); k++) {
        if (!ok[k])
            continue;
        if (screen && first[k] > SCREEN_FIRST * first_low) {
            out[k] = FIT_SCREEN_FIRST;
            chi2[k] = first[k];
            bic[k] = fit_bic(chi2[k], p->n, c[k].m.np);
            continue;
        }
        if (run_candidate(p, o, &coarse, 1, &c[k])) {
            snprintf(why, FIT_ERRLEN, "%s: %.200s", fit_family_name(fams[k]), p->err);
            ok[k] = 0;
            continue;
        }
        chi2[k] = c[k].out.chi2;
        low = fmin(low, chi2[k]);
    }
    for (int k = 0; k < nf && !fit_cancelled(p); k++) {
        if (!ok[k] || out[k])
            continue;
        if (screen && chi2[k] > SCREEN_MARGIN * low) {
            out[k] = FIT_SCREEN_COARSE;
            bic[k] = fit_bic(chi2[k], p->n, c[k].m.np);
            continue;
        }
        if (screen && run_candidate(p, o, &o->fast, 0, &c[k])) {
            snprintf(why, FIT_ERRLEN, "%s: %.200s", fit_family_name(fams[k]), p->err);
            ok[k] = 0;
            continue;
        }
        chi2[k] = c[k].out.chi2;
        bic[k] = fit_bic(c[k].out.chi2, p->n, c[k].m.np);
        if (kept < 0 || bic[k] < bic[kept]) {
            *best = c[k];
            kept = k;
        }
    }
    res->n_families = nf;
    for (int k = 0; k < nf; k++) {
        fit_tried *t = &res->families[k];
        *t = (fit_tried){.nodes = 0, .ok = ok[k], .chi2 = chi2[k], .bic = bic[k], .kept = k == kept,
                         .screened = out[k], .first_chi2 = first[k]};
        snprintf(t->model, sizeof t->model, "%s", fit_family_name(fams[k]));
    }
    int len = snprintf(reason, rlen, nf > 1 ? "lowest BIC of every family:" : "as asked:");
    for (int k = 0; k < nf && len >= 0 && (size_t)len < rlen; k++)
        len += !ok[k]   ? snprintf(reason + len, rlen - (size_t)len, " %s failed;", fit_family_name(fams[k]))
               : out[k] ? snprintf(reason + len, rlen - (size_t)len, " %s chi2 %.3g %s (screened out);",
                                   fit_family_name(fams[k]), chi2[k],
                                   out[k] == FIT_SCREEN_FIRST ? "at first order" : "at x0.5")
                        : snprintf(reason + len, rlen - (size_t)len, " %s chi2 %.1f BIC %.1f%s;",
                                   fit_family_name(fams[k]), chi2[k], bic[k], k == kept ? " (kept)" : "");
    if (len > 0 && (size_t)len < rlen && reason[len - 1] == ';')
        reason[len - 1] = '\0';
}

static double ms_since(const struct timespec *t0)
{
    struct timespec t1;
    clock_gettime(CLOCK_MONOTONIC, &t1);
    return (t1.tv_sec - t0->tv_sec) * 1e3 + (t1.tv_nsec - t0->tv_nsec) * 1e-6;
}

/* The engine step. A narrow lobe (gauss 1 deg) is where the default
 * resolution errs most, and there the fit reads the engine's error as the
 * model's. The check's step from x1 to x2, in each point's std, is what
 * the data would have to move by to become the finer engine's; the fit's
 * linearised answer to that move (one Gauss-Newton step on it) says how
 * many std each parameter would shift. Above 1 the default cannot be
 * trusted to a std, and the fit is done again at x2. Measured (0.16 %
 * readings from x4, the standard plan): gauss 1 at the default, rms 1.7
 * and the width 6.4 std off; at x2, rms 0.87 and 2.0 std. Widening every
 * std by the step instead (measured: rms 56 -> 0.7 on a poorer fit) leaves
 * the bias: only a finer engine removes it. */
#define ENGINE_STEP 2.0
#define STEP_SHIFT 1.0 /* std of a parameter the engine's error may move it by */

/* The kept family fitted again at x2 from base (its fit before the hybrid
 * refinement, which the engine's error may have misled) and refined there
 * (res's refinement record), into *best; p->fast is then x2's. 0, or -1
 * when that failed or was cancelled (best untouched; res's record partly
 * written: the caller restores it; the message in p->err). */
static int engine_step(fit_problem *p, const fit_opts *o, const candidate *base, candidate *best, fit_result *res)
{
    fit_opts o2 = *o;
    o2.fast.scale = ENGINE_STEP;
    candidate c = *base;
    res->n_tables = 0;
    if (run_candidate(p, &o2, &o2.fast, 0, &c))
        return -1;
    p->fast = o2.fast;
    if (refine(p, &o2, &c, res)) {
        if (fit_cancelled(p))
            return -1;
        snprintf(res->hybrid_reason, sizeof res->hybrid_reason, "refinement stopped: %.200s", p->err);
    }
    *best = c;
    return 0;
}

/* The engine check of the filled result c (fit_engine_error), its time,
 * and how far its step would move c's parameters, in res. */
static void check_result(fit_problem *p, const candidate *c, const fit_obs *obs, const fit_opts *o, fit_result *res)
{
    struct timespec t1;
    clock_gettime(CLOCK_MONOTONIC, &t1);
    char why[FIT_ERRLEN];
    double *step = malloc(sizeof(double) * 2 * p->n), *e = step + p->n;
    res->engine_shift = NAN;
    res->shift_param[0] = '\0';
    if (!step || fit_engine_error(&p->scene, obs, p->n, res, o->check_plan, &res->engine_error, step,
                                  &res->check_ahead, why, sizeof why))
        res->engine_error = NAN; /* the fit stands; the estimate is missing */
    else if (p->all_std && p->residual == FIT_RESID_LINEAR) {
        for (size_t k = 0; k < p->n; k++)
            e[k] = step[p->order[k]] / p->sig[k];
        int j, ang;
        if ((p->plan = plan_of(p, c)) && fit_lsq_shift(p, &c->m, c->x, e, &res->engine_shift, &j) == 0)
            fit_model_name(&c->m, j, res->shift_param, sizeof res->shift_param, &ang);
        else
            res->engine_shift = NAN;
        p->plan = NULL;
        p->failed = 0;
    }
    free(step);
    res->check_ms += ms_since(&t1);
}

/* Whether the checked default fit in res asks for the engine step, with
 * the reason in res either way. */
static int wants_step(const fit_problem *p, const fit_opts *o, fit_result *res)
{
    char *why = res->engine_reason;
    size_t wlen = sizeof res->engine_reason;
    if (o->fixed_engine || !default_resolution(&o->fast)) {
        snprintf(why, wlen, "the resolution as asked");
        return 0;
    }
    if (isnan(res->engine_shift)) {
        snprintf(why, wlen, "the default (%s)", isnan(res->engine_error) ? "the engine check failed"
                                                : !p->all_std ? "not every point has a std to weigh it by"
                                                : p->residual != FIT_RESID_LINEAR
                                                    ? "log residuals: the step is weighed in linear ones"
                                                    : "the check's shift of the fit could not be computed");
        return 0;
    }
    if (!(res->engine_shift > STEP_SHIFT)) {
        snprintf(why, wlen, "the default: its error moves no parameter by more than %.2g std (%s)",
                 res->engine_shift, res->shift_param);
        return 0;
    }
    return 1;
}

static fit_status status_of(const candidate *c, char *msg, size_t len)
{
    for (int j = 0; j < c->m.np; j++)
        if (fit_model_at_bound(&c->m, c->x, j)) {
            char name[24];
            int ang;
            fit_model_name(&c->m, j, name, sizeof name, &ang);
            snprintf(msg, len, "%s reached the edge of its range", name);
            return FIT_AT_BOUND;
        }
    if (c->out.gsl_status == GSL_EMAXITER) {
        snprintf(msg, len, "no convergence within %d iterations", c->out.iterations);
        return FIT_MAX_ITER;
    }
    if (c->out.gsl_status == GSL_ENOPROG)
        snprintf(msg, len, "converged: no step improves the fit further (%d iterations)", c->out.iterations);
    else
        snprintf(msg, len, "converged in %d iterations", c->out.iterations);
    return FIT_CONVERGED;
}

/* Fill the result from the kept candidate. */
static int fill_result(fit_problem *p, const candidate *c, fit_result *res)
{
    fit_model_apply(&c->m, c->x, &res->ndf, NULL);
    snprintf(res->model, sizeof res->model, "%s", fit_family_name(c->m.family));
    res->engine = c->fast;
    res->n_params = c->m.np;
    for (int j = 0; j < c->m.np; j++) {
        fit_param *q = &res->params[j];
        int ang;
        double d, v = fit_model_value(&c->m, c->x, j, &d);
        fit_model_name(&c->m, j, q->name, sizeof q->name, &ang);
        q->value = ang ? v / DEG : v;
        q->std = fabs(d) * c->out.xstd[j] / (ang ? DEG : 1.0);
    }
    res->hybrid_nodes = c->m.n_nodes;
    res->status = status_of(c, res->message, sizeof res->message);
    res->n_obs = p->n;
    res->sim = malloc(sizeof(double) * 2 * p->n);
    double *r = malloc(sizeof(double) * 2 * p->n);
    if (!res->sim || !r) {
        fit_problem_oom(p);
        free(r);
        return -1;
    }
    res->scale = res->sim + p->n;
    double *sim = r + p->n, scales[FIT_CURVE_MAX];
    fit_model_apply(&c->m, c->x, &res->ndf, scales);
    if (!(p->plan = plan_of(p, c)) || fit_residuals(p, &c->m, c->x, r, sim)) {
        free(r);
        return -1;
    }
    double tot = 0.0;
    for (size_t k = 0; k < p->n; k++) {
        size_t i = p->order[k];
        int si = fit_model_scale_index(&c->m, p->pts[k].theta_i);
        res->sim[i] = sim[k];
        res->scale[i] = si >= 0 ? scales[si] : 1.0;
        tot += r[k] * r[k];
        int cu = 0;
        while (cu < res->n_curves && !(res->curves[cu].side == p->pts[k].side &&
                                       res->curves[cu].theta_i == p->pts[k].theta_i))
            cu++;
        if (cu == res->n_curves) {
            if (cu == FIT_CURVE_MAX)
                continue;
            res->curves[cu] = (fit_curve_rms){p->pts[k].side, p->pts[k].theta_i, 0.0, 0};
            res->n_curves++;
        }
        res->curves[cu].rms += r[k] * r[k];
        res->curves[cu].n++;
    }
    for (int cu = 0; cu < res->n_curves; cu++)
        res->curves[cu].rms = sqrt(res->curves[cu].rms / res->curves[cu].n);
    res->rms = sqrt(tot / (double)p->n);
    size_t len = strlen(res->message);
    if (p->all_std && res->rms > POOR_RMS && len < sizeof res->message)
        snprintf(res->message + len, sizeof res->message - len,
                 "; but the residuals are %.3g times the measurement std: the model does not describe the data",
                 res->rms);
    free(r);
    return 0;
}

/* The engine step on a checked default fit in res, and the result
 * refilled and checked at x2; when the refit or its simulation fails the
 * default result stands, saying why. 0, or -1 "cancelled" (res empty). */
static int step_and_refill(fit_problem *p, const fit_opts *o, const candidate *base, candidate *best,
                           const fit_obs *obs, fit_result *res, const struct timespec *t0, char *err, size_t errlen)
{
    double from = res->engine_shift;
    char moved[sizeof res->shift_param];
    snprintf(moved, sizeof moved, "%s", res->shift_param);
    fit_result before = *res; /* the default's, its simulation included */
    int failed = engine_step(p, o, base, best, res);
    if (!failed) {
        res->sim = NULL;
        res->n_curves = 0;
        if (fill_result(p, best, res)) {
            free(res->sim);
            failed = 1;
        }
    }
    if (failed && fit_cancelled(p)) {
        free(before.sim);
        memset(res, 0, sizeof *res);
        snprintf(err, errlen, "cancelled");
        return -1;
    }
    if (failed) {
        char why[FIT_ERRLEN];
        snprintf(why, sizeof why, "%.200s", p->err);
        *res = before;
        snprintf(res->engine_reason, sizeof res->engine_reason,
                 "the default: its error moves %s by %.2g std, but the fit at x2 failed (%.120s)", moved, from, why);
        return 0;
    }
    free(before.sim);
    res->engine_stepped = 1;
    res->stepped_from = from;
    snprintf(res->engine_reason, sizeof res->engine_reason,
             "x2: the default's error moved %s by %.2g std (more than %.0f)", moved, from, STEP_SHIFT);
    if (o->step_only) {
        res->engine_error = res->engine_shift = NAN;
        res->shift_param[0] = '\0';
    } else
        check_result(p, best, obs, o, res);
    res->iterations = p->iterations;
    res->evaluations = p->evaluations;
    res->time_ms = ms_since(t0) - res->check_ms;
    return 0;
}

static int distinct_incidences(const fit_obs *obs, size_t n, double *incid)
{
    int k = 0;
    for (size_t i = 0; i < n; i++) {
        int seen = 0;
        for (int j = 0; j < k && !seen; j++)
            seen = incid[j] == obs[i].p.theta_i;
        if (!seen) {
            if (k == FIT_CURVE_MAX)
                return -1;
            incid[k++] = obs[i].p.theta_i;
        }
    }
    return k;
}

static void fail_result(fit_result *res, const char *why)
{
    res->status = FIT_FAILED;
    snprintf(res->message, sizeof res->message, "%.250s", why);
}

static int fit_one(const sim_scene *scene, const fit_obs *obs, size_t n, const fit_opts *o, fit_result *res,
                   char *err, size_t errlen);

/* A result's chi2 (rms^2 n: the normalised residuals) and the BIC the
 * family choice uses (fit_bic). */
static double result_bic(const fit_result *r, double *chi2)
{
    if (r->status == FIT_FAILED) {
        *chi2 = NAN;
        return INFINITY;
    }
    *chi2 = r->rms * r->rms * (double)r->n_obs;
    return fit_bic(*chi2, r->n_obs, r->n_params);
}

int fit_run(const sim_scene *scene, const fit_obs *obs, size_t n, const fit_opts *o, fit_result *res, char *err,
            size_t errlen)
{
    if (o->scattering != FIT_SCATTER_AUTO)
        return fit_one(scene, obs, n, o, res, err, errlen);
    fit_opts one = *o;
    one.scattering = FIT_SCATTER_SCENE;
    sim_scene s1 = *scene, s2 = *scene;
    s1.scattering = SIM_SCATTER_SINGLE;
    s2.scattering = SIM_SCATTER_MULTIPLE;
    s2.shadowing = SIM_SHADOW_CORRELATED;
    fit_result r2;
    if (fit_one(&s1, obs, n, &one, res, err, errlen))
        return -1;
    char why[FIT_ERRLEN] = "";
    if (fit_one(&s2, obs, n, &one, &r2, why, sizeof why)) { /* unusable for multiple scattering (a narrow lobe) */
        if (o->cancel && atomic_load(o->cancel)) {
            fit_result_free(res);
            snprintf(err, errlen, "%s", why); /* "cancelled" */
            return -1;
        }
        r2.status = FIT_FAILED;
        r2.n_obs = res->n_obs;
    } else if (r2.status == FIT_FAILED)
        snprintf(why, sizeof why, "%s", r2.message);
    double c1, c2, b1 = result_bic(res, &c1), b2 = result_bic(&r2, &c2);
    int its = res->iterations + r2.iterations, evs = res->evaluations + r2.evaluations;
    double ms = res->time_ms + r2.time_ms;
    if (b2 < b1) {
        fit_result_free(res);
        *res = r2;
    } else {
        fit_result_free(&r2);
        size_t len = strlen(res->message);
        if (why[0] && len < sizeof res->message) /* why multiple scattering has no chi2 */
            snprintf(res->message + len, sizeof res->message - len, "; multiple scattering's fit: %s", why);
    }
    res->iterations = its; /* the work of both */
    res->evaluations = evs;
    res->time_ms = ms;
    res->scatter_tried = 1;
    res->scatter_chi2[0] = c1;
    res->scatter_chi2[1] = c2;
    res->scatter_bic[0] = b1;
    res->scatter_bic[1] = b2;
    return 0;
}

static int fit_one(const sim_scene *scene, const fit_obs *obs, size_t n, const fit_opts *o, fit_result *res,
                   char *err, size_t errlen)
{
    struct timespec t0;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    memset(res, 0, sizeof *res);
    double incid[FIT_CURVE_MAX];
    int n_incid;
    if (sim_scene_check(scene, err, errlen) || check_obs(obs, n, err, errlen))
        return -1;
    res->scattering = scene->scattering;
    res->shadowing = scene->shadowing;
    if (o->hybrid > SIM_HYBRID_MAX - 1 || o->hybrid < FIT_HYBRID_AUTO) {
        snprintf(err, errlen, "fit options: hybrid nodes %d out of range (auto, or 0 to %d)", o->hybrid,
                 SIM_HYBRID_MAX - 1);
        return -1;
    }
    if (o->model != FIT_MODEL_AUTO && !sim_family_of((sim_ndf_family)o->model)) {
        snprintf(err, errlen, "fit options: model %d is neither auto nor a family of the table", o->model);
        return -1;
    }
    if (o->threads < 0) {
        snprintf(err, errlen, "fit options: threads %d, must be >= 0", o->threads);
        return -1;
    }
    if ((n_incid = distinct_incidences(obs, n, incid)) < 0) {
        snprintf(err, errlen, "at most %d incidences", FIT_CURVE_MAX);
        return -1;
    }
    fit_problem p;
    if (fit_problem_init(&p, scene, obs, n, o->residual)) {
        snprintf(err, errlen, "out of memory in the fit");
        return -1;
    }
    p.progress = o->progress;
    p.progress_ctx = o->progress_ctx;
    p.iteration = o->iteration;
    p.cancel = o->cancel;
    p.fast = o->fast;
    p.threads = o->threads > 0 ? o->threads : fit_machine_threads();
    candidate best;
    memset(&best, 0, sizeof best);
    int rc = 0;
    char why[FIT_ERRLEN] = "";
    choose_family(&p, o, incid, n_incid, obs, n, &best, why, res);
    candidate base = best;
    if (!best.ok)
        fail_result(res, why);
    else if (refine(&p, o, &best, res))
        /* the base stands; say why it has no nodes */
        snprintf(res->hybrid_reason, sizeof res->hybrid_reason, "refinement stopped: %.200s", p.err);
    if (fit_cancelled(&p)) { /* whatever stands is half a fit: no result */
        fit_problem_free(&p);
        snprintf(err, errlen, "cancelled");
        return -1;
    }
    if (best.ok && fill_result(&p, &best, res)) {
        snprintf(err, errlen, "%s", p.err); /* out of memory, or the fitted density's simulation failed */
        rc = -1;
    }
    res->iterations = p.iterations;
    res->evaluations = p.evaluations;
    res->time_ms = ms_since(&t0);
    res->engine_error = res->engine_shift = res->stepped_from = NAN;
    if (rc == 0 && best.ok && o->check_engine) {
        check_result(&p, &best, obs, o, res);
        if (wants_step(&p, o, res))
            rc = step_and_refill(&p, o, &base, &best, obs, res, &t0, err, errlen);
    }
    fit_problem_free(&p);
    if (rc)
        fit_result_free(res);
    return rc;
}
