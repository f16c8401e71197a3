/* test_walk.c - the microsurface random walk (sim/walk.c) against closed
 * forms: its first order against the facet integral of the classic BSDF
 * with the height-correlated masking-shadowing function, written out here
 * (1 / (1 + Li + Lo) for reflection, the Beta function B(1 + Li, 1 + Lo)
 * for transmission); its white furnace (every path leaves: R + T = 1 but
 * for paths cut at max_order) for alpha up to 1 from both sides; its
 * smooth limit (Fresnel's R and T); Helmholtz reciprocity of the
 * multiply scattered transmission (the n^2 rule) from cone counts; and its
 * evaluation (sim_walk_eval): the first order against the same closed
 * form pointwise, every order against the sampler's cone counts, and its
 * own white furnace (the mean of 4 pi f |cos o| over uniform directions);
 * and the mc engine's plate with it: without absorption R + T = 1. */
#include <gsl/gsl_rng.h>

#include "fresnel.h"
#include "ndf.h"
#include "rough.h"
#include "testutil.h"
#include "walk.h"

#define N_1 1.5
#define MAX_ORDER 1000

static int light(void)
{
    const char *v = getenv("GONIO_TEST_LIGHT");
    return v && *v;
}

static sim_ndf make(const char *text)
{
    sim_ndf_spec s;
    sim_ndf d;
    char err[SIM_ERRLEN];
    if (sim_ndf_parse(text, &s, err, sizeof err) || sim_ndf_init(&d, &s, 1, err, sizeof err))
        fail_msg("%s: %s", text, err);
    return d;
}

/* A walk on spec's density with its own seeded generator: where most
 * cases start. */
typedef struct {
    sim_ndf d;
    sim_walk w;
    gsl_rng *rng;
} walker;

static void walker_open(walker *k, const char *spec, unsigned long seed)
{
    char err[SIM_ERRLEN];
    k->d = make(spec);
    if (sim_walk_init(&k->w, &k->d, N_1, err, sizeof err))
        fail_msg("%s: %s", spec, err);
    k->rng = gsl_rng_alloc(gsl_rng_mt19937);
    gsl_rng_set(k->rng, seed);
}

static void walker_close(walker *k) { gsl_rng_free(k->rng); }

static double lam(const sim_ndf *d, double cz) { return sim_ndf_lambda(d, fabs(cz)); }

/* The height-correlated masking-shadowing, written out here: 1 / (1 + Li +
 * Lo) on one side, B(1 + Li, 1 + Lo) across. */
static double g2(double li, double lo, int same_side)
{
    return same_side ? 1 / (1 + li + lo) : exp(lgamma(1 + li) + lgamma(1 + lo) - lgamma(2 + li + lo));
}

/* The first order's R and T for light from wi (the test's own integral
 * over facet normals m of D(m) (i.m)/|cos i| G2 F or (1 - F), midpoint
 * rule in tilt and azimuth). */
static void first_order(const sim_ndf *d, double n, sim_vec wi, double *R, double *T)
{
    int from_air = wi.z > 0;
    double eta_i = from_air ? 1.0 : n, eta_t = from_air ? n : 1.0;
    sim_vec wiu = from_air ? wi : sim_v(wi.x, wi.y, -wi.z); /* the facets seen from wi's side: mirror */
    double top = fmin(d->tilt_max, 0.5 * M_PI), li = lam(d, wi.z);
    int nt = 1500, np = 720;
    *R = *T = 0;
    for (int a = 0; a < nt; a++) {
        double th = top * (a + 0.5) / nt, D = sim_ndf_D_tilt(d, th);
        if (D <= 0)
            continue;
        for (int b = 0; b < np; b++) {
            double ph = 2 * M_PI * (b + 0.5) / np;
            sim_vec m = sim_v(sin(th) * cos(ph), sin(th) * sin(ph), cos(th));
            double c = sim_dot(wiu, m);
            if (c <= 0)
                continue;
            double w = D * c / fabs(wi.z) * sin(th) * (top / nt) * (2 * M_PI / np);
            double F = sim_fresnel(c, eta_i, eta_t);
            sim_vec r = sim_add(sim_neg(wiu), sim_scale(m, 2 * c));
            if (r.z > 0)
                *R += w * F * g2(li, lam(d, r.z), 1);
            double e = eta_i / eta_t, k = 1 - e * e * (1 - c * c);
            if (k > 0 && F < 1) {
                sim_vec t = sim_unit(sim_add(sim_scale(wiu, -e), sim_scale(m, e * c - sqrt(k))));
                if (t.z < 0) {
                    double lo = lam(d, t.z);
                    *T += w * (1 - F) * g2(li, lo, 0);
                }
            }
        }
    }
}

