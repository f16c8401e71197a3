/* test_select.c - the fit's model selection on data the default engine
 * did not make: Monte Carlo measurements (tests/data, made by
 * tests/data/make_mc.sh; their std is the noise), the independent
 * reference solver's plate (tests/data/make_ref.sh) and the fast engine at
 * four times every resolution, both with noise added. A fit of data its own
 * engine made passes while the engine's error hides in the noise; here the
 * engine's error is part of what the fit sees, as with a real sample. */
#include "testutil.h"

#include "fit.h"
#include "measure_csv.h"

/* 3 incidences, T and R, -88 to 88 deg every 2 deg: the fixtures' plan. */
static size_t plan(sim_point *p)
{
    static const double inc[] = {0, 30, 60};
    size_t n = 0;
    for (int i = 0; i < 3; i++)
        for (int s = 0; s < 2; s++)
            n += tu_curve(p + n, (sim_side)s, inc[i], -88, 88, 2);
    return n;
}

static double gauss_noise(unsigned long long *x)
{
    double u1 = fmax(tu_uniform(x), 1e-300), u2 = tu_uniform(x);
    return sqrt(-2.0 * log(u1)) * cos(2.0 * M_PI * u2);
}

/* truth measured by the fast engine at scale times its default resolution,
 * relative noise eps and a dark floor of eps / 1000 of the peak in the std. */
static fit_obs *engine_data(const char *truth, double scale, double eps, unsigned long long seed, size_t *n)
{
    static sim_point p[600];
    *n = plan(p);
    sim_scene s = tu_scene();
    char err[SIM_ERRLEN];
    assert_int_equal(sim_ndf_parse(truth, &s.ndf, err, sizeof err), 0);
    /* the last truth's values are kept: two tests fit the same x4 data */
    static char last[128];
    static double lastscale, kept[600];
    sim_result r = {0};
    if (strcmp(last, truth) || lastscale != scale) {
        sim_opts o = {0};
        o.fast.scale = scale;
        sim_result fresh = tu_run(&s, &o, p, *n);
        memcpy(kept, fresh.bsdf, sizeof(double) * *n);
        sim_result_free(&fresh);
        snprintf(last, sizeof last, "%s", truth);
        lastscale = scale;
    }
    r.bsdf = kept;
    fit_obs *obs = malloc(sizeof(fit_obs) * *n);
    assert_non_null(obs);
    double peak = 0.0, reach = s.detector + s.divergence + 1e-9;
    for (size_t i = 0; i < *n; i++)
        if (!(p[i].side == SIM_SIDE_R && fabs(p[i].theta_s - p[i].theta_i) <= reach))
            peak = fmax(peak, r.bsdf[i]);
    unsigned long long x = seed;
    for (size_t i = 0; i < *n; i++) {
        obs[i].p = p[i];
        obs[i].std = eps * r.bsdf[i] + 1e-3 * eps * peak;
        obs[i].value = fmax(0.0, r.bsdf[i] * (1.0 + eps * gauss_noise(&x)));
    }
    return obs;
}

static fit_result auto_fit_scene(const sim_scene *sc, const fit_obs *obs, size_t n, int model)
{
    sim_scene s = *sc;
    fit_opts o = {0};
    o.model = model;
    o.hybrid = FIT_HYBRID_AUTO;
    fit_result r;
    char err[FIT_ERRLEN], spec[512];
    if (fit_run(&s, obs, n, &o, &r, err, sizeof err))
        fail_msg("fit_run: %s", err);
    sim_ndf_format(&r.ndf, spec, sizeof spec);
    print_message("-> %s, rms %.3f, %d nodes, %d evals, %.0f ms\n   %s\n   %s\n", spec, r.rms, r.hybrid_nodes,
                  r.evaluations, r.time_ms, r.model_reason, r.hybrid_reason);
    assert_int_not_equal(r.status, FIT_FAILED);
    return r;
}

static fit_result auto_fit(const fit_obs *obs, size_t n, int model)
{
    sim_scene s = tu_scene();
    return auto_fit_scene(&s, obs, n, model);
}

/* A fixture's noiseless values with relative noise eps added and the std
 * engine_data gives. */
