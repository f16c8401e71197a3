/* test_fit.c - reconstruction: known densities recovered from synthetic
 * plate data with seeded noise (tolerances scale with the noise), hybrid
 * nodes found where the truth has a near-specular bump and only there, the
 * hard cases ending in a clear status, never NaN, the same result for the
 * same input, the family table's bounds, and the Jacobian's threads. */
#define _GNU_SOURCE /* gettid, sched_setaffinity */
#include <jansson.h>
#include <pthread.h>
#include <sched.h>
#include <unistd.h>

#include "family.h"
#include "fit.h"
#include "model.h"
#include "testutil.h"

/* A light plan: incidences 0, 30, 60 (or one), angles -88..88 by 2. */
static size_t plan(sim_point *p, const double *inc, int ninc, int sides)
{
    size_t n = 0;
    for (int i = 0; i < ninc; i++)
        for (int s = 0; s < 2; s++)
            if (sides & (1 << s))
                n += tu_curve(p + n, (sim_side)s, inc[i], -88, 88, 2);
    return n;
}

static double gauss_noise(unsigned long long *x)
{
    double u1 = fmax(tu_uniform(x), 1e-300), u2 = tu_uniform(x);
    return sqrt(-2.0 * log(u1)) * cos(2.0 * M_PI * u2);
}

/* Synthetic measurement of truth by the engine at resolution scale (0: the
 * defaults): relative noise eps (a detector's gain noise; never negative
 * below 20 sigma); the std reported adds a dark floor of eps / 1000 of the
 * peak, as a detector's would, so that points near zero do not weigh
 * without bound, and at least 1e-5 of the peak, the engine's absolute
 * accuracy in the far tails (README: accuracy). */
static fit_obs *synthesize_rms(const sim_scene *truth, const sim_point *p, size_t n, double eps,
                               unsigned long long seed, double scale, double *expect_rms)
{
    sim_opts o = {0};
    o.fast.scale = scale;
    sim_result r = tu_run(truth, &o, p, n);
    fit_obs *obs = malloc(sizeof(fit_obs) * n);
    assert_non_null(obs);
    unsigned long long x = seed;
    double peak = 0;
    /* the diffuse peak: a rough-back plate's delta is not the signal scale */
    double reach = truth->detector + truth->divergence + 1e-9;
    for (size_t i = 0; i < n; i++)
        if (!(truth->rough == SIM_ROUGH_BACK && p[i].side == SIM_SIDE_R && fabs(p[i].theta_s - p[i].theta_i) <= reach))
            peak = fmax(peak, r.bsdf[i]);
    double e2 = 0.0;
    for (size_t i = 0; i < n; i++) {
        obs[i].p = p[i];
        obs[i].std = eps * r.bsdf[i] + fmax(1e-3 * eps, 1e-5) * peak;
        obs[i].value = fmax(0.0, r.bsdf[i] * (1.0 + eps * gauss_noise(&x)));
        e2 += pow(eps * r.bsdf[i] / obs[i].std, 2); /* the noise's share of each std */
    }
    if (expect_rms)
        *expect_rms = sqrt(e2 / n);
    sim_result_free(&r);
    return obs;
}

static fit_obs *synthesize(const sim_scene *truth, const sim_point *p, size_t n, double eps, unsigned long long seed)
{
    return synthesize_rms(truth, p, n, eps, seed, 0.0, NULL);
}

static fit_result fit_ok(const sim_scene *s, const fit_obs *obs, size_t n, const fit_opts *o)
{
    fit_result r;
    char err[FIT_ERRLEN];
    if (fit_run(s, obs, n, o, &r, err, sizeof err))
        fail_msg("fit_run: %s", err);
    for (int j = 0; j < r.n_params; j++)
        if (!isfinite(r.params[j].value))
            fail_msg("parameter %s is %g", r.params[j].name, r.params[j].value);
    assert_true(isfinite(r.rms));
    return r;
}

/* The width parameter in the spec's units (deg or alpha). */
static double true_width(const sim_ndf_spec *s)
{
    return sim_family_of(s->family)->unit == SIM_WIDTH_ANGLE ? s->width / DEG : s->width;
}

static void recovers_known_parameters(void **st)
{
    (void)st;
    static const char *truth[] = {"gauss:sigma=8", "cauchy:gamma=5", "beckmann:alpha=0.15", "ggx:alpha=0.1"};
    static const double inc[] = {0, 40};
    static const double noise[] = {0.005, 0.05};
    static const char *side_name[] = {"", "T", "R", "T,R"};
    sim_point p[600];
    int light = tu_light(); /* one fit per model */
    for (int t = 0; t < 4; t++)
        for (int sides = light ? 3 : 1; sides <= 3; sides++)
            for (int k = light ? 1 : 0; k < 2; k++) {
                sim_scene s = tu_scene();
                char err[SIM_ERRLEN];
                assert_int_equal(sim_ndf_parse(truth[t], &s.ndf, err, sizeof err), 0);
                s.divergence = (t % 2) ? 0.2 * DEG : 0.0; /* with and without divergence */
                size_t n = plan(p, inc, 2, sides);
                double expect;
                fit_obs *obs = synthesize_rms(&s, p, n, noise[k], 1000 + t * 10 + sides + k, 2.0, &expect);
                fit_opts o = {0};
                o.model = s.ndf.family;
                o.hybrid = 0;
                fit_result r = fit_ok(&s, obs, n, &o);
                double w = true_width(&s.ndf), got = r.params[0].value, tol = w * (0.5 * noise[k] + 0.003);
                print_message("%-20s %-3s noise %4.1f %%: %s %.5g +- %.2g (truth %.5g), rms %.3f, %d evals, "
                              "%.0f ms, %s\n", truth[t], side_name[sides], 100 * noise[k], r.params[0].name, got,
                              r.params[0].std, w, r.rms, r.evaluations, r.time_ms, fit_status_name(r.status));
                assert_int_equal(r.status, FIT_CONVERGED);
                assert_string_equal(r.model, fit_family_name(s.ndf.family));
                if (fabs(got - w) > tol)
                    fail_msg("%s %s: width %.6g, truth %.6g (allowed %.3g)", truth[t], side_name[sides], got, w, tol);
                /* the reported error means something: the miss is a few of them */
                assert_true(fabs(got - w) < 5.0 * r.params[0].std + 0.003 * w);
                /* normalised by the given std, the residuals are the noise
                 * (its share of the std: the dark floor carries none) and
                 * the engine's own error, for the data come from the engine
                 * at x2, which the fit's default resolution does not share
                 * (from its own plan at the truth they were the noise by
                 * construction, and hid that error): at 5 % noise the
                 * noise alone, within 20 %; at 0.5 % the engine's error of
                 * 0.1 to 0.2 % of a value adds in quadrature (measured: up
                 * to 1.24 times the noise's share, GGX on T and R), so
                 * from 0.8 to 1.35 times the noise's share */
                double hi = noise[k] < 0.01 ? 1.35 : 1.2;
                if (r.rms < 0.8 * expect || r.rms > hi * expect)
                    fail_msg("rms %.3f, the noise gives %.3f (allowed 0.8 to %.2f times)", r.rms, expect, hi);
                fit_result_free(&r);
                free(obs);
            }
}