typedef struct {
    double r1, t1, r, t, cut; /* fractions of the paths */
} tally;

static tally walk(const sim_walk *w, sim_vec wi, long n_paths, gsl_rng *rng)
{
    tally t = {0};
    for (long k = 0; k < n_paths; k++) {
        sim_vec wo;
        int order = sim_walk_sample(w, wi, rng, MAX_ORDER, &wo);
        if (!order) {
            t.cut++;
            continue;
        }
        int up = wo.z > 0, refl = (wi.z > 0) == up;
        assert_true(isfinite(wo.x) && fabs(sim_norm(wo) - 1) < 1e-9);
        *(refl ? &t.r : &t.t) += 1;
        if (order == 1)
            *(refl ? &t.r1 : &t.t1) += 1;
    }
    t.r1 /= n_paths, t.t1 /= n_paths, t.r /= n_paths, t.t /= n_paths, t.cut /= n_paths;
    return t;
}

static sim_vec from(int glass, double ti) { return sim_v(sin(ti), 0, glass ? -cos(ti) : cos(ti)); }

/* The first order is the classic BSDF with the height-correlated G2, and
 * what is left (the single-scattering model's loss) is scattered again:
 * all of it comes out. */
static void first_order_and_furnace(void **st)
{
    (void)st;
    static const char *const specs[] = {"beckmann:alpha=0.1", "beckmann:alpha=0.3", "ggx:alpha=0.3",
                                        "ggx:alpha=1", "beckmann:alpha=1", "gauss:sigma=20"};
    static const double tis[] = {0, 30, 60, 75, 85};
    long paths = light() ? 20000 : 100000;
    gsl_rng *rng = gsl_rng_alloc(gsl_rng_mt19937);
    gsl_rng_set(rng, 11);
    double worst = 0, most_lost = 0;
    for (size_t s = 0; s < sizeof specs / sizeof *specs; s++) {
        sim_ndf d = make(specs[s]);
        sim_walk w;
        char err[SIM_ERRLEN];
        if (sim_walk_init(&w, &d, N_1, err, sizeof err))
            fail_msg("%s: %s", specs[s], err);
        for (int glass = 0; glass < 2; glass++)
            for (size_t k = 0; k < sizeof tis / sizeof *tis; k++) {
                sim_vec wi = from(glass, tis[k] * DEG);
                double R1, T1;
                first_order(&d, N_1, wi, &R1, &T1);
                tally t = walk(&w, wi, paths, rng);
                /* binomial std of a fraction, 5 of them: a real bias of 0.5 % shows */
                double sr = sqrt(fmax(R1 * (1 - R1), 1e-4) / paths), stt = sqrt(fmax(T1 * (1 - T1), 1e-4) / paths);
                double zr = (t.r1 - R1) / sr, zt = (t.t1 - T1) / stt;
                worst = fmax(worst, fmax(fabs(zr), fabs(zt)));
                most_lost = fmax(most_lost, 1 - R1 - T1);
                if (fabs(zr) > 5 || fabs(zt) > 5)
                    fail_msg("%s from the %s at %g deg: first order R %.5f T %.5f, the closed form R %.5f T %.5f",
                             specs[s], glass ? "glass" : "air", tis[k], t.r1, t.t1, R1, T1);
                /* every path leaves, up or down (R + T + cut = 1 holds by
                 * construction: what is checked is that walks end, fewer
                 * than 1e-4 of them cut at 1000 facets) */
                if (fabs(t.r + t.t + t.cut - 1) > 1e-12 || t.cut > 1e-4)
                    fail_msg("%s: R %.6f + T %.6f, cut %.2g", specs[s], t.r, t.t, t.cut);
            }
    }
    print_message("walk: first order within %.2f std of the closed form (6 densities, 5 incidences, both sides); "
                  "the single-scattering model loses up to %.1f %% there, the walk nothing\n", worst,
                  100 * most_lost);
    assert_true(most_lost > 0.1); /* the cases include ones where multiple scattering matters */
    gsl_rng_free(rng);
}