static fit_obs *fixture_data(const char *file, double eps, unsigned long long seed, size_t *n)
{
    fit_obs *obs;
    char err[256];
    if (measure_csv_read(file, "T,R", &obs, n, err, sizeof err))
        fail_msg("%s", err);
    double peak = 0.0;
    for (size_t i = 0; i < *n; i++)
        peak = fmax(peak, obs[i].value);
    unsigned long long x = seed;
    for (size_t i = 0; i < *n; i++) {
        double v = obs[i].value;
        obs[i].std = eps * v + 1e-3 * eps * peak;
        obs[i].value = fmax(0.0, v * (1.0 + eps * gauss_noise(&x)));
    }
    return obs;
}

/* The kept family has the lowest BIC of those refitted at the default
 * resolution, and is marked so; a family screened out is never the one
 * kept: by its first-order start when that chi2 is far above the lowest
 * family's there, by the coarse pass when its coarse chi2 is far above the
 * kept one's. */
static void assert_lowest_bic_kept(const fit_result *r)
{
    int kept = -1;
    for (int k = 0; k < r->n_families; k++)
        if (r->families[k].kept) {
            assert_int_equal(kept, -1);
            kept = k;
        }
    assert_true(kept >= 0);
    assert_false(r->families[kept].screened);
    assert_string_equal(r->families[kept].model, r->model);
    double first_low = INFINITY;
    for (int k = 0; k < r->n_families; k++)
        if (r->families[k].ok && isfinite(r->families[k].first_chi2))
            first_low = fmin(first_low, r->families[k].first_chi2);
    for (int k = 0; k < r->n_families; k++) {
        if (!r->families[k].ok)
            continue;
        if (r->families[k].screened == FIT_SCREEN_FIRST)
            assert_true(r->families[k].first_chi2 > 10.0 * first_low);
        else if (r->families[k].screened)
            assert_true(r->families[k].chi2 > 10.0 * r->families[kept].chi2);
        else
            assert_true(r->families[kept].bic <= r->families[k].bic);
    }
}

/* A detector's dark floor on top of the Monte Carlo std, which counts
 * photons only (in the far tails, 1e-8 of the peak, it is tiny): 5e-6 of
 * the peak, the floor engine_data gives its 0.5 % data. Without it the
 * fit would weigh points where the engine's absolute error, about 1e-5 of
 * the peak, is thousands of std (README: accuracy). */
static void add_dark_floor(fit_obs *obs, size_t n)
{
    sim_scene s = tu_scene();
    double peak = 0.0, reach = s.detector + s.divergence + 1e-9;
    for (size_t i = 0; i < n; i++)
        if (!(obs[i].p.side == SIM_SIDE_R && fabs(obs[i].p.theta_s - obs[i].p.theta_i) <= reach))
            peak = fmax(peak, obs[i].value);
    for (size_t i = 0; i < n; i++)
        obs[i].std = hypot(obs[i].std, 5e-6 * peak);
}

/* Pure lobes measured by the Monte Carlo engine (about 0.5 % noise): the
 * right family, no table, and the width within 2 %. */
static void mc_pure_lobes_keep_no_nodes(void **st)
{
    (void)st;
    static const struct { const char *file, *family; double width; } c[] = {
        {"tests/data/mc_gauss_sigma_8.csv", "gauss", 8.0},
        {"tests/data/mc_cauchy_gamma_5.csv", "cauchy", 5.0},
    };
    for (size_t k = 0; k < (tu_light() ? 1 : 2); k++) {
        fit_obs *obs;
        size_t n;
        char err[256];
        if (measure_csv_read(c[k].file, "T,R", &obs, &n, err, sizeof err))
            fail_msg("%s", err);
        add_dark_floor(obs, n);
        print_message("%s ", c[k].file);
        fit_result r = auto_fit(obs, n, FIT_MODEL_AUTO);
        assert_string_equal(r.model, c[k].family);
        assert_int_equal(r.hybrid_nodes, 0);
        assert_int_equal(r.n_families, 4);
        assert_lowest_bic_kept(&r);
        assert_true(fabs(r.params[0].value - c[k].width) < 0.02 * c[k].width);
        fit_result_free(&r);
        free(obs);
    }
}