/* Auto mode: both bases tried, the right one kept; a pure analytic truth
 * gets no nodes, a base with a near-specular bump does. */
static void hybrid_nodes_only_where_needed(void **st)
{
    (void)st;
    static const double inc[] = {0, 30, 60};
    sim_point p[600];
    static const char *truth[] = {"gauss:sigma=8", "hybrid:gauss:sigma=8;0:1.2,2:0.6,4:0"};
    for (int t = 0; t < 2; t++) {
        sim_scene s = tu_scene();
        char err[SIM_ERRLEN];
        assert_int_equal(sim_ndf_parse(truth[t], &s.ndf, err, sizeof err), 0);
        size_t n = plan(p, inc, 3, 3);
        fit_obs *obs = synthesize(&s, p, n, 0.01, 77 + t);
        fit_opts o = {0};
        o.model = FIT_MODEL_AUTO;
        o.hybrid = FIT_HYBRID_AUTO;
        fit_result r = fit_ok(&s, obs, n, &o);
        char spec[256];
        sim_ndf_format(&r.ndf, spec, sizeof spec);
        print_message("truth %s -> %s, rms %.3f, nodes %d (%s), %d evals, %.0f ms\n", truth[t], spec, r.rms,
                      r.hybrid_nodes, r.hybrid_reason, r.evaluations, r.time_ms);
        assert_string_equal(r.model, "gauss");
        if (t == 0)
            assert_int_equal(r.hybrid_nodes, 0);
        else {
            assert_true(r.hybrid_nodes >= 2);
            if (!tu_light()) { /* the table explains the bump the base alone cannot */
                o.hybrid = 0;
                o.model = SIM_NDF_GAUSS;
                fit_result b = fit_ok(&s, obs, n, &o);
                print_message("  the base alone: rms %.3f\n", b.rms);
                assert_true(r.rms < 1.5 && r.rms < 0.3 * b.rms);
                fit_result_free(&b);
            }
            /* and it is the truth's: multiplier at tilt 0 near e^1.2 */
            assert_true(fabs(r.ndf.node_logmul[0] - 1.2) < 0.15);
        }
        assert_true(strlen(r.hybrid_reason) > 10);
        fit_result_free(&r);
        free(obs);
    }
}

/* A bump seen on few near-specular points (an adaptive scan's coarse
 * pass: 0, 2 and 5 deg from specular, then 12, 30, 60) leaves the runs
 * test in the lobe cores without structure, yet the base alone misses the
 * data far beyond its std: the base is offered nodes for being that poor,
 * and the BIC keeps them (else the adaptive scan falls back to the fixed
 * grid near every lobe). Data from the engine at x2. */
static void a_poor_base_is_offered_nodes(void **st)
{
    (void)st;
    static const double off[] = {0, -2, 2, -5, 5, -12, 12, -30, 30, -60, 60};
    sim_point p[200];
    size_t n = 0;
    for (double ti = 0; ti <= 75; ti += tu_light() ? 25 : 15)
        for (int s = 0; s < 2; s++)
            for (size_t k = 0; k < sizeof off / sizeof off[0]; k++) {
                /* the grid's nearest angle within [-85, 85] (5 deg at most
                 * away), once; none in the arm's blind zone */
                double ts = fmax(-85, fmin(85, ti + off[k]));
                int skip = fabs(ts - ti - off[k]) > 5 || (s == SIM_SIDE_R && ti == 0 && fabs(off[k]) < 8);
                for (size_t j = n; j-- > 0 && !skip && p[j].side == (sim_side)s && p[j].theta_i == ti * DEG;)
                    skip = p[j].theta_s == ts * DEG;
                if (!skip)
                    p[n++] = (sim_point){(sim_side)s, ti * DEG, ts * DEG, 0.0};
            }
    sim_scene sc = tu_scene();
    char err[SIM_ERRLEN];
    assert_int_equal(sim_ndf_parse("hybrid:gauss:sigma=10;0:1.2,2.5:0.6,5:0", &sc.ndf, err, sizeof err), 0);
    fit_obs *obs = synthesize_rms(&sc, p, n, 0.005, 4242, 2.0, NULL);
    fit_opts o = {0};
    o.model = SIM_NDF_GAUSS;
    o.hybrid = 0;
    fit_result b = fit_ok(&sc, obs, n, &o);
    o.hybrid = FIT_HYBRID_AUTO;
    fit_result r = fit_ok(&sc, obs, n, &o);
    print_message("%zu points: base rms %.2f; auto: runs z %.2f, %d nodes, rms %.2f, node@0 %.3f (truth 1.2): %s\n", n,
                  b.rms, r.runs_z, r.hybrid_nodes, r.rms, r.ndf.node_logmul[0], r.hybrid_reason);
    assert_true(b.rms > 3);
    assert_true(r.runs_z >= -3); /* the runs test alone would have said noise */
    assert_non_null(strstr(r.hybrid_reason, "but rms"));
    assert_true(r.hybrid_nodes >= 2);
    assert_true(r.rms < 3);
    assert_true(fabs(r.ndf.node_logmul[0] - 1.2) < 0.15);
    fit_result_free(&b);
    fit_result_free(&r);
    free(obs);
}

