/* test_multiple.c - the fast engine's multiple scattering (sim/ms.h, its
 * energy compensation) against what it did not make: the white furnace of
 * the whole plate (R + T = 1 without absorption, where single scattering
 * loses up to a third), the n^2 rule of reciprocity through the plate, the
 * model's albedo and its split against the random walk (sim/walk.h, an
 * independent stochastic method), and the plate against the mc engine's
 * random walk. */
#include <gsl/gsl_rng.h>

#include "fit.h"
#include "fresnel.h"
#include "ms.h"
#include "ms_int.h"
#include "testutil.h"
#include "walk.h"

static const sim_opts FAST = {0};

static sim_scene scene_of(const char *ndf, sim_rough_face rough, int scattering)
{
    char err[SIM_ERRLEN];
    sim_scene s = tu_scene();
    if (sim_ndf_parse(ndf, &s.ndf, err, sizeof err))
        fail_msg("%s: %s", ndf, err);
    s.rough = rough;
    s.absorption = 0.0;
    s.shadowing = SIM_SHADOW_CORRELATED;
    s.scattering = scattering;
    return s;
}

/* Hemispherical R + T of the fast engine by integrating its BSDF (and a
 * rough back's first-surface delta). */
static double fast_total(const sim_scene *s, double ti)
{
    double w = fmax(sim_ndf_tilt_scale(&s->ndf), 0.3 * DEG) * 0.5;
    double wt = fmax(0.02 * DEG, fmin(w, (s->n - 1) * w));
    double T = tu_hemisphere(s, &FAST, ti, SIM_SIDE_T, tu_specular(ti, SIM_SIDE_T), wt, 6, 32);
    double R = tu_hemisphere(s, &FAST, ti, SIM_SIDE_R, tu_specular(ti, SIM_SIDE_R), w, 6, 32);
    if (s->rough == SIM_ROUGH_BACK)
        R += sim_fresnel(cos(ti), 1.0, s->n);
    return R + T;
}

/* The furnace: without absorption the plate keeps all the light with
 * multiple scattering (within 0.5 %), where single scattering loses it. */
static void plate_keeps_the_energy(void **st)
{
    (void)st;
    static const char *ndf[] = {"ggx:alpha=0.6", "beckmann:alpha=0.3", "ggx:alpha=1"};
    static const double deg[] = {0, 45, 75};
    int light = tu_light(), bad = 0;
    for (size_t k = 0; k < (light ? 1 : 3); k++)
        for (int rough = 0; rough < 2; rough++)
            for (size_t i = 0; i < (light ? 1 : 3); i++) {
                sim_scene s = scene_of(ndf[k], (sim_rough_face)rough, SIM_SCATTER_MULTIPLE);
                double ti = deg[i] * DEG, m = fast_total(&s, ti);
                s.scattering = SIM_SCATTER_SINGLE;
                double one = fast_total(&s, ti);
                print_message("%s, rough %s, %2.0f deg: R + T single %.4f, multiple %.4f\n", ndf[k],
                              rough ? "front" : "back", deg[i], one, m);
                if (fabs(m - 1.0) > 0.005)
                    bad++;
            }
    if (bad)
        fail_msg("%d of the cases above are not within 0.5 %% of R + T = 1", bad);
}

/* Helmholtz through the plate with the multiply scattered part (its lobe
 * keeps the n^2 rule): T_back(ti -> ts) = T_front(ts -> ti), R(ti -> ts) =
 * R(ts -> ti), within 1 %; the same pairs without it differ by more than
 * the multiply scattered part's share, so the check sees it. */