/* The same from the engine at x4 with 0.5 % noise. */
static void x4_pure_lobes_keep_no_nodes(void **st)
{
    (void)st;
    static const char *truth[] = {"gauss:sigma=8", "cauchy:gamma=5"};
    static const char *family[] = {"gauss", "cauchy"};
    for (int k = 0; k < (tu_light() ? 1 : 2); k++) {
        size_t n;
        fit_obs *obs = engine_data(truth[k], tu_light() ? 2.0 : 4.0, 0.005, 31 + k, &n);
        print_message("%s at x4 ", truth[k]);
        fit_result r = auto_fit(obs, n, FIT_MODEL_AUTO);
        assert_string_equal(r.model, family[k]);
        assert_int_equal(r.hybrid_nodes, 0);
        assert_lowest_bic_kept(&r);
        fit_result_free(&r);
        free(obs);
    }
}

/* A gauss with a near-specular bump (multiplier e^1.2 at tilt 0): nodes
 * kept, the bump recovered. */
static void a_bump_is_kept_and_recovered(void **st)
{
    (void)st;
    size_t n;
    fit_obs *obs = engine_data("hybrid:gauss:sigma=8;0:1.2,2:0.6,4:0", tu_light() ? 2.0 : 4.0, 0.005, 7, &n);
    fit_result r = auto_fit(obs, n, FIT_MODEL_AUTO);
    assert_string_equal(r.model, "gauss");
    assert_true(r.hybrid_nodes >= 2);
    assert_true(fabs(r.ndf.node_logmul[0] - 1.2) < 0.15);
    assert_true(r.rms < 1.5);
    fit_result_free(&r);
    free(obs);
}

/* Independent data of a Beckmann alpha 0.3 face, 1 % noise: auto finds the
 * family (a gauss and cauchy only fit ended at 15.7 times the noise and
 * patched it with a table) and needs no table; alpha within 1 %. First the
 * engine at x4, then the reference solver's plate (point detector, as the
 * reference models it), which shares no kernel code with the engine. */
static void auto_finds_the_family(void **st)
{
    (void)st;
    if (tu_light())
        skip();
    for (int src = 0; src < 2; src++) {
        size_t n;
        sim_scene s = tu_scene();
        fit_obs *obs;
        if (src == 0)
            obs = engine_data("beckmann:alpha=0.3", 4.0, 0.01, 5, &n);
        else {
            s.detector = 0.0;
            obs = fixture_data("tests/data/ref_beckmann_alpha_0.3.csv", 0.01, 5, &n);
        }
        print_message("%s ", src ? "reference solver" : "x4");
        fit_result r = auto_fit_scene(&s, obs, n, FIT_MODEL_AUTO);
        assert_string_equal(r.model, "beckmann");
        assert_int_equal(r.hybrid_nodes, 0);
        assert_true(r.rms < 1.3);
        assert_true(fabs(r.params[0].value - 0.3) < 0.003);
        assert_lowest_bic_kept(&r);
        fit_result_free(&r);
        free(obs);
    }
}

/* A family that cannot describe the data (gauss on the Beckmann face)
 * gets tables; each larger one starts from the last kept one's solution
 * and so never ends with a higher chi2. */
static void larger_tables_never_end_higher(void **st)
{
    (void)st;
    if (tu_light())
        skip();
    size_t n;
    fit_obs *obs = engine_data("beckmann:alpha=0.3", 4.0, 0.01, 5, &n);
    fit_result r = auto_fit(obs, n, SIM_NDF_GAUSS);
    assert_true(r.n_tables >= 2);
    assert_int_equal(r.tables[0].nodes, 0);
    for (int k = 0; k + 1 < r.n_tables; k++) {
        print_message("  %d nodes: chi2 %.2f BIC %.2f%s\n", r.tables[k + 1].nodes, r.tables[k + 1].chi2,
                      r.tables[k + 1].bic, r.tables[k + 1].kept ? " kept" : "");
        assert_true(r.tables[k + 1].nodes > r.tables[k].nodes);
        assert_true(r.tables[k + 1].chi2 <= r.tables[k].chi2 * (1.0 + 1e-6));
    }
    fit_result_free(&r);
    free(obs);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(mc_pure_lobes_keep_no_nodes),
        cmocka_unit_test(x4_pure_lobes_keep_no_nodes),
        cmocka_unit_test(a_bump_is_kept_and_recovered),
        cmocka_unit_test(auto_finds_the_family),
        cmocka_unit_test(larger_tables_never_end_higher),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