/* Hard cases end converged, at a bound, or failed with a reason; never NaN. */
static void hard_cases_end_clearly(void **st)
{
    (void)st;
    struct { const char *name, *truth; double inc; double start; int expect_close; } hc[] = {
        {"narrow 0.5 deg", "gauss:sigma=0.5", -1, 0, 1},
        {"very rough 40 deg", "gauss:sigma=40", -1, 0, 1},
        {"data at 75 deg only", "gauss:sigma=8", 75, 0, 1},
        {"start 8x too wide", "gauss:sigma=4", -1, 32 * DEG, 1},
        {"start 20x too narrow", "cauchy:gamma=6", -1, 0.3 * DEG, 1},
        {"truth beyond the range", "gauss:sigma=75", -1, 0, 0},
    };
    static const double inc3[] = {0, 30, 60};
    sim_point p[600];
    /* the sanitizer build: the narrow, the very rough and the bound case */
    for (size_t k = 0; k < sizeof hc / sizeof hc[0]; k += tu_light() && k == 1 ? 4 : 1) {
        sim_scene s = tu_scene();
        char err[SIM_ERRLEN];
        assert_int_equal(sim_ndf_parse(hc[k].truth, &s.ndf, err, sizeof err), 0);
        size_t n = hc[k].inc >= 0 ? plan(p, &hc[k].inc, 1, 3) : plan(p, inc3, 3, 3);
        fit_obs *obs = synthesize(&s, p, n, 0.01, 500 + k);
        fit_opts o = {0};
        o.model = s.ndf.family;
        o.hybrid = 0;
        o.start_width = hc[k].start;
        fit_result r = fit_ok(&s, obs, n, &o);
        double w = true_width(&s.ndf);
        print_message("%-24s -> %s %.5g (truth %.5g): %s: %s\n", hc[k].name, r.params[0].name, r.params[0].value, w,
                      fit_status_name(r.status), r.message);
        assert_true(strlen(r.message) > 0);
        if (hc[k].expect_close) {
            assert_int_equal(r.status, FIT_CONVERGED);
            assert_true(fabs(r.params[0].value - w) < 0.02 * w);
        } else {
            /* sigma can reach 60 deg at most: it ends there and says so */
            assert_int_equal(r.status, FIT_AT_BOUND);
            assert_non_null(strstr(r.message, "sigma"));
        }
        fit_result_free(&r);
        free(obs);
    }
}

/* Relative data: one free scale per incidence; the scales come back. */
static void relative_data_scales(void **st)
{
    (void)st;
    static const double inc[] = {0, 30, 60}, factor[] = {0.5, 2.0, 1.3};
    sim_point p[600];
    sim_scene s = tu_scene();
    s.ndf.width = 6 * DEG;
    size_t n = plan(p, inc, 3, 1);
    fit_obs *obs = synthesize(&s, p, n, 0.01, 9);
    for (size_t i = 0; i < n; i++) {
        int k = obs[i].p.theta_i > 45 * DEG ? 2 : obs[i].p.theta_i > 15 * DEG ? 1 : 0;
        obs[i].value *= factor[k];
        obs[i].std *= factor[k];
    }
    fit_opts o = {0};
    o.model = SIM_NDF_GAUSS;
    o.hybrid = 0;
    o.scale = FIT_SCALE_PER_INCIDENCE;
    fit_result r = fit_ok(&s, obs, n, &o);
    assert_int_equal(r.n_params, 4);
    for (int k = 0; k < 3; k++) {
        print_message("%s = %.5f (truth %.2f)\n", r.params[1 + k].name, r.params[1 + k].value, factor[k]);
        assert_true(fabs(r.params[1 + k].value - factor[k]) < 0.01 * factor[k]);
    }
    assert_true(fabs(r.params[0].value - 6.0) < 0.05);
    fit_result_free(&r);
    /* one factor for all, fitted in log residuals */
    for (size_t i = 0; i < n; i++) {
        int k = obs[i].p.theta_i > 45 * DEG ? 2 : obs[i].p.theta_i > 15 * DEG ? 1 : 0;
        obs[i].value *= 3.0 / factor[k];
        obs[i].std *= 3.0 / factor[k];
    }
    o.scale = FIT_SCALE_GLOBAL;
    o.residual = FIT_RESID_LOG;
    r = fit_ok(&s, obs, n, &o);
    print_message("log residuals, %s = %.5f (truth 3), sigma %.4f\n", r.params[1].name, r.params[1].value,
                  r.params[0].value);
    assert_int_equal(r.n_params, 2);
    assert_string_equal(r.params[1].name, "scale");
    assert_true(fabs(r.params[1].value - 3.0) < 0.03);
    assert_true(fabs(r.params[0].value - 6.0) < 0.05);
    fit_result_free(&r);
    free(obs);
}