static void plate_is_reciprocal(void **st)
{
    (void)st;
    sim_scene b = scene_of("ggx:alpha=0.6", SIM_ROUGH_BACK, SIM_SCATTER_MULTIPLE), f = b;
    b.absorption = f.absorption = 0.1;
    b.detector = f.detector = 0.0;
    f.rough = SIM_ROUGH_FRONT;
    static const double pairs[][2] = {{10, 30}, {40, 5}, {60, 20}, {0, 45}, {70, 50}};
    for (int k = 0; k < 5; k++) {
        double ti = pairs[k][0] * DEG, ts = pairs[k][1] * DEG;
        sim_point p1 = {SIM_SIDE_T, ti, ts, 0}, p2 = {SIM_SIDE_T, ts, ti, 0};
        sim_point q1 = {SIM_SIDE_R, ti, -ts, 0}, q2 = {SIM_SIDE_R, ts, -ti, 0};
        sim_result a = tu_run(&b, &FAST, &p1, 1), c = tu_run(&f, &FAST, &p2, 1);
        sim_result ra = tu_run(&b, &FAST, &q1, 1), rc = tu_run(&b, &FAST, &q2, 1);
        print_message("(%g, %g): T %.6g vs %.6g, R %.6g vs %.6g\n", pairs[k][0], pairs[k][1], a.bsdf[0], c.bsdf[0],
                      ra.bsdf[0], rc.bsdf[0]);
        if (fabs(a.bsdf[0] - c.bsdf[0]) > 0.01 * fmax(a.bsdf[0], c.bsdf[0]))
            fail_msg("T not reciprocal at (%g, %g)", pairs[k][0], pairs[k][1]);
        if (fabs(ra.bsdf[0] - rc.bsdf[0]) > 0.01 * fmax(ra.bsdf[0], rc.bsdf[0]))
            fail_msg("R not reciprocal at (%g, %g)", pairs[k][0], pairs[k][1]);
        sim_result_free(&a);
        sim_result_free(&c);
        sim_result_free(&ra);
        sim_result_free(&rc);
    }
}

/* The model's albedo and split against the random walk's own counts: the
 * walk's first order is the single scattering (its albedo E), the rest is
 * the multiply scattered light, which ends on the side it came from or
 * across. E within 0.004 (the walk's standard error is 0.001), the share
 * that crosses within 0.03 (the chain of facets after the first is the
 * model's; measured 0.001 to 0.01), or 4 standard errors of the walk's
 * counts if wider. */
static void model_splits_as_the_walk_does(void **st)
{
    (void)st;
    static const char *ndf[] = {"ggx:alpha=0.6", "beckmann:alpha=0.3"};
    static const double deg[] = {0, 30, 60, 80};
    long n = tu_light() ? 20000 : 200000;
    gsl_rng *rng = gsl_rng_alloc(gsl_rng_mt19937);
    gsl_rng_set(rng, 7);
    for (int k = 0; k < 2; k++) {
        char err[SIM_ERRLEN];
        sim_ndf_spec spec;
        sim_ndf d;
        sim_walk w;
        sim_ms m;
        assert_int_equal(sim_ndf_parse(ndf[k], &spec, err, sizeof err), 0);
        assert_int_equal(sim_ndf_init(&d, &spec, SIM_SHADOW_CORRELATED, err, sizeof err), 0);
        assert_int_equal(sim_walk_init(&w, &d, 1.5, err, sizeof err), 0);
        assert_int_equal(sim_ms_init(&m, &d, 1.5, err, sizeof err), 0);
        for (int glass = 0; glass < 2; glass++)
            for (int i = 0; i < 4; i++) {
                double th = deg[i] * DEG, mu = cos(th);
                sim_vec wi = sim_v(sin(th), 0.0, glass ? -mu : mu);
                long one = 0, cross = 0, more = 0;
                for (long q = 0; q < n; q++) {
                    sim_vec wo;
                    int order = sim_walk_sample(&w, wi, rng, 1000, &wo);
                    if (order == 1)
                        one++;
                    else if (order > 1) {
                        more++;
                        cross += (wo.z > 0.0) == (glass != 0);
                    }
                }
                double E = (double)one / n, lost = 1.0 - sim_ms_albedo(&m, glass, mu);
                double x = sim_ms_energy(&m, glass, !glass, mu) / (lost > 0 ? lost : 1.0);
                double xw = more ? (double)cross / more : 0.0;
                print_message("%s from the %s at %2.0f deg: E walk %.4f model %.4f; crossing walk %.3f model %.3f "
                              "(of %ld)\n", ndf[k], glass ? "glass" : "air", deg[i], E, 1.0 - lost, xw, x, more);
                /* 4 standard errors of the walk's counts where they are wider (the sanitizer's fewer walks) */
                double tol_e = fmax(0.004, 4.0 * sqrt(E * (1.0 - E) / n));
                double tol_x = more ? fmax(0.03, 4.0 * sqrt(xw * (1.0 - xw) / more)) : 1.0;
                if (fabs(E - (1.0 - lost)) > tol_e)
                    fail_msg("%s: albedo %.4f against the walk's %.4f", ndf[k], 1.0 - lost, E);
                if (!tu_light() && more > n / 50 && fabs(x - xw) > tol_x) /* where the walk can tell */
                    fail_msg("%s: crossing share %.3f against the walk's %.3f", ndf[k], x, xw);
            }
        sim_ndf_free(&d);
    }
    gsl_rng_free(rng);
}

