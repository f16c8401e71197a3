/* test_ndf.c - normal densities: normalisation against GSL's adaptive
 * integrator, numerical Smith masking against the closed forms, the Smith
 * identity for a density without one, sampling against the density, the
 * hybrid join and its interpolation against GSL's Steffen, the
 * Gauss-Legendre nodes against GSL's tables, the SPEC syntax, and the
 * family table (round trips, refusals that list it, each row's rules). */
#include <gsl/gsl_integration.h>
#include <gsl/gsl_interp.h>

#include "family.h"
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

/* sim_gl against GSL's tabulated orders (high-precision constants), and
 * exact, as a Gauss rule must be, on every polynomial up to degree 2n - 1
 * for every order the library uses. */
static void gauss_legendre_matches_gsl_and_is_exact(void **st)
{
    (void)st;
    static const int tabled[] = {2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 32, 64};
    double x[SIM_GL_MAX], w[SIM_GL_MAX];
    for (size_t k = 0; k < sizeof tabled / sizeof tabled[0]; k++) {
        int n = tabled[k];
        gsl_integration_glfixed_table *t = gsl_integration_glfixed_table_alloc((size_t)n);
        assert_non_null(t);
        sim_gl(n, -1.0, 3.0, x, w);
        for (int i = 0; i < n; i++) {
            double xg, wg;
            gsl_integration_glfixed_point(-1.0, 3.0, (size_t)i, &xg, &wg, t);
            if (fabs(x[i] - xg) > 4e-15 || fabs(w[i] - wg) > 4e-15)
                fail_msg("n %d node %d: %.17g %.17g, GSL %.17g %.17g", n, i, x[i], w[i], xg, wg);
        }
        gsl_integration_glfixed_table_free(t);
    }
    for (int n = 1; n <= SIM_GL_MAX; n++) {
        sim_gl(n, 0.0, 2.0, x, w);
        for (int i = 1; i < n; i++)
            assert_true(x[i] > x[i - 1]);
        for (int d = 0; d <= 2 * n - 1; d++) {
            double sum = 0.0, exact = pow(2.0, d + 1) / (d + 1);
            for (int i = 0; i < n; i++)
                sum += w[i] * pow(x[i], d);
            if (fabs(sum - exact) > 1e-13 * exact)
                fail_msg("n %d: integral of x^%d = %.17g, exact %.17g", n, d, sum, exact);
        }
    }
}

/* A hybrid's multiplier is exp of Steffen's monotone interpolation of the
 * log multipliers: checked against GSL's gsl_interp_steffen on the same
 * nodes, as the ratio to the pure base (normalised beyond the table). */
static void hybrid_multiplier_is_steffen(void **st)
{
    (void)st;
    const char *which[] = {"hybrid:gauss:sigma=4;0:2,1:1.2,2.5:0.4,5:0",
                           "hybrid:cauchy:gamma=3;0:-1,1:0.5,3:0.2,6:0",
                           "hybrid:gauss:sigma=2;0:0.3,0.001:0.5,0.002:-0.2,0.5:0.1,1:0.1,3:0",
                           "hybrid:beckmann:alpha=0.1;0:-3,0.5:2,1:-1,1.5:3,2:-2,2.5:1,3:0.5,4:0.5,5:0"};
    for (size_t k = 0; k < sizeof which / sizeof which[0]; k++) {
        sim_ndf_spec s = spec(which[k]), b = s;
        b.n_nodes = 0;
        sim_ndf d, base;
        char err[SIM_ERRLEN];
        assert_int_equal(sim_ndf_init(&d, &s, 1, err, sizeof err), 0);
        assert_int_equal(sim_ndf_init(&base, &b, 1, err, sizeof err), 0);
        int n = s.n_nodes;
        gsl_interp *ip = gsl_interp_alloc(gsl_interp_steffen, (size_t)n);
        assert_non_null(ip);
        assert_int_equal(gsl_interp_init(ip, s.node_tilt, s.node_logmul, (size_t)n), 0);
        double beyond = s.node_tilt[n - 1] + 0.5 * DEG;
        double r_end = sim_ndf_D(&d, cos(beyond)) / sim_ndf_D(&base, cos(beyond));
        for (int i = 1; i < 2000; i++) {
            /* the library sees the tilt through acos(cos): compare there */
            double th = acos(cos(s.node_tilt[n - 1] * i / 2000.0));
            if (th <= s.node_tilt[0] || th >= s.node_tilt[n - 1])
                continue;
            double got = sim_ndf_D(&d, cos(th)) / sim_ndf_D(&base, cos(th)) / r_end;
            double want = exp(gsl_interp_eval(ip, s.node_tilt, s.node_logmul, th, NULL));
            if (fabs(got - want) > 1e-11 * want)
                fail_msg("%s at %.6f deg: multiplier %.15g, GSL's Steffen %.15g", which[k], th / DEG, got, want);
        }
        gsl_interp_free(ip);
        sim_ndf_free(&d);
        sim_ndf_free(&base);
    }
}

