/* test_ndf.c - normal densities: normalisation against GSL's adaptive
 * integrator, numerical Smith masking against the closed forms, the Smith
 * identity for a density without one, sampling against the density, the
 * hybrid join, and the SPEC syntax. */
#include <gsl/gsl_integration.h>

#include "ndf.h"
#include "testutil.h"

static sim_ndf_spec spec(const char *text)
{
    sim_ndf_spec s;
    char err[SIM_ERRLEN];
    if (sim_ndf_parse(text, &s, err, sizeof err))
        fail_msg("parse %s: %s", text, err);
    return s;
}

static sim_ndf prepared(const char *text, int shadowing)
{
    sim_ndf d;
    char err[SIM_ERRLEN];
    sim_ndf_spec s = spec(text);
    if (sim_ndf_init(&d, &s, shadowing, err, sizeof err))
        fail_msg("init %s: %s", text, err);
    return d;
}

static double norm_f(double th, void *p)
{
    return 2.0 * M_PI * sim_ndf_D(p, cos(th)) * cos(th) * sin(th);
}

static const char *families[] = {
    "gauss:sigma=0.5", "gauss:sigma=10", "gauss:sigma=40", "gauss:sigma=5,theta0=20", "cauchy:gamma=0.5",
    "cauchy:gamma=5", "cauchy:gamma=30,theta0=10", "beckmann:alpha=0.05", "beckmann:alpha=0.6", "ggx:alpha=0.02",
    "ggx:alpha=0.7", "hybrid:gauss:sigma=5;0:1.5,2:0.8,4:0", "hybrid:cauchy:gamma=3;0:-1,1:0.5,3:0.2,6:0",
};

static void normalised(void **st)
{
    (void)st;
    gsl_integration_workspace *ws = gsl_integration_workspace_alloc(2000);
    for (size_t i = 0; i < sizeof families / sizeof families[0]; i++) {
        sim_ndf d = prepared(families[i], 1);
        gsl_function f = {norm_f, &d};
        double r, e, pts[] = {0.0, d.spec.theta0 > 0 ? d.spec.theta0 : 1e-3, M_PI / 2};
        gsl_integration_qagp(&f, pts, 3, 1e-12, 1e-10, 2000, ws, &r, &e);
        if (fabs(r - 1.0) > 1e-6)
            fail_msg("%s: integral of D cos = %.9f", families[i], r);
        sim_ndf_free(&d);
    }
    gsl_integration_workspace_free(ws);
}

/* A hybrid whose multipliers are all 1 has the base's D but no closed-form
 * masking: its numerical Lambda must match the base's closed form. */
static void lambda_numeric_matches_closed_form(void **st)
{
    (void)st;
    const char *pairs[][2] = {{"beckmann:alpha=0.3", "hybrid:beckmann:alpha=0.3;0:0,5:0"},
                              {"beckmann:alpha=0.05", "hybrid:beckmann:alpha=0.05;0:0,1:0"},
                              {"ggx:alpha=0.4", "hybrid:ggx:alpha=0.4;0:0,5:0"}};
    for (int p = 0; p < 3; p++) {
        sim_ndf a = prepared(pairs[p][0], 1), b = prepared(pairs[p][1], 1);
        assert_int_equal(a.lambda_table, 0);
        assert_int_equal(b.lambda_table, 1);
        for (double t = 0; t < 89.9; t += 0.37) {
            double ga = sim_ndf_g1(&a, cos(t * DEG)), gb = sim_ndf_g1(&b, cos(t * DEG));
            if (fabs(ga - gb) > 2e-4)
                fail_msg("%s at %.2f deg: G1 closed %.6f numeric %.6f", pairs[p][0], t, ga, gb);
        }
        sim_ndf_free(&a);
        sim_ndf_free(&b);
    }
}

/* Smith: integral G1(v,m) <v,m>+ D(m) d omega_m = cos theta_v, by a 2D
 * integral over m done here, not by the library's azimuth closed form. */
struct smith { sim_ndf *d; sim_vec v; };
static double smith_f(sim_vec m, double wt, void *p)
{
    struct smith *s = p;
    (void)wt;
    double vm = sim_dot(s->v, m);
    if (m.z <= 0 || vm <= 0)
        return 0.0;
    return sim_ndf_g1(s->d, s->v.z) * vm * sim_ndf_D(s->d, m.z);
}

static void smith_identity(void **st)
{
    (void)st;
    const char *which[] = {"gauss:sigma=20", "cauchy:gamma=10", "gauss:sigma=15,theta0=20"};
    for (int i = 0; i < 3; i++) {
        sim_ndf d = prepared(which[i], 1);
        for (double t = 0; t <= 88; t += 11) {
            struct smith s = {&d, sim_v(sin(t * DEG), 0, cos(t * DEG))};
            double I = tu_sphere(smith_f, &s, sim_v(0, 0, 1), d.tilt_scale / 4, 24, 192);
            if (fabs(I - cos(t * DEG)) > 2e-3 * fmax(cos(t * DEG), 0.05))
                fail_msg("%s at %g deg: %.6f vs cos %.6f", which[i], t, I, cos(t * DEG));
        }
        sim_ndf_free(&d);
    }
}