/* The chain's escape (ms_escape, a closed form) against Smith's heights
 * drawn as the random walk draws them (Heitz et al. 2016: a ray from
 * height CDF u going down meets the surface at u V^(1 / (1 + L(reverse))),
 * one going up at u (1 - V)^(-1 / L), unless that is above 1, V uniform),
 * from a start uniform in u: the light leaving the next facet toward o
 * gets out to the ray's side with x^L(o), through to the other with
 * (1 - x)^L(o). Rays going down and up, exits near normal to grazing, GGX
 * 0.6; within 4 standard errors of 400000 draws. */
static void escape_follows_smiths_heights(void **st)
{
    (void)st;
    char err[SIM_ERRLEN];
    sim_ndf_spec spec;
    sim_ndf d;
    assert_int_equal(sim_ndf_parse("ggx:alpha=0.6", &spec, err, sizeof err), 0);
    assert_int_equal(sim_ndf_init(&d, &spec, SIM_SHADOW_CORRELATED, err, sizeof err), 0);
    static ms_quad q;
    ms_quad_init(&q, &d, 1.5);
    gsl_rng *rng = gsl_rng_alloc(gsl_rng_mt19937);
    gsl_rng_set(rng, 5);
    long n = tu_light() ? 100000 : 400000;
    static const double travel[] = {100.0, 135.0, 180.0, 30.0, 70.0}; /* deg from the side's +z: down, then up */
    static const double exits[] = {0.0, 40.0, 70.0, 85.0};
    for (size_t a = 0; a < sizeof travel / sizeof *travel; a++) {
        double ta = travel[a] * DEG, ld = sim_ndf_lambda(&d, fabs(cos(ta))); /* the travel's or its reverse's */
        ms_job j;
        ms_job_init(&j, &q, 0, 0, -sin(ta), -cos(ta));
        for (size_t e = 0; e < sizeof exits / sizeof *exits; e++) {
            double g1 = sim_ndf_g1(&d, cos(exits[e] * DEG)), lo = 1.0 / g1 - 1.0;
            double sum[2] = {0.0, 0.0}, sq[2] = {0.0, 0.0};
            long hits = 0;
            for (long k = 0; k < n; k++) {
                double u = gsl_rng_uniform_pos(rng), v = gsl_rng_uniform_pos(rng), x;
                if (cos(ta) < 0.0)
                    x = u * pow(v, 1.0 / (1.0 + ld));
                else if ((x = u * pow(v, -1.0 / ld)) > 1.0)
                    continue; /* not masked: it left, no next facet */
                hits++;
                for (int side = 0; side < 2; side++) {
                    double y = pow(side ? 1.0 - x : x, lo);
                    sum[side] += y;
                    sq[side] += y * y;
                }
            }
            for (int side = 0; side < 2; side++) {
                double mean = sum[side] / hits, se = sqrt((sq[side] / hits - mean * mean) / hits);
                double model = ms_escape(&j, g1, side == 0);
                if (fabs(model - mean) > 4.0 * se + 1e-12)
                    fail_msg("travel %g, exit %g, %s side: escape %.5f, Smith's heights %.5f +- %.5f", travel[a],
                             exits[e], side ? "other" : "own", model, mean, se);
            }
        }
    }
    gsl_rng_free(rng);
    sim_ndf_free(&d);
}

/* The lobe's series (sim_ms_mode summed, before sim_ms_bsdf's cut at 0)
 * is nowhere negative, on a grid finer than the tables' own check and
 * between their nodes, for Beckmann 0.3 (a narrow lobe that leans hard:
 * its modes ring; without the damping it reaches -0.11 of its peak) and
 * GGX 0.6, every pair of sides; and the tables are the same on 1, 2 and 3
 * threads. */