/* A width of the family in its text unit (degrees or alpha). */
static double text_width(const sim_family *f, double w) { return f->unit == SIM_WIDTH_ANGLE ? w / DEG : w; }

/* Every row: found by its name and its enum, listed in table order, its
 * SPEC round-trips (name -> family -> name), its ranges hold; names not in
 * the table are refused with a message listing the table. */
static void family_table_round_trips(void **st)
{
    (void)st;
    char list[256], err[SIM_ERRLEN], text[160], back[160];
    sim_family_list(list, sizeof list, ", ");
    int n = sim_family_count();
    assert_true(n >= 1);
    size_t at = 0;
    for (int i = 0; i < n; i++) {
        const sim_family *f = sim_family_at(i);
        assert_non_null(f);
        assert_ptr_equal(sim_family_find(f->name), f);
        assert_ptr_equal(sim_family_of(f->id), f);
        for (int j = 0; j < i; j++) {
            assert_string_not_equal(sim_family_at(j)->name, f->name);
            assert_int_not_equal(sim_family_at(j)->id, f->id);
        }
        const char *p = strstr(list + at, f->name);
        if (!p || (i > 0 && strncmp(p - 2, ", ", 2)))
            fail_msg("'%s' does not list %s in table order", list, f->name);
        at = (size_t)(p - list) + strlen(f->name);
        assert_true(0 < f->fit_min && f->fit_min < f->fit_max && f->fit_max <= f->width_max);
        /* name -> family -> name, with theta0 where it applies */
        double w = sqrt(f->fit_min * f->fit_max);
        int th0 = f->theta0_fit_max > 0;
        snprintf(text, sizeof text, "%s:%s=%.17g%s", f->name, f->width_name, text_width(f, w), th0 ? ",theta0=7" : "");
        sim_ndf_spec s = spec(text), s2;
        assert_int_equal(s.family, f->id);
        assert_true(fabs(s.width - w) < 1e-12 * w);
        assert_true(fabs(s.theta0 - (th0 ? 7 * DEG : 0)) < 1e-12);
        assert_true(fabs(sim_ndf_tilt_scale(&s) - f->tilt_scale(w)) < 1e-15);
        sim_ndf_format(&s, back, sizeof back);
        assert_int_equal(strncmp(back, f->name, strlen(f->name)), 0);
        assert_int_equal(sim_ndf_parse(back, &s2, err, sizeof err), 0);
        assert_int_equal(s2.family, f->id);
        assert_true(fabs(s2.width - w) < 1e-9 * w);
        /* the SPEC range is the table's: the largest width in, beyond it out */
        snprintf(text, sizeof text, "%s:%s=%.17g", f->name, f->width_name, text_width(f, f->width_max));
        assert_int_equal(sim_ndf_parse(text, &s2, err, sizeof err), 0);
        snprintf(text, sizeof text, "%s:%s=%.17g", f->name, f->width_name, 1.01 * text_width(f, f->width_max));
        assert_int_equal(sim_ndf_parse(text, &s2, err, sizeof err), -1);
        assert_non_null(strstr(err, f->width_name));
        snprintf(text, sizeof text, "%s:%s=1,theta0=5", f->name, f->width_name);
        assert_int_equal(sim_ndf_parse(text, &s2, err, sizeof err), th0 ? 0 : -1);
    }
    assert_null(sim_family_at(-1));
    assert_null(sim_family_at(n));
    assert_null(sim_family_find("nosuch"));
    assert_null(sim_family_find(""));
    assert_null(sim_family_find(NULL));
    assert_null(sim_family_find("GAUSS"));
    assert_null(sim_family_of((sim_ndf_family)1000));
    /* unknown: refused, the message lists the table */
    sim_ndf_spec s;
    const char *unknown[] = {"nosuch:w=1", "lorentz:gamma=2", "hybrid:spline:k=1;0:1,2:0"};
    for (size_t i = 0; i < sizeof unknown / sizeof unknown[0]; i++) {
        assert_int_equal(sim_ndf_parse(unknown[i], &s, err, sizeof err), -1);
        if (!strstr(err, list))
            fail_msg("'%s': '%s' does not list the families '%s'", unknown[i], err, list);
    }
    /* a struct naming no family is refused too, not read past the table */
    s = spec("gauss:sigma=3");
    s.family = (sim_ndf_family)1000;
    sim_ndf d;
    assert_int_equal(sim_ndf_init(&d, &s, 1, err, sizeof err), -1);
    assert_true(strlen(err) > 5);
    char buf[64];
    sim_ndf_format(&s, buf, sizeof buf);
    assert_int_equal(sim_ndf_parse(buf, &s, err, sizeof err), -1);
}