static void shadowing_off_is_one(void **st)
{
    (void)st;
    sim_ndf d = prepared("gauss:sigma=30", 0);
    assert_true(sim_ndf_g1(&d, 0.01) == 1.0);
    sim_ndf_free(&d);
}

/* Sampling: weighted sample means equal integrals against D(m)(m.n). */
static void sampling_matches_density(void **st)
{
    (void)st;
    const char *which[] = {"gauss:sigma=1", "cauchy:gamma=8", "beckmann:alpha=0.4", "hybrid:gauss:sigma=5;0:1,3:0"};
    for (int i = 0; i < 4; i++) {
        sim_ndf d = prepared(which[i], 1);
        char err[SIM_ERRLEN];
        assert_int_equal(sim_ndf_prepare_sampling(&d, err, sizeof err), 0);
        double s1 = 0, s2 = 0;
        const int N = 200000;
        unsigned long long x = 88172645463325252ull;
        for (int k = 0; k < N; k++) {
            double u[2];
            for (int j = 0; j < 2; j++)
                u[j] = tu_uniform(&x);
            double w;
            sim_vec m = sim_ndf_sample(&d, u[0], u[1], &w);
            s1 += w;
            s2 += w * (1.0 - m.z); /* a moment that depends on the lobe width */
        }
        s1 /= N;
        s2 /= N;
        /* reference: integral (1 - cos) D cos d omega, midpoint rule */
        double r = 0, h = (M_PI / 2) / 200000;
        for (int k = 0; k < 200000; k++) {
            double th = (k + 0.5) * h;
            r += 2 * M_PI * sim_ndf_D(&d, cos(th)) * cos(th) * sin(th) * (1 - cos(th)) * h;
        }
        if (fabs(s1 - 1.0) > 0.01 || fabs(s2 - r) > 0.02 * r)
            fail_msg("%s: E[w] = %.4f, E[w(1-cos)] = %.5g vs %.5g", which[i], s1, s2, r);
        sim_ndf_free(&d);
    }
}

static void hybrid_join_is_continuous(void **st)
{
    (void)st;
    sim_ndf d = prepared("hybrid:gauss:sigma=4;0:2,1:1.2,2.5:0.4,5:0", 1);
    double a = sim_ndf_D(&d, cos(5.0 * DEG - 1e-7)), b = sim_ndf_D(&d, cos(5.0 * DEG + 1e-7));
    assert_true(fabs(a - b) < 1e-4 * a);
    /* and the multiplier is where the nodes say, relative to the base */
    sim_ndf base = prepared("gauss:sigma=4", 1);
    double r0 = sim_ndf_D(&d, 1.0) / sim_ndf_D(&base, 1.0);
    double r5 = sim_ndf_D(&d, cos(6 * DEG)) / sim_ndf_D(&base, cos(6 * DEG));
    assert_true(fabs(r0 / r5 - exp(2.0)) < 1e-9 * exp(2.0));
    sim_ndf_free(&d);
    sim_ndf_free(&base);
}

static void spec_round_trip_and_errors(void **st)
{
    (void)st;
    for (size_t i = 0; i < sizeof families / sizeof families[0]; i++) {
        sim_ndf_spec a = spec(families[i]), b;
        char buf[512], err[SIM_ERRLEN];
        sim_ndf_format(&a, buf, sizeof buf);
        assert_int_equal(sim_ndf_parse(buf, &b, err, sizeof err), 0);
        assert_int_equal(a.family, b.family);
        assert_true(fabs(a.width - b.width) < 1e-12 && fabs(a.theta0 - b.theta0) < 1e-12);
        assert_int_equal(a.n_nodes, b.n_nodes);
    }
    const char *bad[] = {"", "gauss", "gauss:sigma=", "gauss:sigma=-1", "gauss:sigma=91", "gauss:width=3",
                         "lorentz:gamma=2", "beckmann:alpha=0", "gauss:sigma=5,theta0=95", "gauss:sigma=nan",
                         "hybrid:gauss:sigma=5", "hybrid:gauss:sigma=5;0:1", "hybrid:gauss:sigma=5;0:1,2:0.5",
                         "hybrid:gauss:sigma=5;2:1,1:0", "hybrid:gauss:sigma=5;0:x,1:0", "ggx:alpha=0.1,theta0=3",
                         "gauss:sigma=5x"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        sim_ndf_spec s;
        char err[SIM_ERRLEN] = "";
        if (sim_ndf_parse(bad[i], &s, err, sizeof err) == 0)
            fail_msg("'%s' was accepted", bad[i]);
        assert_true(strlen(err) > 5);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(normalised),
        cmocka_unit_test(lambda_numeric_matches_closed_form),
        cmocka_unit_test(smith_identity),
        cmocka_unit_test(shadowing_off_is_one),
        cmocka_unit_test(sampling_matches_density),
        cmocka_unit_test(hybrid_join_is_continuous),
        cmocka_unit_test(spec_round_trip_and_errors),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