/* A nearly smooth boundary: Fresnel's R and T, all in one event. */
static void smooth_limit(void **st)
{
    (void)st;
    walker wk;
    walker_open(&wk, "beckmann:alpha=0.001", 5);
    long paths = light() ? 20000 : 100000;
    for (int glass = 0; glass < 2; glass++)
        for (double ti = 0; ti < 80; ti += 20) {
            double F = glass ? sim_fresnel(cos(ti * DEG), N_1, 1) : sim_fresnel(cos(ti * DEG), 1, N_1);
            tally t = walk(&wk.w, from(glass, ti * DEG), paths, wk.rng);
            double sd = sqrt(fmax(F * (1 - F), 1e-4) / paths);
            if (fabs(t.r - F) > 5 * sd || fabs(t.r1 - t.r) > 1e-3)
                fail_msg("smooth, from the %s at %g: R %.5f (order 1: %.5f), Fresnel %.5f", glass ? "glass" : "air", ti,
                         t.r, t.r1, F);
        }
    walker_close(&wk);
}

/* f(A -> B) / eta_B^2 = f(B -> A) / eta_A^2 for transmission, every order:
 * f from the paths that leave within a cone about the other direction. */
static void reciprocity_of_transmission(void **st)
{
    (void)st;
    walker wk; /* ggx 1, broad: f is nearly flat over a cone, whose average is then f */
    walker_open(&wk, "ggx:alpha=1", 3);
    long paths = light() ? 400000 : 2000000;
    sim_vec a = from(0, 40 * DEG), b = sim_v(-sin(10 * DEG), 0, -cos(10 * DEG)); /* air at 40, glass at 10 */
    double cone = 6 * DEG, omega = 2 * M_PI * (1 - cos(cone));
    double f[2];
    for (int dir = 0; dir < 2; dir++) {
        sim_vec wi = dir ? b : a, target = dir ? a : b;
        long hits = 0;
        for (long k = 0; k < paths; k++) {
            sim_vec wo;
            if (sim_walk_sample(&wk.w, wi, wk.rng, MAX_ORDER, &wo) && sim_dot(wo, target) > cos(cone))
                hits++;
        }
        f[dir] = hits / (double)paths / (fabs(target.z) * omega);
    }
    double ab = f[0] / (N_1 * N_1), ba = f[1] / 1.0; /* eta of B (glass) is n, of A (air) 1 */
    print_message("walk reciprocity (ggx 1, air 40 deg <-> glass 10 deg): f/eta^2 %.4f and %.4f\n", ab, ba);
    assert_true(fabs(ab / ba - 1) < (light() ? 0.06 : 0.03));
    walker_close(&wk);
}

/* The classic BSDF with the height-correlated G2, times |cos o|, written
 * out (Walter et al. 2007's half vectors; radiance: eta_o^2). */
static double f1_cos(const sim_ndf *d, double n, sim_vec wi, sim_vec wo)
{
    double eta_i = wi.z > 0 ? 1 : n, eta_o = wo.z > 0 ? 1 : n, li = lam(d, wi.z), lo = lam(d, wo.z);
    if (wi.z * wo.z > 0) {
        sim_vec h = sim_unit(sim_add(wi, wo));
        double c = fabs(sim_dot(wi, h)), F = sim_fresnel(c, eta_i, eta_i == 1 ? n : 1);
        return F * sim_ndf_D(d, fabs(h.z)) * g2(li, lo, 1) / (4 * fabs(wi.z));
    }
    sim_vec h = sim_unit(sim_add(sim_scale(wi, eta_i), sim_scale(wo, eta_o)));
    if (h.z < 0)
        h = sim_neg(h);
    double ih = sim_dot(wi, h), oh = sim_dot(wo, h);
    if (ih * oh >= 0 || ih * wi.z <= 0 || oh * wo.z <= 0) /* the facet faces each direction from its side */
        return 0;
    double F = sim_fresnel(fabs(ih), eta_i, eta_o), den = eta_i * ih + eta_o * oh;
    return eta_o * eta_o * (1 - F) * sim_ndf_D(d, fabs(h.z)) * g2(li, lo, 0) *
           fabs(ih) * fabs(oh) / (fabs(wi.z) * den * den);
}