/* Same input, same output; the JSON carries every field. */
static void deterministic_and_json(void **st)
{
    (void)st;
    static const double inc[] = {0, 45};
    sim_point p[400];
    sim_scene s = tu_scene();
    size_t n = plan(p, inc, 2, 3);
    fit_obs *obs = synthesize(&s, p, n, 0.02, 3);
    fit_opts o = {0};
    o.hybrid = FIT_HYBRID_AUTO;
    o.model = FIT_MODEL_AUTO;
    fit_result a = fit_ok(&s, obs, n, &o), b = fit_ok(&s, obs, n, &o);
    a.time_ms = b.time_ms = 0;
    char *ja = fit_result_json(&a), *jb = fit_result_json(&b);
    assert_non_null(ja);
    assert_string_equal(ja, jb);
    json_error_t e;
    json_t *root = json_loads(ja, 0, &e);
    assert_non_null(root);
    static const char *keys[] = {"model", "params", "rms", "rms_by_curve", "hybrid_nodes", "iterations", "time_ms",
                                 "status", "message"};
    for (size_t k = 0; k < sizeof keys / sizeof keys[0]; k++)
        if (!json_object_get(root, keys[k]))
            fail_msg("json lacks %s", keys[k]);
    json_t *sig = json_object_get(json_object_get(root, "params"), "sigma");
    assert_non_null(sig);
    assert_true(fabs(json_real_value(json_object_get(sig, "value")) - 10.0) < 0.2);
    assert_int_equal(json_array_size(json_object_get(root, "rms_by_curve")), 4);
    json_decref(root);
    free(ja);
    free(jb);
    fit_result_free(&a);
    fit_result_free(&b);
    free(obs);
}

/* selection.engine.error_vs_x2 of r's JSON: 1 when null, else 0 with *v. */
/* The json's selection.engine object of r (the caller decrefs root). */
static json_t *engine_json(const fit_result *r, json_t **root)
{
    char *js = fit_result_json(r);
    assert_non_null(js);
    json_error_t e;
    *root = json_loads(js, 0, &e);
    free(js);
    assert_non_null(*root);
    json_t *x = json_object_get(json_object_get(*root, "selection"), "engine");
    assert_non_null(x);
    return x;
}

static int engine_error_json(const fit_result *r, double *v)
{
    json_t *root, *x = json_object_get(engine_json(r, &root), "error_vs_x2");
    assert_non_null(x);
    int null = json_is_null(x);
    *v = json_real_value(x);
    json_decref(root);
    return null;
}

/* check_engine: the fit's own estimate of the engine's error on its scene
 * (x1 against x2) is near what a finer rung (x3) says that error is, and
 * the JSON carries it; without check_engine it is NAN and null. */
static void engine_error_estimated(void **st)
{
    (void)st;
    static const double inc[] = {0, 30, 60};
    sim_point p[600];
    sim_scene s = tu_scene();
    size_t n = plan(p, inc, tu_light() ? 1 : 3, 3);
    fit_obs *obs = synthesize(&s, p, n, 0.01, 5);
    fit_opts o = {0};
    o.model = SIM_NDF_GAUSS;
    fit_result plain = fit_ok(&s, obs, n, &o);
    assert_true(isnan(plain.engine_error));
    double jv;
    assert_true(engine_error_json(&plain, &jv));
    fit_result_free(&plain);
    o.check_engine = 1;
    fit_result r = fit_ok(&s, obs, n, &o);
    print_message("engine error estimate %.4f %% of peak (%.0f ms)\n", 100 * r.engine_error, r.check_ms);
    assert_true(isfinite(r.engine_error) && r.engine_error > 0.0 && r.engine_error < 0.01);
    assert_false(engine_error_json(&r, &jv));
    assert_true(fabs(jv - r.engine_error) < 1e-12);
    if (!tu_light()) {
        sim_scene f = s;
        f.ndf = r.ndf;
        sim_opts x3 = {0};
        x3.fast.scale = 3;
        sim_result fine = tu_run(&f, &x3, p, n);
        static double scaled[600];
        for (size_t i = 0; i < n; i++)
            scaled[i] = fine.bsdf[i] * r.scale[i];
        size_t at; /* plan's curves: 89 angles each */
        double worst = tu_error_of_peak(p, scaled, r.sim, n, 89, s.detector + s.divergence + 1e-9, &at);
        print_message("x1 against x3: %.4f %% of peak\n", 100 * worst);
        assert_true(r.engine_error > 0.5 * worst && r.engine_error < 2.0 * worst);
        /* the check's plan built ahead, at a running estimate's density
         * (1 % off the fitted one) and the resolution expected from it,
         * serves the check, which then says the same within the ladder's
         * factor; a plan of another scene serves nothing */
        sim_scene est = s;
        est.ndf = r.ndf;
        est.ndf.width *= 1.01;
        sim_fast_opts expected = sim_fast_resolve(&est, &o.fast);
        fit_check_plan *pre, *other;
        char err[256];
        double ti[3];
        for (int i = 0; i < 3; i++)
            ti[i] = inc[i] * DEG;
        assert_int_equal(fit_check_plan_new(&est, &expected, ti, 3, &pre, err, sizeof err), 0);
        sim_scene glass = est;
        glass.n = 1.6;
        assert_int_equal(fit_check_plan_new(&glass, &expected, ti, 3, &other, err, sizeof err), 0);
        assert_true(fit_check_plan_suits(pre, &s, &r.ndf, &r.engine));
        assert_false(fit_check_plan_suits(other, &s, &r.ndf, &r.engine));
        double ahead, fresh;
        int on_pre, on_other;
        assert_int_equal(fit_engine_error(&s, obs, n, &r, pre, &ahead, NULL, &on_pre, err, sizeof err), 0);
        assert_int_equal(fit_engine_error(&s, obs, n, &r, other, &fresh, NULL, &on_other, err, sizeof err), 0);
        assert_true(on_pre && !on_other);
        print_message("engine error with the plan built ahead %.4f %%, without %.4f %%\n", 100 * ahead, 100 * fresh);
        assert_true(fresh == r.engine_error); /* the other plan was not used: the check as before */
        assert_true(ahead > 0.5 * worst && ahead < 2.0 * worst);
        assert_true(fabs(ahead - fresh) < 0.25 * fresh);
        fit_check_plan_free(pre);
        fit_check_plan_free(other);
        sim_result_free(&fine);
    }
    fit_result_free(&r);
    free(obs);
}