static void lobe_is_positive_on_any_threads(void **st)
{
    (void)st;
    static const char *ndf[] = {"beckmann:alpha=0.3", "ggx:alpha=0.6"};
    static sim_ms m[3];
    for (int k = 0; k < 2; k++) {
        char err[SIM_ERRLEN];
        sim_ndf_spec spec;
        sim_ndf d;
        assert_int_equal(sim_ndf_parse(ndf[k], &spec, err, sizeof err), 0);
        assert_int_equal(sim_ndf_init(&d, &spec, SIM_SHADOW_CORRELATED, err, sizeof err), 0);
        for (int t = 0; t < 3; t++)
            assert_int_equal(sim_ms_init_on(&m[t], &d, 1.5, t + 1, err, sizeof err), 0);
        assert_memory_equal(&m[0], &m[1], sizeof m[0]);
        assert_memory_equal(&m[0], &m[2], sizeof m[0]);
        for (int a = 0; a < 2; a++)
            for (int b = 0; b < 2; b++) {
                double least = 0.0, top = 0.0;
                for (double ti = 1.0; ti < 90.0; ti += 4.0)
                    for (double to = 1.0; to < 90.0; to += 4.0) {
                        double f[SIM_MS_MODES];
                        for (int mode = 0; mode < SIM_MS_MODES; mode++)
                            f[mode] = sim_ms_mode(&m[0], mode, a, cos(ti * DEG), b, cos(to * DEG));
                        for (int q = 0; q <= 360; q++) {
                            double v = 0.0;
                            for (int mode = 0; mode < SIM_MS_MODES; mode++)
                                v += f[mode] * cos(mode * q * M_PI / 360.0);
                            top = fmax(top, v);
                            least = fmin(least, v);
                        }
                    }
                print_message("%s, %s to %s: the lobe's least value %.1e of its peak\n", ndf[k], a ? "glass" : "air",
                              b ? "glass" : "air", least / top);
                /* between the nodes (cubic in the incidence) and the checked azimuths a little is left */
                assert_true(top > 0.0 && least >= -1e-3 * top);
            }
        sim_ndf_free(&d);
    }
}

/* The plate against the mc engine's random walk (GGX 0.6, rough back):
 * every curve but R at normal incidence within 1 % of peak and 4
 * standard errors of the walk (measured: T 0 0.17 %, T 45 0.22 %, R 45
 * 1.05 %), and at least twice as close as single scattering. R 0 is the
 * goal's known miss (2.6 % against 92 % here, 1.7 % against a walk of
 * 10^6 photons: the lobe from the glass near normal is 6 % low at normal
 * exit; the chain's escapes know a facet's height only to first order;
 * see bench_scatter), held within 3.5 % and 4 standard errors. */
static void plate_against_the_walk(void **st)
{
    (void)st;
    int light = tu_light();
    sim_scene s = scene_of("ggx:alpha=0.6", SIM_ROUGH_BACK, SIM_SCATTER_MULTIPLE);
    sim_opts mc = {.engine = SIM_ENGINE_MC, .samples = light ? 20000 : 100000, .seed = 3};
    for (int inc = 0; inc < (light ? 1 : 2); inc++) {
        double ti = inc ? 45.0 : 0.0;
        for (int side = 0; side < 2; side++) {
            sim_point p[40];
            size_t n = 0;
            for (double ts = -85.0; ts <= 85.0; ts += 10.0)
                if (!(side == SIM_SIDE_R && fabs(ts - ti) < 1.0))
                    p[n++] = (sim_point){(sim_side)side, ti * DEG, ts * DEG, 0.0};
            sim_result f = tu_run(&s, &FAST, p, n), w = tu_run(&s, &mc, p, n);
            s.scattering = SIM_SCATTER_SINGLE;
            sim_result one = tu_run(&s, &FAST, p, n);
            s.scattering = SIM_SCATTER_MULTIPLE;
            double peak = 0.0, worst = 0.0, worst1 = 0.0;
            for (size_t k = 0; k < n; k++)
                peak = fmax(peak, w.bsdf[k]);
            for (size_t k = 0; k < n; k++) {
                double d = fabs(f.bsdf[k] - w.bsdf[k]);
                worst = fmax(worst, d / peak);
                worst1 = fmax(worst1, fabs(one.bsdf[k] - w.bsdf[k]) / peak);
                double tol = ti == 0.0 && side == SIM_SIDE_R ? 0.035 : 0.01; /* R 0: the known miss, guarded */
                if (d > tol * peak + 4.0 * w.std[k])
                    fail_msg("%c at %g/%g deg: fast %.5f, walk %.5f +- %.5f", side ? 'R' : 'T', ti,
                             p[k].theta_s / DEG, f.bsdf[k], w.bsdf[k], w.std[k]);
            }
            print_message("%c at %2.0f deg: fast against the walk %.2f %% of peak, single scattering %.2f %%\n",
                          side ? 'R' : 'T', ti, 100.0 * worst, 100.0 * worst1);
            assert_true(worst <= 0.5 * worst1);
            sim_result_free(&f);
            sim_result_free(&w);
            sim_result_free(&one);
        }
    }
}