/* The mean of n evaluations, with its standard error. */
static double mean_eval(const sim_walk *w, sim_vec wi, sim_vec wo, gsl_rng *rng, int order, long n, double *se)
{
    double s = 0, s2 = 0;
    for (long k = 0; k < n; k++) {
        double v = sim_walk_eval(w, wi, wo, rng, order, MAX_ORDER);
        s += v;
        s2 += v * v;
    }
    double m = s / n;
    *se = sqrt(fmax(0, s2 / n - m * m) / n);
    return m;
}

/* Evaluation: order 1 is the closed form at each pair of directions (in
 * and out of the plane, reflection and transmission, from both sides);
 * all orders agree with the sampler's cone counts. */
static void evaluation_against_closed_form_and_sampler(void **st)
{
    (void)st;
    walker wk;
    walker_open(&wk, "ggx:alpha=0.3", 17);
    long n = light() ? 20000 : 100000;
    const sim_vec pairs[][2] = {
        {{sin(30 * DEG), 0, cos(30 * DEG)}, {-sin(35 * DEG), 0, cos(35 * DEG)}},
        {{sin(60 * DEG), 0, cos(60 * DEG)}, {-sin(20 * DEG), sin(15 * DEG), cos(20 * DEG) * cos(15 * DEG)}},
        {{sin(30 * DEG), 0, cos(30 * DEG)}, {-sin(18 * DEG), 0, -cos(18 * DEG)}},
        {{sin(70 * DEG), 0, cos(70 * DEG)}, {-sin(40 * DEG), 0.1, -sqrt(1 - sin(40 * DEG) * sin(40 * DEG) - 0.01)}},
        {{sin(20 * DEG), 0, -cos(20 * DEG)}, {-sin(30 * DEG), 0, cos(30 * DEG)}},
        {{sin(25 * DEG), 0, -cos(25 * DEG)}, {-sin(25 * DEG), 0, -cos(25 * DEG)}},
    };
    for (size_t k = 0; k < sizeof pairs / sizeof *pairs; k++) {
        double se, got = mean_eval(&wk.w, pairs[k][0], sim_unit(pairs[k][1]), wk.rng, 1, n, &se);
        double want = f1_cos(&wk.d, N_1, pairs[k][0], sim_unit(pairs[k][1]));
        if (fabs(got - want) > 5 * se + 1e-3 * want)
            fail_msg("pair %zu: order-1 evaluation %.5g +- %.2g, closed form %.5g", k, got, se, want);
    }
    /* every order, against the sampler: ggx 1, where a cone's average is its centre's value */
    walker k1;
    walker_open(&k1, "ggx:alpha=1", 19);
    sim_vec a = from(0, 40 * DEG), b = sim_v(-sin(10 * DEG), 0, -cos(10 * DEG));
    double cone = 6 * DEG, omega = 2 * M_PI * (1 - cos(cone));
    long paths = light() ? 400000 : 2000000, hits = 0;
    for (long k = 0; k < paths; k++) {
        sim_vec wo;
        if (sim_walk_sample(&k1.w, a, k1.rng, MAX_ORDER, &wo) && sim_dot(wo, b) > cos(cone))
            hits++;
    }
    /* the evaluation averaged over the same cone (directions uniform in it): no bias of the cone's size */
    sim_vec u = sim_v(cos(10 * DEG), 0, -sin(10 * DEG)), v = sim_v(0, 1, 0); /* b's frame */
    double sum = 0, sum2 = 0;
    for (long k = 0; k < n; k++) {
        double ct = 1 - gsl_rng_uniform(k1.rng) * (1 - cos(cone)), stt = sqrt(1 - ct * ct), p = 2 * M_PI * gsl_rng_uniform(k1.rng);
        sim_vec wo = sim_add(sim_scale(b, ct), sim_add(sim_scale(u, stt * cos(p)), sim_scale(v, stt * sin(p))));
        double e = sim_walk_eval(&k1.w, a, wo, k1.rng, 0, MAX_ORDER);
        sum += e;
        sum2 += e * e;
    }
    double counted = hits / (double)paths / omega, evaluated = sum / n, se = sqrt(fmax(0, sum2 / n - evaluated * evaluated) / n);
    print_message("walk eval (ggx 1, air 40 -> a 6-deg cone about glass 10, every order): %.4f +- %.4f; the "
                  "sampler's count %.4f +- %.4f\n", evaluated, se, counted, counted / sqrt((double)hits));
    assert_true(fabs(evaluated - counted) < 4 * (se + counted / sqrt((double)hits)));
    walker_close(&wk);
    walker_close(&k1);
}