/* Readings of truth as a detector gives them: the simulation at scale (a
 * rung the fit does not use) with noise of std eps of the value plus a
 * dark floor of 1e-6 of the peak (the mock lab's: 4e-6 for gauss 10), and
 * that std reported, so that the fit's rms is about 1 when its model and
 * engine are right. */
static fit_obs *readings_at(const sim_scene *truth, const sim_point *p, size_t n, double scale, double eps,
                            unsigned long long x)
{
    sim_opts o = {0};
    o.fast.scale = scale;
    sim_result r = tu_run(truth, &o, p, n);
    fit_obs *obs = malloc(sizeof(fit_obs) * n);
    assert_non_null(obs);
    double peak = 0;
    for (size_t i = 0; i < n; i++)
        peak = fmax(peak, r.bsdf[i]);
    for (size_t i = 0; i < n; i++) {
        obs[i].p = p[i];
        obs[i].std = eps * r.bsdf[i] + 1e-6 * peak;
        obs[i].value = fmax(0.0, r.bsdf[i] + obs[i].std * gauss_noise(&x));
    }
    sim_result_free(&r);
    return obs;
}

/* The engine step: on a 1 deg gauss lobe measured to 0.16 % (data from
 * x3) the default resolution's error moves the width by many of its std,
 * so the fit does it again at x2. A fit kept at the default (fixed_engine) shows that
 * bias beyond its noise, and the move the check predicted is the one the
 * refit makes; at x2 the bias is gone and the rms is the noise's. On a
 * 10 deg lobe the step is not taken. */
static void engine_step_when_its_error_exceeds_the_std(void **st)
{
    (void)st;
    static sim_point p[800];
    sim_scene s = tu_scene();
    s.ndf = (sim_ndf_spec){.family = SIM_NDF_GAUSS, .width = 1.0 * DEG};
    size_t n = 0;
    for (int side = 0; side < 2; side++) {
        if (!tu_light())
            n += tu_curve(p + n, (sim_side)side, 0, -88, 88, 1);
        n += tu_curve(p + n, (sim_side)side, 60, -88, 88, 1);
    }
    fit_obs *obs = readings_at(&s, p, n, 3, 0.0016, 21); /* x3: above the step's x2 */
    fit_opts o = {0};
    o.model = SIM_NDF_GAUSS;
    o.hybrid = 0;
    o.check_engine = 1;
    o.fixed_engine = 1;
    fit_result fixed = fit_ok(&s, obs, n, &o);
    o.fixed_engine = 0;
    o.step_only = 1; /* the x4 check after the step would be most of this test's time */
    fit_result r = fit_ok(&s, obs, n, &o);
    double ef = (fixed.params[0].value - 1.0) / fixed.params[0].std, er = (r.params[0].value - 1.0) / r.params[0].std;
    print_message("gauss 1: default %+.2f std (rms %.3g, engine shift %.3g std), stepped %+.2f std (rms %.3g, "
                  "engine shift %.3g std): %s\n", ef, fixed.rms, fixed.engine_shift, er, r.rms, r.engine_shift, r.engine_reason);
    assert_false(fixed.engine_stepped);
    assert_true(fixed.engine_shift > 1.0);
    assert_true(strstr(fixed.engine_reason, "as asked") != NULL);
    assert_true(r.engine_stepped);
    assert_true(r.stepped_from == fixed.engine_shift); /* the same default fit weighed */
    sim_scene at = s;
    at.ndf = r.ndf; /* the resolution follows the fitted density (within a plan's reach) */
    sim_fast_opts d = sim_fast_resolve(&at, &(sim_fast_opts){0});
    assert_true(r.engine.n_mu == 2 * d.n_mu && r.engine.n_out == 2 * d.n_out);
    assert_true(isnan(r.engine_error) && isnan(r.engine_shift)); /* step_only: not checked again */
    assert_true(fabs(ef) > 3.0);            /* the default's bias, beyond its noise */
    assert_true(fabs(er) < 0.5 * fabs(ef)); /* the step takes most of it away */
    assert_true(fabs(er) < 3.0);
    assert_true(r.rms < fixed.rms && r.rms < 1.5);
    /* the shift the check predicted (linearised, in the std at the data's
     * weights, not scaled by the rms) against the move the refit made */
    double unscaled = fixed.params[0].std / (fixed.rms * sqrt((double)n / (double)(n - (size_t)fixed.n_params)));
    double moved = fabs(r.params[0].value - fixed.params[0].value) / unscaled;
    print_message("predicted shift %.3g std, the refit moved %.3g std\n", r.stepped_from, moved);
    assert_true(moved > 0.5 * r.stepped_from && moved < 2.0 * r.stepped_from);
    json_t *root, *e = engine_json(&r, &root);
    assert_true(json_is_true(json_object_get(e, "stepped")));
    assert_true(fabs(json_number_value(json_object_get(e, "stepped_from")) / r.stepped_from - 1) < 1e-9);
    assert_true(json_is_null(json_object_get(e, "shift_std")) && json_is_null(json_object_get(e, "error_vs_x2")));
    assert_true(json_is_null(json_object_get(e, "shift_param")));
    assert_true(strncmp(json_string_value(json_object_get(e, "reason")), "x2", 2) == 0);
    json_decref(root);
    fit_result_free(&fixed);
    fit_result_free(&r);
    free(obs);
    /* a broad lobe at the same noise: the default's error is far below
     * the std, and the fit stays there */
    s.ndf.width = 10.0 * DEG;
    obs = readings_at(&s, p, n, 2, 0.0016, 22); /* x2: above the default, where this fit stays */
    r = fit_ok(&s, obs, n, &o);
    print_message("gauss 10: engine shift %.3g std: %s\n", r.engine_shift, r.engine_reason);
    assert_false(r.engine_stepped);
    assert_true(r.engine_shift < 1.0 && isnan(r.stepped_from));
    at.ndf = r.ndf;
    d = sim_fast_resolve(&at, &(sim_fast_opts){0});
    assert_true(r.engine.n_mu == d.n_mu && r.engine.n_out == d.n_out);
    e = engine_json(&r, &root);
    assert_true(json_is_false(json_object_get(e, "stepped")));
    assert_true(json_is_null(json_object_get(e, "stepped_from")));
    assert_true(fabs(json_number_value(json_object_get(e, "shift_std")) / r.engine_shift - 1) < 1e-9);
    assert_string_equal(json_string_value(json_object_get(e, "shift_param")), "sigma");
    json_decref(root);
    fit_result_free(&r);
    free(obs);
}

