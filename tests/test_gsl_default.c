/* test_gsl_default.c - sim/ and fit/ under GSL's default error handler,
 * which aborts the process: this program never turns it off, so a GSL
 * error reached anywhere on these inputs kills it (and the test fails).
 * The simulator runs the hard cases of DESIGN.md section 4 (near-specular
 * lobes of 0.5 deg, very rough faces, grazing 75-89 deg, n near 1, high n,
 * theta0 != 0, thick absorbing plates, hybrid tables with close nodes, a
 * detector on the delta), both engines, every value finite and >= 0; the
 * ndf parser and preparation take every edge of their ranges; the fit runs
 * the inputs that used to reach GSL's error paths (fewer points than
 * parameters; a model flat at the start, where GSL's QR solver is asked for
 * a rank-0 solution). At the end the handler is still the default: no
 * library changed the process's state. */
#include <gsl/gsl_errno.h>

#include "fit.h"
#include "ndf.h"
#include "testutil.h"

typedef struct {
    const char *what, *ndf;
    double n, thickness, absorption;
    sim_rough_face rough;
    int shadowing;
    double detector_deg, divergence_deg;
    int grazing; /* every incidence up to 89 deg, else 0, 80 and 89 */
} hard_case;

/* (The fast engine takes minutes on a rough front face with n near 1 and
 * with hybrid nodes closer than 0.5 deg: those run on the back face here.
 * Shadowing off diverges at oblique incidence by design, see the README.) */
static const hard_case cases[] = {
    {"near-specular gauss 0.5", "gauss:sigma=0.5", 1.5, 2, 0, SIM_ROUGH_BACK, 1, 0.5, 0.1, 1},
    {"near-specular cauchy 0.5, front", "cauchy:gamma=0.5", 1.5, 2, 0, SIM_ROUGH_FRONT, 1, 0.5, 0, 0},
    {"near-specular beckmann", "beckmann:alpha=0.005", 1.5, 2, 0, SIM_ROUGH_BACK, 1, 0.2, 0, 0},
    {"very rough beckmann 1", "beckmann:alpha=1", 1.5, 2, 0, SIM_ROUGH_BACK, 1, 0.5, 0, 1},
    {"very rough beckmann 3, front", "beckmann:alpha=3", 1.5, 2, 0, SIM_ROUGH_FRONT, 1, 0.5, 0, 1},
    {"very rough ggx 2", "ggx:alpha=2", 1.5, 2, 0, SIM_ROUGH_BACK, 1, 0.5, 0, 0},
    {"very rough ggx 3, front", "ggx:alpha=3", 1.5, 2, 0, SIM_ROUGH_FRONT, 1, 0.5, 0, 0},
    {"gauss 60", "gauss:sigma=60", 1.5, 2, 0, SIM_ROUGH_BACK, 1, 0.5, 0, 0},
    {"n near 1", "gauss:sigma=5", 1.01, 2, 0, SIM_ROUGH_BACK, 1, 0.5, 0.1, 1},
    {"n near 1, cauchy", "cauchy:gamma=2", 1.01, 2, 0, SIM_ROUGH_BACK, 1, 0.5, 0, 0},
    {"high n", "gauss:sigma=10", 2.4, 2, 0, SIM_ROUGH_BACK, 1, 0.5, 0, 1},
    {"high n, front, rough", "ggx:alpha=0.5", 2.4, 2, 0, SIM_ROUGH_FRONT, 1, 0.5, 0.1, 0},
    {"theta0", "gauss:sigma=5,theta0=20", 1.5, 2, 0, SIM_ROUGH_BACK, 1, 0.5, 0, 0},
    {"theta0 cauchy, front", "cauchy:gamma=3,theta0=45", 1.5, 2, 0, SIM_ROUGH_FRONT, 1, 0.5, 0, 0},
    {"thick absorbing", "gauss:sigma=10", 1.5, 100, 5, SIM_ROUGH_BACK, 1, 0.5, 0, 0},
    {"thickest, most absorbing, front", "cauchy:gamma=5", 1.5, 1000, 1000, SIM_ROUGH_FRONT, 1, 0.5, 0, 0},
    {"hybrid, close nodes", "hybrid:gauss:sigma=3;0:1,0.001:0.9,0.002:-0.5,1:0.2,4:0", 1.5, 2, 0, SIM_ROUGH_BACK, 1,
     0.5, 0, 1},
    {"hybrid, 16 nodes", "hybrid:cauchy:gamma=1;0:2,0.01:-2,0.02:2,0.03:-1,0.04:0.5,0.5:0.3,0.6:-0.3,0.7:0.1,0.8:0,"
     "0.9:0.4,1:-0.4,1.1:0.2,1.2:0,1.3:0.1,1.4:0.05,2:0", 1.5, 2, 0, SIM_ROUGH_BACK, 1, 0.2, 0, 0},
    {"hybrid, front", "hybrid:gauss:sigma=3;0:1,0.5:0.9,1:-0.5,2:0.2,4:0", 1.5, 2, 0, SIM_ROUGH_FRONT, 1, 0.5, 0, 0},
    {"hybrid, strong multipliers", "hybrid:beckmann:alpha=0.1;0:5,0.1:-5,0.2:0", 1.5, 2, 0, SIM_ROUGH_BACK, 1, 0.5, 0,
     0},
    {"point detector", "gauss:sigma=2", 1.5, 2, 0, SIM_ROUGH_BACK, 1, 0, 0, 0},
};