/* The evaluation's own white furnace: the mean of 4 pi f |cos o| over
 * directions uniform on the sphere is R + T = 1, every order, from both
 * sides, for alpha up to 1. */
static void evaluation_furnace(void **st)
{
    (void)st;
    static const char *const specs[] = {"ggx:alpha=0.6", "ggx:alpha=1", "beckmann:alpha=1"};
    gsl_rng *rng = gsl_rng_alloc(gsl_rng_mt19937);
    gsl_rng_set(rng, 23);
    long n = light() ? 40000 : 400000;
    double worst = 0;
    for (size_t s = 0; s < sizeof specs / sizeof *specs; s++) {
        sim_ndf d = make(specs[s]);
        sim_walk w;
        char err[SIM_ERRLEN];
        assert_int_equal(sim_walk_init(&w, &d, N_1, err, sizeof err), 0);
        for (int glass = 0; glass < 2; glass++)
            for (double ti = 0; ti <= 80; ti += 40) {
                sim_vec wi = from(glass, ti * DEG);
                double sum = 0, sum2 = 0;
                for (long k = 0; k < n; k++) {
                    double z = 2 * gsl_rng_uniform(rng) - 1, p = 2 * M_PI * gsl_rng_uniform(rng), r = sqrt(1 - z * z);
                    double v = 4 * M_PI * sim_walk_eval(&w, wi, sim_v(r * cos(p), r * sin(p), z), rng, 0, MAX_ORDER);
                    sum += v;
                    sum2 += v * v;
                }
                double m = sum / n, se = sqrt(fmax(0, sum2 / n - m * m) / n);
                worst = fmax(worst, fabs(m - 1));
                if (fabs(m - 1) > 5 * se + 0.002)
                    fail_msg("%s from the %s at %g: R + T %.4f +- %.4f", specs[s], glass ? "glass" : "air", ti, m, se);
            }
    }
    print_message("walk eval furnace: R + T within %.4f of 1 (3 densities, 3 incidences, both sides)\n", worst);
    gsl_rng_free(rng);
}

/* The whole plate in the mc engine with multiple scattering: without
 * absorption every photon leaves as R or T (within 0.5 %; only walks cut
 * at 1000 facets are lost), from either face rough; with single
 * scattering the face's loss is counted lost instead. A nearly smooth
 * face scatters the same either way, in the mc engine and in the fast
 * engine's model (within 1 %). */