/* The fit's choice (FIT_SCATTER_AUTO) on the mc engine's random-walk data
 * (GGX 0.6, every order) and on its single-scattering data (the same face,
 * correlated shadowing): the BIC keeps multiple scattering for the first
 * with alpha within 2 % (bench_scatter: +0.2 %; single scattering's fit is
 * 10 % low), single scattering for the second; both chi2 reported. */
static void fit_chooses_by_bic(void **st)
{
    (void)st;
    int light = tu_light();
    static fit_obs obs[2 * 2 * 35];
    for (int kind = 0; kind < 2; kind++) {
        sim_scene s = scene_of("ggx:alpha=0.6", SIM_ROUGH_BACK, kind ? SIM_SCATTER_SINGLE : SIM_SCATTER_MULTIPLE);
        s.absorption = 0.05;
        sim_point p[2 * 2 * 35];
        size_t n = 0;
        for (int i = 0; i < 2; i++)
            for (int side = 0; side < 2; side++)
                for (int a = 0; a < 35; a++)
                    p[n++] = (sim_point){(sim_side)side, 45.0 * i * DEG, (-85 + 5 * a) * DEG, 0.0};
        sim_opts mc = {.engine = SIM_ENGINE_MC, .samples = light ? 10000 : 40000, .seed = 9};
        sim_result r = tu_run(&s, &mc, p, n);
        for (size_t k = 0; k < n; k++)
            obs[k] = (fit_obs){p[k], r.bsdf[k], hypot(0.01 * r.bsdf[k], r.std[k]) + 1e-4};
        sim_result_free(&r);
        fit_opts o = {0};
        o.model = SIM_NDF_GGX;
        o.hybrid = 0;
        o.scattering = FIT_SCATTER_AUTO;
        fit_result f;
        char err[FIT_ERRLEN];
        sim_scene fs = s;
        fs.scattering = SIM_SCATTER_SINGLE;
        fs.shadowing = SIM_SHADOW_SEPARABLE; /* auto's single-scattering fit keeps the scene's */
        if (fit_run(&fs, obs, n, &o, &f, err, sizeof err))
            fail_msg("fit: %s", err);
        print_message("%s data: kept %s, alpha %.4f; chi2 single %.1f, multiple %.1f\n", kind ? "single" : "walk",
                      f.scattering ? "multiple" : "single", f.params[0].value, f.scatter_chi2[0], f.scatter_chi2[1]);
        assert_int_equal(f.scatter_tried, 1);
        assert_true(isfinite(f.scatter_chi2[0]) && isfinite(f.scatter_chi2[1]));
        if (!light) { /* the choice needs the statistics */
            assert_int_equal(f.scattering, kind ? SIM_SCATTER_SINGLE : SIM_SCATTER_MULTIPLE);
            if (!kind)
                assert_true(fabs(f.params[0].value - 0.6) < 0.012);
        }
        fit_result_free(&f);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(plate_keeps_the_energy),
        cmocka_unit_test(plate_is_reciprocal),
        cmocka_unit_test(model_splits_as_the_walk_does),
        cmocka_unit_test(escape_follows_smiths_heights),
        cmocka_unit_test(lobe_is_positive_on_any_threads),
        cmocka_unit_test(plate_against_the_walk),
        cmocka_unit_test(fit_chooses_by_bic),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