/* Angles up to +-89 on both sides and the delta's own direction (ts = ti
 * on R); incidences 0, 80, 89, or 0 to 89 for the grazing cases. */
static size_t hard_plan(sim_point *p, int grazing, int light)
{
    static const double all[] = {0, 30, 75, 80, 85, 89}, few[] = {0, 80, 89};
    const double *inc = grazing ? all : few;
    size_t n = 0, k = grazing ? 6 : 3;
    for (size_t i = 0; i < k; i++) {
        if (light && i % 2)
            continue;
        for (int s = 0; s < 2; s++) {
            n += tu_curve(p + n, (sim_side)s, inc[i], -89, 89, light ? 11 : 4);
            p[n++] = (sim_point){(sim_side)s, inc[i] * DEG, inc[i] * DEG, 0.0};
        }
    }
    return n;
}

static sim_scene scene_of(const hard_case *c)
{
    sim_scene s = tu_scene();
    char err[SIM_ERRLEN];
    if (sim_ndf_parse(c->ndf, &s.ndf, err, sizeof err))
        fail_msg("%s: %s", c->what, err);
    s.n = c->n;
    s.thickness = c->thickness;
    s.absorption = c->absorption;
    s.rough = c->rough;
    s.shadowing = c->shadowing;
    s.detector = c->detector_deg * DEG;
    s.divergence = c->divergence_deg * DEG;
    return s;
}

static void check_result(const char *what, const char *engine, const sim_result *r, size_t n)
{
    assert_int_equal(r->n, n);
    for (size_t i = 0; i < n; i++)
        if (!isfinite(r->bsdf[i]) || r->bsdf[i] < 0)
            fail_msg("%s (%s): point %zu is %g", what, engine, i, r->bsdf[i]);
}

/* Both engines on every hard case: no abort, every value finite >= 0. */
static void hard_cases_run_under_the_default_handler(void **st)
{
    (void)st;
    sim_point p[1000];
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        size_t n = hard_plan(p, cases[k].grazing, tu_light());
        sim_scene s = scene_of(&cases[k]);
        sim_opts fast = {0}, mc = {0};
        mc.engine = SIM_ENGINE_MC;
        mc.samples = tu_light() ? 300 : 3000;
        sim_result r;
        char err[SIM_ERRLEN];
        if (sim_run(&s, &fast, p, n, &r, err, sizeof err))
            fail_msg("%s (fast): %s", cases[k].what, err);
        check_result(cases[k].what, "fast", &r, n);
        sim_result_free(&r);
        if (getenv("T_VERBOSE"))
            fprintf(stderr, "%s fast done\n", cases[k].what);
        if (sim_run(&s, &mc, p, n, &r, err, sizeof err))
            fail_msg("%s (mc): %s", cases[k].what, err);
        check_result(cases[k].what, "mc", &r, n);
        sim_result_free(&r);
    }
}

/* The parser and the preparation at every edge of their ranges: accepted
 * or refused with a message, prepared or refused, never an abort. */