static void the_plate_keeps_its_light(void **st)
{
    (void)st;
    static const char *const specs[] = {"ggx:alpha=0.3", "ggx:alpha=1", "beckmann:alpha=0.6"};
    sim_point pts[2] = {{SIM_SIDE_T, 0, 0, 0}, {SIM_SIDE_R, 0, 0, 0}};
    sim_opts o = {.engine = SIM_ENGINE_MC, .samples = light() ? 4000 : 20000, .seed = 3};
    double worst = 0, most_lost = 0;
    for (size_t k = 0; k < sizeof specs / sizeof *specs; k++)
        for (int rough = 0; rough < 2; rough++)
            for (double ti = 0; ti <= 75; ti += 37.5) {
                sim_scene sc = tu_scene();
                char err[SIM_ERRLEN];
                assert_int_equal(sim_ndf_parse(specs[k], &sc.ndf, err, sizeof err), 0);
                sc.rough = rough ? SIM_ROUGH_FRONT : SIM_ROUGH_BACK;
                pts[0].theta_i = pts[1].theta_i = ti * DEG;
                sim_result r;
                for (int multiple = 0; multiple < 2; multiple++) {
                    sc.scattering = multiple ? SIM_SCATTER_MULTIPLE : SIM_SCATTER_SINGLE;
                    sc.shadowing = multiple ? SIM_SHADOW_CORRELATED : SIM_SHADOW_SEPARABLE;
                    if (sim_run(&sc, &o, pts, 2, &r, err, sizeof err))
                        fail_msg("%s: %s", specs[k], err);
                    sim_energy e = r.energy[0];
                    if (e.absorbed != 0 || fabs(e.r + e.t + e.lost - 1) > 0.005) /* Russian roulette: exact in the mean */
                        fail_msg("%s, %s, %g deg: R %.4f T %.4f lost %.4f absorbed %g", specs[k], multiple ? "multiple" : "single", ti, e.r, e.t, e.lost, e.absorbed);
                    if (multiple) {
                        worst = fmax(worst, fabs(e.r + e.t - 1));
                        if (fabs(e.r + e.t - 1) > 0.005)
                            fail_msg("%s, rough %s, %g deg: R %.4f + T %.4f", specs[k], rough ? "front" : "back", ti,
                                     e.r, e.t);
                    } else
                        most_lost = fmax(most_lost, e.lost);
                    sim_result_free(&r);
                }
            }
    print_message("mc plate with multiple scattering: R + T within %.2g of 1; single scattering loses up to %.1f %%\n",
                  worst, 100 * most_lost);
    assert_true(most_lost > 0.05);
    /* nearly smooth: the same BSDF either way, within the estimates' errors */
    sim_scene sc = tu_scene();
    char err[SIM_ERRLEN];
    assert_int_equal(sim_ndf_parse("ggx:alpha=0.03", &sc.ndf, err, sizeof err), 0);
    sim_point near[3] = {{SIM_SIDE_T, 30 * DEG, 25 * DEG, 0}, {SIM_SIDE_T, 30 * DEG, 32 * DEG, 0},
                         {SIM_SIDE_R, 30 * DEG, 27 * DEG, 0}};
    sim_result a, b;
    assert_int_equal(sim_run(&sc, &o, near, 3, &a, err, sizeof err), 0);
    sc.scattering = SIM_SCATTER_MULTIPLE;
    assert_int_equal(sim_run(&sc, &o, near, 3, &b, err, sizeof err), -1); /* separable: refused, named */
    assert_non_null(strstr(err, "correlated"));
    sc.shadowing = SIM_SHADOW_CORRELATED;
    assert_int_equal(sim_run(&sc, &o, near, 3, &b, err, sizeof err), 0);
    for (int k = 0; k < 3; k++)
        if (fabs(a.bsdf[k] - b.bsdf[k]) > 5 * hypot(a.std[k], b.std[k]) + 0.01 * a.bsdf[k])
            fail_msg("alpha 0.03, point %d: single %.5g +- %.2g, multiple %.5g +- %.2g", k, a.bsdf[k], a.std[k],
                     b.bsdf[k], b.std[k]);
    sim_result_free(&a);
    sim_result_free(&b);
    /* the fast engine's model of it (sim/ms.h) has the same smooth limit; shadowing off cannot walk */
    sim_opts fast = {0};
    assert_int_equal(sim_run(&sc, &fast, near, 3, &b, err, sizeof err), 0);
    sc.scattering = SIM_SCATTER_SINGLE;
    assert_int_equal(sim_run(&sc, &fast, near, 3, &a, err, sizeof err), 0);
    for (int k = 0; k < 3; k++)
        if (fabs(a.bsdf[k] - b.bsdf[k]) > 0.01 * a.bsdf[k])
            fail_msg("alpha 0.03, point %d: fast single %.6g, multiple %.6g", k, a.bsdf[k], b.bsdf[k]);
    sim_result_free(&a);
    sim_result_free(&b);
    sc.scattering = SIM_SCATTER_MULTIPLE;
    sc.shadowing = SIM_SHADOW_OFF;
    assert_int_equal(sim_run(&sc, &o, near, 3, &a, err, sizeof err), -1);
    assert_non_null(strstr(err, "shadowing off"));
}