/* Unusable input is an error, not a result. */
static void bad_input_is_refused(void **st)
{
    (void)st;
    sim_scene s = tu_scene();
    fit_obs obs[4];
    for (int i = 0; i < 4; i++)
        obs[i] = (fit_obs){{SIM_SIDE_T, 0, (i - 2) * DEG, 0}, 1.0, 0};
    fit_opts o = {0};
    fit_result r;
    char err[FIT_ERRLEN];
    assert_int_equal(fit_run(&s, obs, 2, &o, &r, err, sizeof err), -1);
    obs[1].value = NAN;
    assert_int_equal(fit_run(&s, obs, 4, &o, &r, err, sizeof err), -1);
    assert_non_null(strstr(err, "point 2"));
    obs[1].value = 1.0;
    o.hybrid = SIM_HYBRID_MAX; /* one node too many for the table */
    assert_int_equal(fit_run(&s, obs, 4, &o, &r, err, sizeof err), -1);
    o.hybrid = 0;
    o.threads = -1;
    assert_int_equal(fit_run(&s, obs, 4, &o, &r, err, sizeof err), -1);
    o.threads = 0;
    o.model = 1000; /* not a family of the table */
    assert_int_equal(fit_run(&s, obs, 4, &o, &r, err, sizeof err), -1);
    o.model = FIT_MODEL_AUTO;
    obs[2].p.theta_i = -0.1;
    assert_int_equal(fit_run(&s, obs, 4, &o, &r, err, sizeof err), -1);
    /* flat data: no lobe to start from: a failed result, not a crash */
    obs[2].p.theta_i = 0;
    for (int i = 0; i < 4; i++)
        obs[i].value = 0.0;
    assert_int_equal(fit_run(&s, obs, 4, &o, &r, err, sizeof err), 0);
    assert_int_equal(r.status, FIT_FAILED);
    assert_non_null(strstr(r.message, "lobe"));
    fit_result_free(&r);
}

/* The one rule for readings below zero (fit_reading), at its boundary:
 * exactly 5 std below is still noise and fits as 0, the next double below
 * is an error; without a std nothing below zero is noise. The set form
 * zeroes the noise, drops the errors and keeps the order. */
static void negative_readings_one_rule(void **st)
{
    (void)st;
    const double sd = 0.01, edge = -5 * sd;
    double used = 42;
    assert_int_equal(fit_reading(0.3, sd, &used), FIT_READING_OK);
    assert_true(used == 0.3);
    assert_int_equal(fit_reading(0.0, 0, &used), FIT_READING_OK);
    assert_int_equal(fit_reading(-4.9 * sd, sd, &used), FIT_READING_NOISE);
    assert_true(used == 0.0);
    used = 42;
    assert_int_equal(fit_reading(edge, sd, &used), FIT_READING_NOISE);
    assert_true(used == 0.0);
    used = 42;
    assert_int_equal(fit_reading(nextafter(edge, -INFINITY), sd, &used), FIT_READING_BAD);
    assert_int_equal(fit_reading(-5.1 * sd, sd, &used), FIT_READING_BAD);
    assert_true(used == 42); /* left alone */
    assert_int_equal(fit_reading(-1e-300, 0, NULL), FIT_READING_BAD);  /* no std: no noise to be within */
    assert_int_equal(fit_reading(-1e-300, -1, NULL), FIT_READING_BAD);
    assert_int_equal(fit_reading(NAN, sd, NULL), FIT_READING_BAD);
    assert_int_equal(fit_reading(0.1, INFINITY, NULL), FIT_READING_BAD);
    assert_int_equal(fit_reading(-INFINITY, INFINITY, NULL), FIT_READING_BAD);

    fit_obs o[5];
    const double v[5] = {0.2, -4.9 * sd, -5.1 * sd, 0.1, edge};
    for (int i = 0; i < 5; i++)
        o[i] = (fit_obs){{SIM_SIDE_T, 0, i * DEG, 0}, v[i], sd};
    size_t n = 5;
    assert_int_equal(fit_obs_apply_reading_rule(o, &n), 1);
    assert_int_equal(n, 4);
    const double want[4] = {0.2, 0.0, 0.1, 0.0}, ts[4] = {0, 1, 3, 4};
    for (int i = 0; i < 4; i++) {
        assert_true(o[i].value == want[i]);
        assert_true(o[i].p.theta_s == ts[i] * DEG);
    }
}

/* The hooks. Cancel, raised from the progress hook at the 12th evaluation
 * (as another thread would), stops the fit: only evaluations already under
 * way finish (at most one per Jacobian thread, two here), and fit_run says
 * "cancelled" instead of returning half a fit. The iteration hook counts
 * the result's iterations one by one. */
typedef struct {
    atomic_int calls, at_raise, flag;
    int iterations, out_of_step; /* the iteration hook's: last count, counts that did not follow it */
    double last_rms;
} cancel_probe;

static void count_iterations(void *ctx, int iterations, double rms)
{
    cancel_probe *c = ctx;
    c->out_of_step += iterations != c->iterations + 1 || !(rms > 0) || !isfinite(rms);
    c->iterations = iterations;
    c->last_rms = rms;
}