static void ndf_edges_run_under_the_default_handler(void **st)
{
    (void)st;
    static const char *specs[] = {
        "gauss:sigma=90", "gauss:sigma=1e-9", "gauss:sigma=0.001,theta0=89.999", "cauchy:gamma=90",
        "cauchy:gamma=1e-9", "cauchy:gamma=1e-3,theta0=89", "beckmann:alpha=100", "beckmann:alpha=1e-9",
        "ggx:alpha=100", "ggx:alpha=1e-9", "hybrid:gauss:sigma=10;0:50,1e-9:-50,2e-9:0",
        "hybrid:ggx:alpha=0.3;0:1,89.9:0", "hybrid:cauchy:gamma=0.01;0:-50,0.001:50,80:0",
        "hybrid:beckmann:alpha=100;0:1,1:2,2:0", "hybrid:gauss:sigma=1e-6;0:3,1e-7:0",
        "gauss:sigma=0", "gauss:sigma=90.0000001", "beckmann:alpha=100.0001", "hybrid:gauss:sigma=5;1:0,1:0",
    };
    for (size_t i = 0; i < sizeof specs / sizeof specs[0]; i++) {
        sim_ndf_spec s;
        char err[SIM_ERRLEN] = "";
        if (sim_ndf_parse(specs[i], &s, err, sizeof err)) {
            assert_true(strlen(err) > 5);
            continue;
        }
        for (int sh = 0; sh < 2; sh++) {
            sim_ndf d;
            if (sim_ndf_init(&d, &s, sh, err, sizeof err)) {
                assert_true(strlen(err) > 5);
                continue;
            }
            for (double c = 0.0; c <= 1.0; c += 1.0 / 64) {
                double D = sim_ndf_D(&d, c), g = sim_ndf_g1(&d, c);
                if (!isfinite(D) || D < 0 || !isfinite(g) || g < 0 || g > 1)
                    fail_msg("%s: D %g, G1 %g at cos %g", specs[i], D, g, c);
            }
            if (sim_ndf_prepare_sampling(&d, err, sizeof err) == 0) {
                double w;
                sim_vec m = sim_ndf_sample(&d, 0.37, 0.61, &w);
                assert_true(isfinite(m.z) && isfinite(w) && w >= 0);
            }
            sim_ndf_free(&d);
        }
    }
}

/* The fit's inputs that reach GSL's error paths unless fit/ keeps them
 * out: both end in a failed result with a message. */
static void degenerate_fits_fail_clearly(void **st)
{
    (void)st;
    sim_scene s = tu_scene();
    fit_obs obs[40];
    fit_result r;
    char err[FIT_ERRLEN];
    /* three points, a scale per incidence: 4 parameters */
    for (int k = 0; k < 3; k++)
        obs[k] = (fit_obs){{SIM_SIDE_T, k * 20 * DEG, (k * 20 + 3) * DEG, 0}, 1.0, 0.1};
    fit_opts o = {0};
    o.model = SIM_NDF_GAUSS;
    o.hybrid = 0;
    o.start_width = 0.1;
    o.scale = FIT_SCALE_PER_INCIDENCE;
    assert_int_equal(fit_run(&s, obs, 3, &o, &r, err, sizeof err), 0);
    print_message("3 points, 4 parameters: %s: %s\n", fit_status_name(r.status), r.message);
    assert_int_equal(r.status, FIT_FAILED);
    assert_non_null(strstr(r.message, "3 points cannot fix 4 parameters"));
    fit_result_free(&r);
    /* a lobe far narrower than the data's: the simulation is 0 at every
     * point whatever the width nearby, so the Jacobian is 0 at the start */
    size_t n = 0;
    for (int a = 30; a <= 60; a += 2)
        obs[n++] = (fit_obs){{SIM_SIDE_T, 0, a * DEG, 0}, 1.0, 0.1};
    o.scale = FIT_SCALE_NONE;
    o.start_width = 1e-4;
    assert_int_equal(fit_run(&s, obs, n, &o, &r, err, sizeof err), 0);
    print_message("flat at the start: %s: %s\n", fit_status_name(r.status), r.message);
    assert_int_equal(r.status, FIT_FAILED);
    assert_non_null(strstr(r.message, "no parameter changes the simulation"));
    fit_result_free(&r);
    /* and an ordinary fit with a hybrid table still works here */
    s.ndf.width = 5 * DEG;
    sim_point p[40];
    n = tu_curve(p, SIM_SIDE_T, 0, -60, 60, 4);
    sim_opts so = {0};
    sim_result sr = tu_run(&s, &so, p, n);
    for (size_t i = 0; i < n; i++)
        obs[i] = (fit_obs){p[i], sr.bsdf[i], 0.01 * sr.bsdf[i] + 1e-4};
    sim_result_free(&sr);
    o = (fit_opts){0};
    o.model = SIM_NDF_CAUCHY;
    o.hybrid = 2;
    o.max_iter = 5;
    assert_int_equal(fit_run(&s, obs, n, &o, &r, err, sizeof err), 0);
    assert_true(r.status != FIT_FAILED && isfinite(r.rms));
    fit_result_free(&r);
}

/* Last: nobody turned the handler off or replaced it. */
static void the_handler_is_still_the_default(void **st)
{
    (void)st;
    gsl_error_handler_t *h = gsl_set_error_handler(NULL);
    assert_null(h);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(ndf_edges_run_under_the_default_handler),
        cmocka_unit_test(hard_cases_run_under_the_default_handler),
        cmocka_unit_test(degenerate_fits_fail_clearly),
        cmocka_unit_test(the_handler_is_still_the_default),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