/* sim_rough with correlated shadowing is the walk's first order: the
 * closed form written here (f1_cos), pointwise; and against the separable
 * form it is higher for reflection and lower for transmission
 * (Chebyshev's inequality on u^Li and (1 - u)^Lo). */
static void correlated_shadowing_is_the_first_order(void **st)
{
    (void)st;
    sim_ndf_spec s;
    sim_ndf sep, cor;
    char err[SIM_ERRLEN];
    assert_int_equal(sim_ndf_parse("beckmann:alpha=0.8", &s, err, sizeof err), 0);
    assert_int_equal(sim_ndf_init(&sep, &s, SIM_SHADOW_SEPARABLE, err, sizeof err), 0);
    assert_int_equal(sim_ndf_init(&cor, &s, SIM_SHADOW_CORRELATED, err, sizeof err), 0);
    sim_rough rs = {&sep, N_1}, rc = {&cor, N_1};
    unsigned long long x = 99;
    int refl = 0, trans = 0;
    for (int k = 0; k < 20000; k++) {
        double a = acos(tu_uniform(&x)), b = acos(tu_uniform(&x)), p = 2 * M_PI * tu_uniform(&x);
        sim_vec wi = sim_v(sin(a), 0, tu_uniform(&x) < 0.5 ? cos(a) : -cos(a));
        sim_vec wo = sim_v(sin(b) * cos(p), sin(b) * sin(p), tu_uniform(&x) < 0.5 ? cos(b) : -cos(b));
        double fc = sim_rough_bsdf(&rc, wi, wo), fs = sim_rough_bsdf(&rs, wi, wo), want = f1_cos(&cor, N_1, wi, wo);
        if (fabs(fc * fabs(wo.z) - want) > 1e-9 * fmax(want, 1e-12))
            fail_msg("correlated %.9g against the closed form %.9g", fc * fabs(wo.z), want);
        if (fc <= 0 || fs <= 0)
            continue;
        if (wi.z * wo.z > 0 ? fc < fs * (1 - 1e-12) : fc > fs * (1 + 1e-12))
            fail_msg("%s: correlated %.6g, separable %.6g", wi.z * wo.z > 0 ? "reflection" : "transmission", fc, fs);
        *(wi.z * wo.z > 0 ? &refl : &trans) += 1;
    }
    print_message("correlated against separable shadowing: %d reflection and %d transmission pairs\n", refl, trans);
    assert_true(refl > 200 && trans > 200);
}

/* A lobe of 0.03 deg with GGX's long tail: at normal incidence half the
 * visible normals lie within atan(alpha) (D cos for GGX: P(tan < alpha) =
 * 1/2), so half the first reflections within twice that. */
static void narrow_lobes_are_drawn_right(void **st)
{
    (void)st;
    walker wk;
    walker_open(&wk, "ggx:alpha=5e-4", 29);
    long paths = light() ? 200000 : 1000000, refl = 0, within = 0;
    for (long k = 0; k < paths; k++) {
        sim_vec wo;
        if (sim_walk_sample(&wk.w, sim_v(0, 0, 1), wk.rng, MAX_ORDER, &wo) == 1 && wo.z > 0) {
            refl++;
            within += acos(fmin(1, wo.z)) < 2 * atan(5e-4);
        }
    }
    double f = within / (double)refl, sd = 0.5 / sqrt((double)refl);
    print_message("ggx 5e-4: %.4f of %ld first reflections within 2 atan(alpha) (0.5 exactly)\n", f, refl);
    assert_true(fabs(f - 0.5) < 5 * sd + 0.005);
    walker_close(&wk);
}