static void raise_at_12(void *ctx, double rms)
{
    (void)rms;
    cancel_probe *c = ctx;
    if (atomic_fetch_add(&c->calls, 1) + 1 == 12) {
        atomic_store(&c->at_raise, 12);
        atomic_store(&c->flag, 1);
    }
}

static void hooks_cancel_and_count(void **st)
{
    (void)st;
    static const double inc[] = {0, 30, 60};
    sim_point p[600];
    sim_scene s = tu_scene();
    s.ndf.family = SIM_NDF_GAUSS;
    s.ndf.width = 6 * DEG;
    size_t n = plan(p, inc, 3, 1);
    fit_obs *obs = synthesize(&s, p, n, 0.01, 5);
    cancel_probe c;
    atomic_init(&c.calls, 0);
    atomic_init(&c.at_raise, 0);
    atomic_init(&c.flag, 0);
    fit_opts o = {0};
    o.model = SIM_NDF_GAUSS;
    o.hybrid = 0;
    o.threads = 2; /* the evaluations in flight when the flag goes up */
    o.progress = raise_at_12;
    o.progress_ctx = &c;
    o.cancel = &c.flag;
    fit_result r;
    char err[FIT_ERRLEN] = "";
    assert_int_equal(fit_run(&s, obs, n, &o, &r, err, sizeof err), -1);
    assert_string_equal(err, "cancelled");
    print_message("cancelled at evaluation %d, %d evaluated after\n", atomic_load(&c.at_raise),
                  atomic_load(&c.calls) - atomic_load(&c.at_raise));
    assert_int_equal(atomic_load(&c.at_raise), 12);
    assert_true(atomic_load(&c.calls) - 12 <= 2);
    /* the same fit left alone runs well past that point; the iteration
     * hook counts 1, 2, ... up to the result's iterations */
    o.cancel = NULL;
    o.iteration = count_iterations;
    atomic_store(&c.calls, 0);
    c.iterations = c.out_of_step = 0;
    r = fit_ok(&s, obs, n, &o);
    print_message("%d iterations, %d evaluations, rms %.4f at the last iteration, %.4f fitted\n", c.iterations,
                  r.evaluations, c.last_rms, r.rms);
    assert_true(atomic_load(&c.calls) > 20);
    assert_int_equal(r.evaluations, atomic_load(&c.calls));
    assert_true(c.iterations >= 3);
    assert_int_equal(c.iterations, r.iterations);
    assert_int_equal(c.out_of_step, 0);
    assert_true(fabs(r.params[0].value - 6.0) < 0.05);
    fit_result_free(&r);
    free(obs);
}

/* The fit moves each family's width (and theta0 where it applies) within
 * the family table's range, names them as the table does, and reports the
 * table's name. */
static void fit_bounds_are_the_tables(void **st)
{
    (void)st;
    double incid[1] = {0.0};
    for (int i = 0; i < sim_family_count(); i++) {
        const sim_family *f = sim_family_at(i);
        fit_model m;
        fit_model_init(&m, f->id, 1, 0, 0.0, FIT_SCALE_NONE, incid, 1);
        assert_int_equal(m.theta0, f->theta0_fit_max > 0);
        double x[FIT_PARAM_MAX] = {0}, lo, hi;
        x[0] = -60;
        lo = fit_model_value(&m, x, 0, NULL);
        assert_true(fit_model_at_bound(&m, x, 0));
        x[0] = 60;
        hi = fit_model_value(&m, x, 0, NULL);
        assert_true(fit_model_at_bound(&m, x, 0));
        if (fabs(lo - f->fit_min) > 1e-9 * f->fit_min || fabs(hi - f->fit_max) > 1e-9 * f->fit_max)
            fail_msg("%s: the fit's width runs over [%g, %g], the table's is [%g, %g]", f->name, lo, hi, f->fit_min,
                     f->fit_max);
        x[0] = 0;
        assert_false(fit_model_at_bound(&m, x, 0));
        char name[24];
        int angle;
        fit_model_name(&m, 0, name, sizeof name, &angle);
        assert_string_equal(name, f->width_name);
        assert_int_equal(angle, f->unit == SIM_WIDTH_ANGLE);
        if (m.theta0) {
            x[1] = 60;
            assert_true(fabs(fit_model_value(&m, x, 1, NULL) - f->theta0_fit_max) < 1e-9);
            x[1] = -60;
            assert_true(fit_model_value(&m, x, 1, NULL) < 1e-9);
        }
        /* a start far outside the range lands inside it, at its edge */
        fit_model_start(&m, 100 * f->fit_max, 0.0, x);
        double w = fit_model_value(&m, x, 0, NULL);
        assert_true(w <= f->fit_max && w > 0.99 * f->fit_max);
        sim_ndf_spec spec;
        fit_model_apply(&m, x, &spec, NULL);
        assert_int_equal(spec.family, f->id);
        assert_string_equal(fit_family_name(f->id), f->name);
    }
    assert_string_equal(fit_family_name((sim_ndf_family)1000), "unknown");
}

/* The most parameters a fit can have (width, theta0, the largest table,
 * a scale per incidence for the most incidences) fit in its arrays: the
 * sanitizer build sees any write past them. A coarse engine keeps it quick. */