/* Each row's rules, checked on its own shape: the guess rule's width puts
 * the density at half its peak at the half width (in slope space, D cos^4,
 * for slope widths), the support cuts where the shape is below 1e-15 of its
 * peak, and the shape is finite and >= 0 over the whole SPEC range. */
static void family_rules_hold_on_their_shapes(void **st)
{
    (void)st;
    for (int i = 0; i < sim_family_count(); i++) {
        const sim_family *f = sim_family_at(i);
        int slope = f->unit == SIM_WIDTH_SLOPE;
        for (double hw = 0.1; hw <= 40; hw *= 2) {
            double w = f->guess(hw * DEG), c = cos(hw * DEG);
            double r = f->shape(hw * DEG, c, w, 0.0) / f->shape(0.0, 1.0, w, 0.0) * (slope ? pow(c, 4) : 1.0);
            if (fabs(r - 0.5) > 1e-9)
                fail_msg("%s: guess(%g deg) = %g, the density there is %g of its peak", f->name, hw, w, r);
        }
        double widths[] = {f->fit_min, sqrt(f->fit_min * f->fit_max), f->fit_max, f->width_max};
        for (int k = 0; k < 4; k++) {
            double w = widths[k], peak = f->shape(0.0, 1.0, w, 0.0);
            assert_true(isfinite(peak) && peak > 0);
            for (double th = 0; th <= 90.0; th += 0.25) {
                double v = f->shape(th * DEG, cos(th * DEG), w, 0.0);
                if (!isfinite(v) || v < 0)
                    fail_msg("%s width %g: shape %g at %g deg", f->name, w, v, th);
            }
            if (f->support && f->support(w, 0.0) < 0.5 * M_PI) {
                double t = f->support(w, 0.0), c = cos(t);
                double r = f->shape(t, c, w, 0.0) / peak * (slope ? pow(c, 4) : 1.0);
                if (!(r < 1e-15))
                    fail_msg("%s width %g: %g of the peak at the support %g deg", f->name, w, r, t / DEG);
            }
        }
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
        cmocka_unit_test(gauss_legendre_matches_gsl_and_is_exact),
        cmocka_unit_test(hybrid_multiplier_is_steffen),
        cmocka_unit_test(family_table_round_trips),
        cmocka_unit_test(family_rules_hold_on_their_shapes),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