/* Reciprocity pointwise, every order, from two independent evaluations:
 * f(i, o) / eta_o^2 = f(o, i) / eta_i^2 (reflection: f(i, o) = f(o, i)). */
static void evaluation_is_reciprocal(void **st)
{
    (void)st;
    static const char *const specs[] = {"ggx:alpha=0.6", "beckmann:alpha=0.3"};
    gsl_rng *rng = gsl_rng_alloc(gsl_rng_mt19937);
    gsl_rng_set(rng, 31);
    long n = light() ? 20000 : 100000;
    const sim_vec pairs[][2] = {
        {{sin(40 * DEG), 0, cos(40 * DEG)}, {-sin(15 * DEG), 0, -cos(15 * DEG)}},
        {{sin(20 * DEG), 0, cos(20 * DEG)}, {-sin(25 * DEG) * cos(0.5), -sin(25 * DEG) * sin(0.5), -cos(25 * DEG)}},
        {{sin(60 * DEG), 0, cos(60 * DEG)}, {-sin(50 * DEG), 0, cos(50 * DEG)}},
        {{sin(30 * DEG), 0, -cos(30 * DEG)}, {-sin(10 * DEG), 0, -cos(10 * DEG)}},
    };
    for (size_t s = 0; s < sizeof specs / sizeof *specs; s++) {
        sim_ndf d = make(specs[s]);
        sim_walk w;
        char err[SIM_ERRLEN];
        assert_int_equal(sim_walk_init(&w, &d, N_1, err, sizeof err), 0);
        for (size_t k = 0; k < sizeof pairs / sizeof *pairs; k++) {
            sim_vec a = pairs[k][0], b = sim_unit(pairs[k][1]);
            double sa, sb, fab = mean_eval(&w, a, b, rng, 0, n, &sa) / fabs(b.z),
                           fba = mean_eval(&w, b, a, rng, 0, n, &sb) / fabs(a.z);
            double ea = a.z > 0 ? 1 : N_1, eb = b.z > 0 ? 1 : N_1, x = fab / (eb * eb), y = fba / (ea * ea);
            double se = hypot(sa / fabs(b.z) / (eb * eb), sb / fabs(a.z) / (ea * ea));
            if (fabs(x - y) > 5 * se + 0.003 * fmax(x, y))
                fail_msg("%s pair %zu: f(a,b)/eta_b^2 %.5g, f(b,a)/eta_a^2 %.5g (+- %.2g)", specs[s], k, x, y, se);
        }
    }
    gsl_rng_free(rng);
}

static void refuses_what_it_cannot_walk(void **st)
{
    (void)st;
    sim_ndf_spec s;
    sim_ndf d;
    sim_walk w;
    char err[SIM_ERRLEN];
    assert_int_equal(sim_ndf_parse("ggx:alpha=0.3", &s, err, sizeof err), 0);
    assert_int_equal(sim_ndf_init(&d, &s, 0, err, sizeof err), 0);
    assert_int_equal(sim_walk_init(&w, &d, N_1, err, sizeof err), -1);
    assert_non_null(strstr(err, "shadowing"));
    sim_ndf d2 = make("ggx:alpha=0.3");
    assert_int_equal(sim_walk_init(&w, &d2, 0.9, err, sizeof err), -1);
    assert_non_null(strstr(err, "index"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(first_order_and_furnace),
        cmocka_unit_test(smooth_limit),
        cmocka_unit_test(reciprocity_of_transmission),
        cmocka_unit_test(evaluation_against_closed_form_and_sampler),
        cmocka_unit_test(evaluation_furnace),
        cmocka_unit_test(the_plate_keeps_its_light),
        cmocka_unit_test(correlated_shadowing_is_the_first_order),
        cmocka_unit_test(narrow_lobes_are_drawn_right),
        cmocka_unit_test(evaluation_is_reciprocal),
        cmocka_unit_test(refuses_what_it_cannot_walk),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