static void the_most_parameters_fit(void **st)
{
    (void)st;
    static fit_obs obs[2 * FIT_CURVE_MAX];
    sim_scene s = tu_scene();
    size_t n = 0;
    for (int i = 0; i < FIT_CURVE_MAX; i++)
        for (int k = 0; k < 2; k++)
            obs[n++] = (fit_obs){{SIM_SIDE_T, i * 1.25 * DEG, (i * 1.25 + 4 * k) * DEG, 0}, 2.0 - k, 0.1};
    fit_opts o = {0};
    o.model = SIM_NDF_GAUSS;
    o.theta0 = 1;
    o.hybrid = SIM_HYBRID_MAX - 1;
    o.scale = FIT_SCALE_PER_INCIDENCE;
    o.max_iter = 1;
    o.start_width = 0.3;
    o.fast = (sim_fast_opts){.n_mu = 4, .n_phi = 8, .n_out = 8, .n_tilt = 2, .det_rule = SIM_CAP_CENTRE, .beam_rule = SIM_CAP_CENTRE, .tol = 1e-3, .splat = SIM_SPLAT_OFF, .n_psi = 8};
    fit_result r = fit_ok(&s, obs, n, &o);
    print_message("%d parameters: %s\n", r.n_params, r.message);
    assert_int_equal(r.n_params, 2 + SIM_HYBRID_MAX - 1 + FIT_CURVE_MAX);
    assert_true(r.n_params <= FIT_PARAM_MAX);
    assert_int_equal(r.hybrid_nodes, SIM_HYBRID_MAX - 1);
    fit_result_free(&r);
}

/* The threads that evaluated the model during a fit (the progress hook
 * runs on whichever thread evaluates). */
typedef struct {
    pthread_mutex_t mu;
    pid_t tid[512];
    int n;
} thread_set;

static void note_thread(void *ctx, double rms)
{
    (void)rms;
    thread_set *t = ctx;
    pid_t me = gettid();
    pthread_mutex_lock(&t->mu);
    int seen = 0;
    for (int i = 0; i < t->n && !seen; i++)
        seen = t->tid[i] == me;
    if (!seen && t->n < 512)
        t->tid[t->n++] = me;
    pthread_mutex_unlock(&t->mu);
}

/* Fit with threads, and count the threads other than this one that
 * evaluated the model. */
static int other_threads(const sim_scene *s, const fit_obs *obs, size_t n, fit_opts o, int threads, fit_result *r)
{
    thread_set t = {PTHREAD_MUTEX_INITIALIZER, {0}, 0};
    o.threads = threads;
    o.progress = note_thread;
    o.progress_ctx = &t;
    *r = fit_ok(s, obs, n, &o);
    int others = 0;
    for (int i = 0; i < t.n; i++)
        others += t.tid[i] != gettid();
    return others;
}

/* The Jacobian's columns run on fit_opts.threads threads, never more than
 * the fit has parameters; 0 means the CPUs this process may run on (its
 * affinity, which taskset, systemd or a container can make fewer than the
 * machine has). The result does not depend on them. */
static void threads_from_opts_and_affinity(void **st)
{
    (void)st;
    sim_point p[200];
    sim_scene s = tu_scene();
    s.ndf.width = 6 * DEG;
    size_t n = tu_curve(p, SIM_SIDE_T, 0, -88, 88, tu_light() ? 8 : 2);
    fit_obs *obs = synthesize(&s, p, n, 0.01, 7);
    fit_opts o = {0};
    o.model = SIM_NDF_GAUSS;
    o.hybrid = 0;
    o.theta0 = 1;
    o.scale = FIT_SCALE_GLOBAL; /* 3 parameters: width, theta0, scale */
    o.max_iter = 4;
    fit_result a, b;
    assert_int_equal(other_threads(&s, obs, n, o, 1, &a), 0);
    assert_int_equal(a.n_params, 3);
    int others = other_threads(&s, obs, n, o, 3, &b);
    print_message("threads 3: %d other threads evaluated\n", others);
    assert_true(others > 0);
    assert_int_equal(a.evaluations, b.evaluations);
    for (int j = 0; j < a.n_params; j++)
        assert_true(a.params[j].value == b.params[j].value && a.params[j].std == b.params[j].std);
    fit_result_free(&a);
    fit_result_free(&b);
    /* one parameter: one column, no other thread however many are allowed */
    fit_opts one = o;
    one.theta0 = 0;
    one.scale = FIT_SCALE_NONE;
    assert_int_equal(other_threads(&s, obs, n, one, 8, &a), 0);
    assert_int_equal(a.n_params, 1);
    fit_result_free(&a);
    /* 0: the affinity's CPUs; pinned to one, the fit stays on this thread */
    cpu_set_t all, first;
    assert_int_equal(sched_getaffinity(0, sizeof all, &all), 0);
    int cpus = CPU_COUNT(&all);
    assert_int_equal(fit_machine_threads(), cpus);
    CPU_ZERO(&first);
    for (int c = 0; c < CPU_SETSIZE; c++)
        if (CPU_ISSET(c, &all)) {
            CPU_SET(c, &first);
            break;
        }
    assert_int_equal(sched_setaffinity(0, sizeof first, &first), 0);
    assert_int_equal(fit_machine_threads(), 1);
    others = other_threads(&s, obs, n, o, 0, &a);
    assert_int_equal(sched_setaffinity(0, sizeof all, &all), 0);
    assert_int_equal(others, 0);
    fit_result_free(&a);
    if (cpus > 1) {
        others = other_threads(&s, obs, n, o, 0, &a);
        print_message("threads 0 on %d CPUs: %d other threads evaluated\n", cpus, others);
        assert_true(others > 0);
        fit_result_free(&a);
    }
    free(obs);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(bad_input_is_refused),
        cmocka_unit_test(negative_readings_one_rule),
        cmocka_unit_test(recovers_known_parameters),
        cmocka_unit_test(hybrid_nodes_only_where_needed),
        cmocka_unit_test(a_poor_base_is_offered_nodes),
        cmocka_unit_test(hard_cases_end_clearly),
        cmocka_unit_test(relative_data_scales),
        cmocka_unit_test(deterministic_and_json),
        cmocka_unit_test(engine_error_estimated),
        cmocka_unit_test(engine_step_when_its_error_exceeds_the_std),
        cmocka_unit_test(hooks_cancel_and_count),
        cmocka_unit_test(fit_bounds_are_the_tables),
        cmocka_unit_test(the_most_parameters_fit),
        cmocka_unit_test(threads_from_opts_and_affinity),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
