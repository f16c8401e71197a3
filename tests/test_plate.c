/* test_plate.c - the whole plate: energy (closed-form Stokes sums for a
 * nearly smooth face, with and without absorption; never above 1 for a rough
 * face, agreeing with the Monte Carlo engine's photon count), Helmholtz
 * reciprocity, the two engines against each other, path orders following
 * the tolerance, and the hard cases of DESIGN.md section 4. */
#include "fresnel.h"
#include "lu.h"
#include "sim_plan.h"
#include "testutil.h"

static const sim_opts FAST = {0};

/* The same photon count in every build: near grazing the mc estimates are
 * heavy-tailed, and fewer photons miss the rare ones (steep hybrid, R at
 * 77 deg: fast 3.45e-3, mc 2.23e-3 from 10k photons; 40k agree). */
static sim_opts mc(long n)
{
    sim_opts o = {0};
    o.engine = SIM_ENGINE_MC;
    o.samples = n;
    o.seed = 11;
    return o;
}

/* Hemispherical R and T of the fast engine by integrating its BSDF; the
 * rough-back plate's first-surface delta F(ti) is added to R. */
static void fast_energy(const sim_scene *s, const sim_opts *o, double ti, double *R, double *T)
{
    /* ring grading from the lobe widths: T is (n - 1) times narrower */
    double w = fmax(sim_ndf_tilt_scale(&s->ndf), 0.3 * DEG) * 0.5;
    double wt = fmax(0.02 * DEG, fmin(w, (s->n - 1) * w));
    *T = tu_hemisphere(s, o, ti, SIM_SIDE_T, tu_specular(ti, SIM_SIDE_T), wt, 6, 32);
    *R = tu_hemisphere(s, o, ti, SIM_SIDE_R, tu_specular(ti, SIM_SIDE_R), w, 6, 32);
    if (s->rough == SIM_ROUGH_BACK)
        *R += sim_fresnel(cos(ti), 1.0, s->n);
}

/* A nearly smooth face (0.5 deg, shadowing off) makes the plate Fresnel's:
 * T = (1-F)^2 tau / (1 - F^2 tau^2), R = F + F (1-F)^2 tau^2 / (1 - F^2 tau^2). */
static void smooth_limit_is_stokes(void **st)
{
    (void)st;
    /* the sanitizer build: the lossless plate at normal incidence (the same
     * code paths); release: with and without absorption, at 0 and 60 deg
     * (30 deg added nothing the two ends do not test, at a third of the
     * suite's slowest test) */
    for (int absorb = 0; absorb < (tu_light() ? 1 : 2); absorb++)
        for (int face = 0; face < 2; face++) {
            sim_scene s = tu_scene();
            s.ndf.width = 0.5 * DEG;
            s.shadowing = 0;
            s.rough = face ? SIM_ROUGH_FRONT : SIM_ROUGH_BACK;
            s.absorption = absorb ? 0.2 : 0.0;
            for (double t = 0; t <= (tu_light() ? 0 : 60); t += 60) {
                double ti = t * DEG, F = sim_fresnel(cos(ti), 1.0, s.n);
                double ct = sim_refract_cos(cos(ti), 1.0, s.n), tau = exp(-s.absorption * s.thickness / ct);
                double Tref = (1 - F) * (1 - F) * tau / (1 - F * F * tau * tau);
                double Rref = F + F * (1 - F) * (1 - F) * tau * tau / (1 - F * F * tau * tau);
                double R, T;
                sim_opts fine = {0};
                fine.fast.n_mu = 48;
                fine.fast.n_phi = 64;
                fast_energy(&s, &fine, ti, &R, &T);
                print_message("smooth %s face, absorption %.1f, %2.0f deg: R %.5f (%.5f) T %.5f (%.5f) "
                              "absorbed %.5f\n", face ? "front" : "back", s.absorption, t, R, Rref, T, Tref,
                              1 - R - T);
                if (fabs(T - Tref) > 3e-3 || fabs(R - Rref) > 2e-3)
                    fail_msg("Stokes limit failed");
                if (!absorb && fabs(R + T - 1.0) > 3e-3)
                    fail_msg("energy of a polished plate: R + T = %.5f", R + T);
            }
        }
}

/* Rough face with shadowing: R + T <= 1, and the fast engine's integrated
 * R and T match the Monte Carlo photon count (which does not use the NEE
 * formulas the estimates share with the fast engine). */
static void rough_energy_bounded_and_counted(void **st)
{
    (void)st;
    const char *ndf[] = {"gauss:sigma=20", "cauchy:gamma=8"};
    int light = tu_light(); /* one density and incidence: the code paths, not the statistics */
    for (int k = 0; k < (light ? 1 : 2); k++) {
        sim_scene s = tu_scene();
        char err[SIM_ERRLEN];
        assert_int_equal(sim_ndf_parse(ndf[k], &s.ndf, err, sizeof err), 0);
        for (double t = 0; t <= (light ? 0 : 75); t += 37.5) {
            double R, T;
            fast_energy(&s, &FAST, t * DEG, &R, &T);
            sim_point p = {SIM_SIDE_T, t * DEG, 0, 0};
            sim_opts o = mc(100000);
            sim_result r = tu_run(&s, &o, &p, 1);
            sim_energy e = r.energy[0];
            sim_result_free(&r);
            print_message("%s %4.1f deg: fast R %.4f T %.4f loss %.4f | mc R %.4f T %.4f abs %.4f lost %.4f\n",
                          ndf[k], t, R, T, 1 - R - T, e.r, e.t, e.absorbed, e.lost);
            assert_true(R + T <= 1.0 + 2e-3);
            assert_true(fabs(e.r + e.t + e.absorbed + e.lost - 1.0) < 0.01);
            if (fabs(R - e.r) > 0.006 || fabs(T - e.t) > 0.006)
                fail_msg("fast and mc energies differ");
        }
    }
}

/* Reversing the light through the plate turns a rough-back plate into a
 * rough-front one: T_back(ti -> ts) = T_front(ts -> ti). Reflection is
 * reciprocal on one side: R(ti -> ts) = R(ts -> ti). Within 1 %, and
 * within 1e-5 /sr absolute (about 1e-5 of these curves' peaks): far in a
 * curve's tail the fast engine's azimuthal sums cancel to that level
 * (R(70 -> -50) is 2.4e-6 /sr; mc: 2.36e-6 +- 0.003e-6 and, reversed,
 * 2.40e-6 +- 0.10e-6). */
static void helmholtz_reciprocity(void **st)
{
    (void)st;
    sim_scene b = tu_scene();
    b.ndf.width = 8 * DEG;
    b.absorption = 0.1;
    b.detector = 0.0;
    sim_scene f = b;
    f.rough = SIM_ROUGH_FRONT;
    static const double pairs[][2] = {{10, 30}, {40, 5}, {60, 20}, {0, 45}, {25, 25}, {70, 50}};
    for (int k = 0; k < 6; k++) {
        double ti = pairs[k][0] * DEG, ts = pairs[k][1] * DEG;
        sim_point p1 = {SIM_SIDE_T, ti, ts, 0}, p2 = {SIM_SIDE_T, ts, ti, 0};
        sim_point q1 = {SIM_SIDE_R, ti, -ts, 0}, q2 = {SIM_SIDE_R, ts, -ti, 0};
        sim_opts hi = {0};
        hi.fast.n_mu = 32;
        hi.fast.n_phi = 48;
        sim_result a = tu_run(&b, &hi, &p1, 1), c = tu_run(&f, &hi, &p2, 1);
        sim_result ra = tu_run(&b, &hi, &q1, 1), rc = tu_run(&b, &hi, &q2, 1);
        print_message("(%g, %g): T %.6g vs %.6g, R %.6g vs %.6g\n", pairs[k][0], pairs[k][1], a.bsdf[0], c.bsdf[0],
                      ra.bsdf[0], rc.bsdf[0]);
        if (fabs(a.bsdf[0] - c.bsdf[0]) > 0.01 * fmax(a.bsdf[0], c.bsdf[0]) + 1e-5)
            fail_msg("T not reciprocal");
        if (fabs(ra.bsdf[0] - rc.bsdf[0]) > 0.01 * fmax(ra.bsdf[0], rc.bsdf[0]) + 1e-5)
            fail_msg("R not reciprocal");
        sim_result_free(&a);
        sim_result_free(&c);
        sim_result_free(&ra);
        sim_result_free(&rc);
    }
}

/* Compare the engines curve by curve for |ts| <= tsmax (deg): |fast - mc|
 * <= z se + floor * the curve's diffuse peak. */
static void compare_engines(const sim_scene *s, const sim_opts *fo, const double *inc, int ninc, double da,
                            double tsmax, long photons, double z, double floor_frac, const char *label)
{
    sim_point p[512];
    size_t n = 0;
    size_t per = 0;
    for (int i = 0; i < ninc; i++)
        for (int side = 0; side < 2; side++) {
            size_t k = tu_curve(p + n, (sim_side)side, inc[i], -tsmax, tsmax, da);
            p[n + k++] = (sim_point){(sim_side)side, inc[i] * DEG, inc[i] * DEG, 0}; /* the lobe's peak */
            n += k;
            per = k;
        }
    sim_opts mo = mc(photons);
    sim_result a = tu_run(s, fo, p, n), b = tu_run(s, &mo, p, n);
    double excl = s->detector + s->divergence + 1e-9;
    for (size_t c0 = 0; c0 < n; c0 += per) {
        /* only a rough-back plate has a delta: its first-surface reflection */
        int delta_side = s->rough == SIM_ROUGH_BACK && p[c0].side == SIM_SIDE_R;
        double peak = 0;
        for (size_t k = c0; k < c0 + per; k++)
            if (!(delta_side && fabs(p[k].theta_s - p[k].theta_i) <= excl))
                peak = fmax(peak, a.bsdf[k]);
        for (size_t k = c0; k < c0 + per; k++) {
            double d = fabs(a.bsdf[k] - b.bsdf[k]), tol = z * b.std[k] + floor_frac * peak;
            if (d > tol)
                fail_msg("%s: %c ti=%g ts=%g fast %.6g mc %.6g (se %.2g, allowed %.3g)", label,
                         p[k].side == SIM_SIDE_T ? 'T' : 'R', p[k].theta_i / DEG, p[k].theta_s / DEG, a.bsdf[k],
                         b.bsdf[k], b.std[k], tol);
        }
    }
    sim_result_free(&a);
    sim_result_free(&b);
}

static void fast_agrees_with_mc(void **st)
{
    (void)st;
    sim_scene s = tu_scene();
    s.divergence = 0.1 * DEG;
    static const double inc[] = {0, 45, 75};
    sim_opts hi = {0};
    hi.fast.n_mu = 48;
    hi.fast.n_phi = 48;
    compare_engines(&s, &hi, inc, 3, 12, 84, 100000, 4.0, 0.005, "standard, fine fast");
    compare_engines(&s, &FAST, inc, 3, 12, 84, 100000, 4.0, 0.02, "standard, default fast");
    s.rough = SIM_ROUGH_FRONT;
    s.absorption = 0.05;
    compare_engines(&s, &hi, inc, 3, 12, 84, 100000, 4.0, 0.005, "rough front, absorbing");
}

/* Correlated shadowing in the fast engine (its rows' G2 does not factor as
 * separable G1 times G1 does) against the mc engine, which draws each
 * facet's shadowing from sim_rough: rough back and front, GGX 0.6 (where
 * the two forms differ by 1 to 3 % of peak, more than the tolerance), and
 * the plan's evaluation the same as sim_run's one-evaluation plan. */
static void correlated_shadowing_fast_agrees_with_mc(void **st)
{
    (void)st;
    char err[SIM_ERRLEN];
    sim_scene s = tu_scene();
    assert_int_equal(sim_ndf_parse("ggx:alpha=0.6", &s.ndf, err, sizeof err), 0);
    s.shadowing = SIM_SHADOW_CORRELATED;
    static const double inc[] = {0, 45, 75};
    sim_opts hi = {0};
    hi.fast.n_mu = 48;
    hi.fast.n_phi = 48;
    long photons = tu_light() ? 20000 : 100000;
    compare_engines(&s, &hi, inc, 3, 12, 84, photons, 4.0, 0.005, "correlated, rough back");
    /* the forms differ where both engines agree: the test sees the change */
    sim_point p[64];
    size_t n = tu_curve(p, SIM_SIDE_T, 60.0, -84.0, 84.0, 6.0);
    n += tu_curve(p + n, SIM_SIDE_R, 60.0, -84.0, 40.0, 6.0); /* off the delta at +60 */
    sim_result c = tu_run(&s, &hi, p, n);
    s.shadowing = SIM_SHADOW_SEPARABLE;
    sim_result sep = tu_run(&s, &hi, p, n);
    double peak = 0.0, most = 0.0;
    for (size_t k = 0; k < n; k++)
        peak = fmax(peak, c.bsdf[k]);
    for (size_t k = 0; k < n; k++)
        most = fmax(most, fabs(c.bsdf[k] - sep.bsdf[k]) / peak);
    assert_true(most > 0.01);
    /* a plan evaluated for the scene's density, as sim_run's */
    s.shadowing = SIM_SHADOW_CORRELATED;
    sim_plan *plan = NULL;
    double v[64];
    assert_int_equal(sim_plan_new(&s, p, n, &hi.fast, &plan, err, sizeof err), 0);
    assert_int_equal(sim_plan_eval(plan, &s.ndf, v, NULL, err, sizeof err), 0);
    for (size_t k = 0; k < n; k++)
        assert_true(fabs(v[k] - c.bsdf[k]) <= 1e-9 * peak + 1e-9 * fabs(c.bsdf[k]));
    sim_plan_free(plan);
    sim_result_free(&c);
    sim_result_free(&sep);
    s.rough = SIM_ROUGH_FRONT;
    compare_engines(&s, &hi, inc, 3, 12, 84, photons, 4.0, 0.005, "correlated, rough front");
}

/* Fewer path orders for an absorbing plate or a loose tolerance. */
static void orders_follow_tolerance(void **st)
{
    (void)st;
    sim_scene s = tu_scene();
    sim_point p = {SIM_SIDE_T, 60 * DEG, 40 * DEG, 0};
    sim_opts tight = {0}, loose = {0};
    tight.fast.tol = 1e-9;
    loose.fast.tol = 1e-3;
    sim_result a = tu_run(&s, &tight, &p, 1), b = tu_run(&s, &loose, &p, 1);
    s.absorption = 1.0;
    sim_result c = tu_run(&s, &tight, &p, 1);
    print_message("orders: tol 1e-9 %d, tol 1e-3 %d, absorbing %d\n", a.energy[0].orders, b.energy[0].orders,
                  c.energy[0].orders);
    assert_true(a.energy[0].orders > b.energy[0].orders);
    assert_true(a.energy[0].orders > c.energy[0].orders);
    assert_true(fabs(a.bsdf[0] - b.bsdf[0]) < 1e-3 * a.bsdf[0] + 1e-6);
    sim_result_free(&a);
    sim_result_free(&b);
    sim_result_free(&c);
}

/* The detector centred on the polished face's delta sees F / Omega_d more
 * than a point detector's diffuse value; with a beam cone, the overlap. */
static void detector_on_the_delta(void **st)
{
    (void)st;
    sim_scene s = tu_scene();
    double ti = 30 * DEG, rho = s.detector, F = sim_fresnel(cos(ti), 1.0, s.n);
    double omega = 2 * M_PI * (1 - cos(rho));
    sim_point p[3] = {{SIM_SIDE_R, ti, ti, 0}, {SIM_SIDE_R, ti, ti + rho, 0}, {SIM_SIDE_R, ti, ti + 2 * rho, 0}};
    sim_result a = tu_run(&s, &FAST, p, 3);
    sim_scene pt = s;
    pt.detector = 0;
    sim_result b = tu_run(&pt, &FAST, p, 1);
    double expect = F / (omega * cos(ti));
    assert_true(fabs(a.bsdf[0] - b.bsdf[0] - expect) < 2e-3 * expect);
    assert_true(isfinite(a.bsdf[1]) && a.bsdf[1] > 0); /* exactly on the edge: finite */
    assert_true(a.bsdf[2] < 0.01 * expect);           /* beyond it: diffuse only */
    sim_opts o = mc(20000);
    sim_result m = tu_run(&s, &o, p, 1);
    assert_true(fabs(m.bsdf[0] - a.bsdf[0]) < 4 * m.std[0] + 1e-3 * a.bsdf[0]);
    /* a beam cone as wide as the detector, offset by its radius */
    s.divergence = rho;
    sim_result c = tu_run(&s, &FAST, p, 2);
    double lens = (2 * acos(0.5) - 0.5 * sqrt(3.0)) / M_PI; /* overlap of equal disks at d = r */
    assert_true(fabs(c.bsdf[1] / (F / (omega * cos(ti + rho))) - lens) < 0.02);
    sim_result_free(&a);
    sim_result_free(&b);
    sim_result_free(&m);
    sim_result_free(&c);
}

/* ---- hard cases ---- */

typedef struct {
    const char *name, *ndf;
    double n, thick, absorb, ti, det, div;
    int shadow, front;
} hard_case;

static const hard_case hard[] = {
    {"narrow 0.5 deg lobe", "gauss:sigma=0.5", 1.5, 2, 0, 30, 0.5, 0.1, 1, 0},
    {"narrow 0.5 deg, front", "gauss:sigma=0.5", 1.5, 2, 0, 30, 0.5, 0.1, 1, 1},
    {"narrow 1 deg, n = 2.4", "gauss:sigma=1", 2.4, 2, 0, 50, 0.5, 0, 1, 1},
    {"very rough gauss 40", "gauss:sigma=40", 1.5, 2, 0, 45, 0.5, 0, 1, 0},
    {"very rough cauchy 30", "cauchy:gamma=30", 1.5, 2, 0, 45, 0.5, 0, 1, 1},
    {"grazing 85 deg", "gauss:sigma=10", 1.5, 2, 0, 85, 0.5, 0.1, 1, 0},
    {"grazing 89 deg", "ggx:alpha=0.2", 1.5, 2, 0, 89, 0.5, 0, 1, 1},
    {"n = 1.01", "gauss:sigma=10", 1.01, 2, 0, 40, 0.5, 0, 1, 0},
    {"n = 1.01, front", "gauss:sigma=10", 1.01, 2, 0, 40, 0.5, 0, 1, 1},
    {"n = 2.4 trapping", "gauss:sigma=15", 2.4, 2, 0, 60, 0.5, 0, 1, 0},
    {"theta0 = 20", "gauss:sigma=5,theta0=20", 1.5, 2, 0, 30, 0.5, 0, 1, 0},
    {"thick absorbing", "gauss:sigma=10", 1.5, 20, 0.5, 45, 0.5, 0, 1, 1},
    {"steep hybrid", "hybrid:gauss:sigma=5;0:4,0.5:-3,1:2,2:0", 1.5, 2, 0, 20, 0.5, 0, 1, 0},
};

static sim_scene hard_scene(const hard_case *h)
{
    sim_scene s = tu_scene();
    char err[SIM_ERRLEN];
    if (sim_ndf_parse(h->ndf, &s.ndf, err, sizeof err))
        fail_msg("%s: %s", h->name, err);
    s.n = h->n;
    s.thickness = h->thick;
    s.absorption = h->absorb;
    s.detector = h->det * DEG;
    s.divergence = h->div * DEG;
    s.shadowing = h->shadow;
    s.rough = h->front ? SIM_ROUGH_FRONT : SIM_ROUGH_BACK;
    return s;
}

static void hard_cases_are_sane(void **st)
{
    (void)st;
    for (size_t k = 0; k < sizeof hard / sizeof hard[0]; k++) {
        const hard_case *h = &hard[k];
        sim_scene s = hard_scene(h);
        sim_point p[128];
        double step = tu_light() ? 9 : 6; /* the sanitizer: the code paths on fewer points */
        size_t n = tu_curve(p, SIM_SIDE_T, h->ti, -89, 89, step);
        n += tu_curve(p + n, SIM_SIDE_R, h->ti, -89, 89, step);
        /* and right on the specular directions */
        p[n++] = (sim_point){SIM_SIDE_R, h->ti * DEG, h->ti * DEG, 0};
        p[n++] = (sim_point){SIM_SIDE_T, h->ti * DEG, h->ti * DEG, 0};
        sim_result a = tu_run(&s, &FAST, p, n);
        for (size_t i = 0; i < n; i++)
            if (!isfinite(a.bsdf[i]) || a.bsdf[i] < 0)
                fail_msg("%s: value %g at point %zu", h->name, a.bsdf[i], i);
        sim_result_free(&a);
        /* energy: never above 1 (with shadowing); the hemisphere integrals
         * are statistics, held in the release build */
        if (h->shadow && !tu_light()) {
            double R, T;
            fast_energy(&s, &FAST, h->ti * DEG, &R, &T);
            print_message("%-22s R %.4f T %.4f loss or absorbed %.4f\n", h->name, R, T, 1 - R - T);
            if (!(R + T <= 1.0 + 3e-3) || R < 0 || T < 0)
                fail_msg("%s: R + T = %.5f", h->name, R + T);
        }
    }
}

static void hard_cases_engines_agree(void **st)
{
    (void)st;
    for (size_t k = 0; k < sizeof hard / sizeof hard[0]; k++) {
        const hard_case *h = &hard[k];
        sim_scene s = hard_scene(h);
        double inc[1] = {h->ti};
        sim_opts hi = {0};
        hi.fast.n_mu = 48;
        hi.fast.n_phi = 48;
        print_message("engines on: %s\n", h->name);
        /* n near 1, R beyond 80 deg: light trapped by TIR between 82 and
         * 90 deg in the glass leaves there; mc gets it from rare photons,
         * so its mean grows with the photon count (at 84 deg: 2.84e-4 from
         * 40k photons, 2.84 to 3.08e-4 from 400k over four seeds, 2.91e-4
         * from 4M) while its error estimate stays at 0.1 %; fast converges
         * to 3.03e-4 (n_mu 48 to 64, n_phi 48 to 96). Not comparable there. */
        double tsmax = h->n < 1.05 ? 77 : 84;
        compare_engines(&s, &hi, inc, 1, tu_light() ? 21 : 7, tsmax, tu_light() ? 20000 : 40000, 4.5, 0.01, h->name);
    }
}

/* A plan's rows built on several threads make the same plan: every output
 * of its evaluation bit for bit as from one thread (the gathering keeps
 * the rows' order), for a kept plan and a one-evaluation one alike; and an
 * evaluation on several threads (sim_plan_eval_on: the modes, then the
 * points shared) gives the same bits as on one, for a full plan, a
 * first-scattering plan and a plan of fewer points than threads. */
static void plan_threads_change_nothing(void **st)
{
    (void)st;
    sim_scene s = tu_scene();
    s.divergence = 0.1 * DEG;
    sim_point p[4 * 90];
    size_t n = 0;
    for (int i = 0; i < 2; i++)
        for (int side = 0; side < 2; side++)
            n += tu_curve(p + n, (sim_side)side, 30.0 * i + 15.0, -89, 89, 2);
    double v[3][4 * 90], d[3][4 * 90];
    for (int t = 0; t < 3; t++) {
        sim_fast_opts f = {0};
        f.threads = t + 1;
        sim_plan *plan;
        char err[SIM_ERRLEN];
        if (sim_plan_new(&s, p, n, &f, &plan, err, sizeof err))
            fail_msg("%s", err);
        if (sim_plan_eval(plan, &s.ndf, v[t], NULL, err, sizeof err))
            fail_msg("%s", err);
        for (int e = 2; e <= 20; e += 9) { /* 2, 11 and 20 (more than it runs: 16) */
            double ve[4 * 90];
            assert_int_equal(sim_plan_eval_on(plan, e, &s.ndf, ve, NULL, err, sizeof err), 0);
            assert_memory_equal(ve, v[t], sizeof(double) * n);
        }
        sim_plan_free(plan);
        f.orders = 1;
        sim_plan *first;
        double v1[4 * 90], ve[4 * 90];
        assert_int_equal(sim_plan_new(&s, p, t == 2 ? 3 : n, &f, &first, err, sizeof err), 0);
        assert_int_equal(sim_plan_eval(first, &s.ndf, v1, NULL, err, sizeof err), 0);
        assert_int_equal(sim_plan_eval_on(first, 5, &s.ndf, ve, NULL, err, sizeof err), 0);
        assert_memory_equal(ve, v1, sizeof(double) * (t == 2 ? 3 : n));
        sim_plan_free(first);
        if (t == 2) { /* 3 points on 5 threads, every path order */
            f.orders = 0;
            assert_int_equal(sim_plan_new(&s, p, 3, &f, &first, err, sizeof err), 0);
            assert_int_equal(sim_plan_eval(first, &s.ndf, v1, NULL, err, sizeof err), 0);
            assert_int_equal(sim_plan_eval_on(first, 5, &s.ndf, ve, NULL, err, sizeof err), 0);
            assert_memory_equal(ve, v1, sizeof(double) * 3);
            sim_plan_free(first);
        }
        sim_opts o = {0};
        o.fast.threads = t + 1;
        sim_result r = tu_run(&s, &o, p, n);
        memcpy(d[t], r.bsdf, sizeof(double) * n);
        sim_result_free(&r);
    }
    for (int t = 1; t < 3; t++) {
        assert_memory_equal(v[t], v[0], sizeof(double) * n);
        assert_memory_equal(d[t], d[0], sizeof(double) * n);
    }
}

/* Without masking a face's albedo P(th) / cos(th) exceeds 1 and grows
 * without bound toward grazing: light trapped by TIR, which escapes only
 * rarely, gains at every bounce and the path series has no finite sum (a
 * limit of the model, not of an engine; only a nearly smooth face, whose
 * light is never trapped, is meaningful without shadowing). The fast engine
 * must say so, not return a truncated or zeroed sum (it once returned the
 * first order alone); with shadowing on the same scene is fine. */
static void shadowing_off_diverges(void **st)
{
    (void)st;
    sim_scene s = tu_scene();
    s.n = 2.4;
    s.ndf.width = 20 * DEG;
    s.shadowing = 0;
    sim_point p = {SIM_SIDE_T, 30 * DEG, 0, 0};
    sim_result r;
    char err[SIM_ERRLEN] = "";
    assert_int_equal(sim_run(&s, &FAST, &p, 1, &r, err, sizeof err), -1);
    assert_non_null(strstr(err, "shadowing off"));
    assert_non_null(strstr(err, "diverges"));
    s.shadowing = 1;
    r = tu_run(&s, &FAST, &p, 1);
    assert_true(isfinite(r.bsdf[0]) && r.bsdf[0] > 0);
    sim_result_free(&r);
}

/* A plan moved to other points (sim_plan_points: base's rows, new seeds
 * and point terms) evaluates as a plan built for those points and base's
 * together (the same grids), bit for bit; on the path series (which
 * keeps only points) as a plan of the new points; an incidence the base
 * lacks, or an exit beyond its air grid, is refused. */
static void plan_points_are_a_plan_of_them(void **st)
{
    (void)st;
    static const char *ndf[] = {"gauss:sigma=10", "gauss:sigma=0.5"};
    for (int c = 0; c < 2; c++) {
        sim_scene s = tu_scene();
        char err[SIM_ERRLEN];
        assert_int_equal(sim_ndf_parse(ndf[c], &s.ndf, err, sizeof err), 0);
        s.divergence = 0.1 * DEG;
        sim_point a[8], b[6];
        for (int k = 0; k < 8; k++) /* the base: incidences 0 and 45 */
            a[k] = (sim_point){(sim_side)(k % 2), (k < 4 ? 0 : 45) * DEG, (-89 + 25 * k) * DEG, 0.0};
        for (int k = 0; k < 6; k++) /* others at the same two, in another order, one off the plane */
            b[k] = (sim_point){(sim_side)((k + 1) % 2), (k % 2 ? 0 : 45) * DEG, (-80 + 31 * k) * DEG,
                               k == 3 ? 0.2 : 0.0};
        sim_fast_opts o = {0};
        sim_plan *base, *moved, *fresh;
        assert_int_equal(sim_plan_new(&s, a, 8, &o, &base, err, sizeof err), 0);
        assert_int_equal(sim_plan_points(base, b, 6, &moved, err, sizeof err), 0);
        sim_point ab[14];
        memcpy(ab, b, sizeof b);
        memcpy(ab + 6, a, sizeof a);
        /* the path series (gauss 0.5) keeps only points: its plan of b alone */
        assert_int_equal(sim_plan_new(&s, ab, c == 0 ? 14 : 6, &o, &fresh, err, sizeof err), 0);
        double vm[6], vf[14];
        assert_int_equal(sim_plan_eval(moved, &s.ndf, vm, NULL, err, sizeof err), 0);
        assert_int_equal(sim_plan_eval(fresh, &s.ndf, vf, NULL, err, sizeof err), 0);
        assert_memory_equal(vm, vf, sizeof vm);
        for (int k = 0; k < 6; k++)
            assert_true(isfinite(vm[k]) && vm[k] >= 0); /* a 0.5 deg lobe far off: 0 */
        sim_point off = {SIM_SIDE_T, 30 * DEG, 0.0, 0.0};
        sim_plan *none = NULL;
        assert_int_equal(sim_plan_points(base, &off, 1, &none, err, sizeof err), -1);
        assert_null(none);
        assert_non_null(strstr(err, "not one of the plan's"));
        if (c == 0) { /* a base whose T reached 30 deg: its air grid ends there */
            sim_point near = {SIM_SIDE_T, 0.0, 30 * DEG, 0.0}, far = {SIM_SIDE_T, 0.0, 75 * DEG, 0.0};
            sim_plan *small;
            assert_int_equal(sim_plan_new(&s, &near, 1, &o, &small, err, sizeof err), 0);
            assert_int_equal(sim_plan_points(small, &far, 1, &none, err, sizeof err), -1);
            assert_non_null(strstr(err, "beyond the plan's"));
            sim_plan_free(small);
        }
        sim_plan_free(moved);
        sim_plan_free(fresh);
        sim_plan_free(base);
    }
}

/* The engine's LU solves the system it factored, also when pivots move
 * rows (its solve once applied the swaps LINPACK's way to a factorisation
 * that swaps whole rows, LAPACK's: a different system whenever a pivot
 * moved; gauss sigma 1 deg hit it). Checked by multiplying the solution
 * back with the matrix, for two right-hand sides at once. */
static void lu_solves_what_it_factored(void **st)
{
    (void)st;
    enum { N = 5, R = 2 };
    const double A[N * N] = {0, 2, 1, 3, 1, 1, 1, 0, 2, 0, 4, 0, 1, 1, 2, 2, 3, 5, 0, 1, 1, 7, 0, 2, 3};
    double a[N * N], b[N * R], x[N * R];
    int piv[N], moved = 0;
    for (int i = 0; i < N * R; i++)
        b[i] = x[i] = 1.0 + i % 3 - 0.5 * (i / 3);
    memcpy(a, A, sizeof a);
    assert_int_equal(sim_lu_factor(a, N, piv), 0);
    for (int k = 0; k < N; k++)
        moved += piv[k] != k;
    assert_true(moved >= 2);
    sim_lu_solve(a, N, piv, x, R);
    for (int r = 0; r < R; r++)
        for (int i = 0; i < N; i++) {
            double s = 0.0;
            for (int j = 0; j < N; j++)
                s += A[i * N + j] * x[j * R + r];
            assert_float_equal(s, b[i * R + r], 1e-12);
        }
    const double S[4] = {1, 2, 2, 4}; /* singular: said, not divided by zero */
    memcpy(a, S, sizeof S);
    assert_int_equal(sim_lu_factor(a, 2, piv), -1);
}

/* Gauss 1 deg with the lab's detector and beam, R and T at 60 and 75
 * deg, under options oa and ob: the worst difference in each curve's peak
 * (the delta's own points left out), said with what differs. */
static double gauss1_near_grazing(const sim_opts *oa, const sim_opts *ob, const char *what)
{
    sim_scene s = tu_scene();
    s.divergence = 0.1 * DEG;
    s.ndf.family = SIM_NDF_GAUSS;
    s.ndf.width = 1.0 * DEG;
    enum { NA = 179, NC = 4 };
    static sim_point p[NC * NA];
    size_t n = 0, at;
    for (int c = 0; c < NC; c++)
        n += tu_curve(p + n, c % 2 ? SIM_SIDE_R : SIM_SIDE_T, c < 2 ? 60.0 : 75.0, -89.0, 89.0, 1.0);
    sim_result a = tu_run(&s, oa, p, n), b = tu_run(&s, ob, p, n);
    double worst = tu_error_of_peak(p, a.bsdf, b.bsdf, n, NA, s.detector + s.divergence + 1e-9, &at);
    print_message("gauss 1 deg: %s %.3f %% of peak at %c %g/%g\n", what, 100.0 * worst,
                  p[at].side == SIM_SIDE_R ? 'R' : 'T', p[at].theta_i / DEG, p[at].theta_s / DEG);
    sim_result_free(&a);
    sim_result_free(&b);
    return worst;
}

/* A narrow lobe near the escape cone: gauss 1 deg, the lab's detector
 * and beam, R and T at 60 and 75 deg, the default against x2 (itself
 * within 0.1 % of x3 and x4 here, README "Reference"), within 0.2 % of
 * each curve's peak (the delta's own points left out). The glass field R
 * reads there near grazing was under-resolved: 0.21 % against x2 (0.27 %
 * against x3) at 103 glass nodes, 0.10 % at 78 with the critical angle's
 * band (sim/plan.c glass_grid). */
static void narrow_lobe_near_the_escape_cone(void **st)
{
    (void)st;
    if (tu_light()) /* two plans of a narrow lobe: the release build's */
        skip();
    sim_opts o = {0}, o2 = {0};
    o2.fast.scale = 2.0;
    assert_true(gauss1_near_grazing(&o, &o2, "default against x2") < 2e-3);
}

/* The rings' tilt quadrature converges, not at random: the glass field
 * has kinks (a panel end) at each incidence's seed total reflection, and
 * a row's ring integral crossing one inside an azimuth piece kinked in
 * the tilt, so gauss 1 deg's R near grazing at 75 deg moved by up to
 * 0.07 % of peak between n_tilt 16 and 64 (0.05 % between 32 and 64 at
 * x4, where it was the reference's largest error). With the azimuth split
 * there (sim/plan_facet.c) 16 against 64 is within 0.03 % (measured
 * 0.016 %). */
static void tilt_rings_converge_at_the_seed_kinks(void **st)
{
    (void)st;
    if (tu_light()) /* a plan of 64 tilt nodes per panel: the release build's */
        skip();
    sim_opts o = {0}, o64 = {0};
    o.fast.n_tilt = 16;
    o64.fast.n_tilt = 64;
    assert_true(gauss1_near_grazing(&o, &o64, "n_tilt 16 against 64") < 3e-4);
}

/* A plan checks its scene and points as sim_run does: a plan used to
 * take a divergence the scene check refuses (the mock detector's 10 deg
 * against 5) and points out of range, unchecked. */
static void plan_checks_its_input(void **st)
{
    (void)st;
    sim_scene s = tu_scene();
    sim_point p[2] = {{SIM_SIDE_T, 30.0 * DEG, 10.0 * DEG, 0.0}, {SIM_SIDE_R, 30.0 * DEG, 20.0 * DEG, 0.0}};
    sim_fast_opts o = {0};
    sim_plan *plan = NULL, *pts = NULL;
    char err[SIM_ERRLEN];
    s.divergence = 6.0 * DEG;
    assert_int_equal(sim_plan_new(&s, p, 2, &o, &plan, err, sizeof err), -1);
    assert_null(plan);
    assert_non_null(strstr(err, "divergence"));
    s = tu_scene();
    p[1].theta_i = 95.0 * DEG;
    assert_int_equal(sim_plan_new(&s, p, 2, &o, &plan, err, sizeof err), -1);
    assert_non_null(strstr(err, "point 2: incidence"));
    p[1].theta_i = 30.0 * DEG;
    assert_int_equal(sim_plan_new(&s, p, 2, &o, &plan, err, sizeof err), 0);
    p[0].theta_s = NAN;
    assert_int_equal(sim_plan_points(plan, p, 2, &pts, err, sizeof err), -1);
    assert_null(pts);
    assert_non_null(strstr(err, "point 1: scattering angle"));
    sim_plan_free(plan);
}

/* nc curves, T and R in turn, at incidences 0, 30, 60 ... deg, -89 to 89
 * deg by 1 deg. */
static size_t t_and_r_curves(sim_point *p, int nc)
{
    size_t n = 0;
    for (int c = 0; c < nc; c++)
        n += tu_curve(p + n, c % 2 ? SIM_SIDE_R : SIM_SIDE_T, 30.0 * (c / 2), -89.0, 89.0, 1.0);
    return n;
}

/* The standard scene with a 0.1 deg beam and a detector of radius det deg. */
static sim_scene detector_scene(double det)
{
    sim_scene s = tu_scene();
    s.divergence = 0.1 * DEG;
    s.detector = det * DEG;
    return s;
}

/* A lobe of angular width w (a gaussian, or GGX's sharper (1 + a^2/w^2)^-2)
 * centred at angle a0 from the cap's centre, at direction d. */
static double cap_lobe(sim_vec d, double a0, double w, int ggx)
{
    sim_vec c0 = sim_v(sin(a0), 0.0, cos(a0));
    double a = acos(fmin(1.0, sim_dot(d, c0)));
    return ggx ? pow(1.0 + a * a / (w * w), -2.0) : exp(-a * a / (2.0 * w * w));
}

/* The cap rules against an independent reference: a lobe's mean over a
 * spherical cap by brute force (a fine polar grid, solid-angle weights),
 * not by the rules' own rings. The code sim_cap_code picks for a gaussian
 * 0.5 deg wide under caps of 0.5, 1 and 2 deg (q = 1, 2, 4), the lobe
 * centred, half a radius off and at the edge, is within 1e-4 of the peak
 * (measured: 2e-5), and for the centred lobe one ring fewer is not (3e-4
 * to 8e-3); GGX's lobe at its rule (twice the rings per q) within 5e-4
 * (measured: 1.9e-4). */
static void cap_rules_average_as_the_sphere_does(void **st)
{
    (void)st;
    enum { NT = 400, NP = 400 };
    for (int ggx = 0; ggx < 2; ggx++)
        for (int r = 0; r < 3; r++)
            for (int o = 0; o < 3; o++) {
                double rho = 0.5 * (1 << r) * DEG, w = 0.5 * DEG, a0 = rho * o / 2.0;
                double sum = 0.0, area = 0.0;
                for (int i = 0; i < NT; i++) {
                    double th = rho * (i + 0.5) / NT;
                    for (int j = 0; j < NP; j++) {
                        double ps = 2.0 * M_PI * (j + 0.5) / NP;
                        sum += sin(th) * cap_lobe(sim_v(sin(th) * cos(ps), sin(th) * sin(ps), cos(th)), a0, w, ggx);
                        area += sin(th);
                    }
                }
                double ref = sum / area, mean[2] = {0.0, 0.0};
                int code = sim_cap_code(rho, w, ggx ? 2.0 : 1.0);
                for (int k = 0; k < 2; k++) {
                    sim_cap cap;
                    sim_vec dir[SIM_CAP_MAX];
                    sim_cap_build(&cap, code - 10 * k, rho);
                    sim_cap_place(&cap, sim_v(0.0, 0.0, 1.0), dir);
                    for (int q = 0; q < cap.n; q++)
                        mean[k] += cap.w[q] * cap_lobe(dir[q], a0, w, ggx);
                }
                assert_true(fabs(mean[0] - ref) < (ggx ? 5e-4 : 1e-4));
                if (!ggx && o == 0)
                    assert_true(fabs(mean[1] - ref) > 2e-4);
            }
}

/* The detector's rule (sim_cap_code) is the smallest that does: the
 * default within 0.02 % of each curve's peak of 15 rings, one ring fewer
 * off by more than 0.05 % (measured: 0.003 to 0.008 % against 0.07 to
 * 0.3 %), for a gaussian (ceil(q) + 1 rings at q = 2 and 4) and for GGX,
 * whose peak is twice as sharp as its tilt scale says (ceil(2q) + 1). */
static void detector_rule_is_the_smallest_that_does(void **st)
{
    (void)st;
    if (tu_light()) /* nine plans, three of 15 rings: the release build's */
        skip();
    static const struct {
        const char *ndf;
        double det;
    } cases[] = {{"gauss:sigma=1", 1.0}, {"gauss:sigma=1", 2.0}, {"ggx:alpha=0.1", 2.0}};
    enum { NA = 179, NC = 4 };
    static sim_point p[NC * NA];
    static double v[3][NC * NA];
    size_t n = t_and_r_curves(p, NC);
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        sim_scene s = detector_scene(cases[c].det);
        char err[SIM_ERRLEN];
        assert_int_equal(sim_ndf_parse(cases[c].ndf, &s.ndf, err, sizeof err), 0);
        sim_fast_opts d = sim_fast_resolve(&s, &(sim_fast_opts){0});
        assert_true(d.det_rule >= SIM_CAP_RINGS(2) && d.det_rule <= SIM_CAP_RINGS(15) &&
                    d.det_rule % SIM_CAP_RINGS(1) == 0);
        int rules[3] = {d.det_rule, d.det_rule - SIM_CAP_RINGS(1), SIM_CAP_RINGS(15)};
        for (int k = 0; k < 3; k++) {
            sim_fast_opts o = {0};
            o.det_rule = rules[k];
            sim_plan *plan;
            assert_int_equal(sim_plan_new(&s, p, n, &o, &plan, err, sizeof err), 0);
            assert_int_equal(sim_plan_eval(plan, &s.ndf, v[k], NULL, err, sizeof err), 0);
            sim_plan_free(plan);
        }
        size_t at;
        double delta = s.detector + s.divergence + 1e-9;
        double e0 = tu_error_of_peak(p, v[0], v[2], n, NA, delta, &at);
        double e1 = tu_error_of_peak(p, v[1], v[2], n, NA, delta, &at);
        print_message("%s, %.0f deg detector: rule %d within %.4f %% of peak of 15 rings, %d rings %.3f %%\n",
                      cases[c].ndf, cases[c].det, d.det_rule, 100.0 * e0, rules[1] / 10, 100.0 * e1);
        assert_true(e0 < 2e-4);
        assert_true(e1 > 5e-4);
    }
}

/* A hybrid table's points (sim/plan.c build_caps): a point whose facets
 * all tilt beyond the table, or between its second and last node, gets
 * the base's or the slope's coarser detector and beam rules; a cap cut by
 * the horizon keeps the fine ones. Against the resolution's rules
 * everywhere (the caller setting them): under two thirds of the terms, the
 * values within 0.05 % of each curve's peak (measured: 0.028 % at most; a
 * rough front's table with a 2 deg detector took the base's rule at R 89
 * deg across the horizon, 0.5 %). A plan of such rules serves only its own
 * table's nodes and a base whose rules would be no finer. */
static void hybrid_points_away_from_the_table(void **st)
{
    (void)st;
    static const struct {
        const char *ndf;
        double det;
        int front;
    } cases[] = {{"hybrid:gauss:sigma=10;0:1.2,1.2:0.9,2.4:0.62,3.6:0.34,4.8:0.05,6:0,7.2:0.01,8.4:0,9.6:0", 0.5, 0},
                 {"hybrid:beckmann:alpha=0.2;0:1,3:0.5,6:0.4,9:0", 0.5, 0},
                 {"hybrid:gauss:sigma=20;0:2,12:1,24:0", 2.0, 1}};
    enum { NA = 179, NC = 6 };
    static sim_point p[NC * NA];
    static double va[NC * NA], vb[NC * NA];
    size_t n = t_and_r_curves(p, NC);
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        sim_scene s = detector_scene(cases[c].det);
        s.rough = cases[c].front ? SIM_ROUGH_FRONT : SIM_ROUGH_BACK;
        char err[SIM_ERRLEN];
        assert_int_equal(sim_ndf_parse(cases[c].ndf, &s.ndf, err, sizeof err), 0);
        sim_fast_opts o = {0}, fine = sim_fast_resolve(&s, &o);
        sim_fast_opts every = {0};
        every.det_rule = fine.det_rule;
        every.beam_rule = fine.beam_rule;
        sim_plan *a, *b;
        assert_int_equal(sim_plan_new(&s, p, n, &o, &a, err, sizeof err), 0);
        assert_int_equal(sim_plan_new(&s, p, n, &every, &b, err, sizeof err), 0);
        assert_int_equal(sim_plan_eval(a, &s.ndf, va, NULL, err, sizeof err), 0);
        assert_int_equal(sim_plan_eval(b, &s.ndf, vb, NULL, err, sizeof err), 0);
        size_t at;
        double delta = cases[c].front ? -1.0 : s.detector + s.divergence + 1e-9;
        double worst = tu_error_of_peak(p, va, vb, n, NA, delta, &at);
        print_message("%s: %zu terms instead of %zu, %.4f %% of peak at %c %g/%g\n", cases[c].ndf, a->n_term,
                      b->n_term, 100.0 * worst, p[at].side == SIM_SIDE_R ? 'R' : 'T', p[at].theta_i / DEG,
                      p[at].theta_s / DEG);
        assert_true(3 * a->n_term < 2 * b->n_term);
        assert_true(worst < 5e-4);
        /* the same table a little smoother serves; other nodes or a much narrower base do not */
        sim_ndf_spec t = s.ndf;
        t.node_logmul[0] = 0.99 * t.node_logmul[0] + 0.01 * t.node_logmul[1];
        assert_true(sim_plan_suits(a, &t));
        t = s.ndf;
        t.node_tilt[1] *= 1.01;
        assert_false(sim_plan_suits(a, &t));
        t = s.ndf;
        t.width *= 0.25;
        assert_false(sim_plan_suits(a, &t));
        sim_plan_free(a);
        sim_plan_free(b);
    }
}

/* The glass grid's panels (sim/plan_grid.c): between the last node below
 * a soft panel end (a band's edge, a long panel's pieces) and the first
 * above it the interpolation takes nodes from both sides (it extrapolated
 * from one before); at a jump it stays on its side, reproducing that
 * side's cubic; and a soft break within 0.3 deg of a kink gives way to the
 * kink, which keeps its clustered panel end (a band edge once dropped a
 * seed's kink that way). */
static void grid_panels_interpolate_as_their_ends_say(void **st)
{
    (void)st;
    static plan_grid g;
    const double jump = 0.6, kink = 1.0, soft = 1.0 - 0.2 * DEG, band_lo = 0.3;
    plan_break br[] = {{jump, PLAN_BREAK_JUMP}, {kink, PLAN_BREAK_KINK}, {soft, PLAN_BREAK_SOFT}};
    plan_band band = {band_lo, jump, 200.0}; /* its edges: soft breaks of its own */
    assert_int_equal(plan_grid_build(&g, 0.0, 0.5 * M_PI, br, 3, 24, &band), 0);
    int at_kink = -1, at_soft = -1, at_band = -1, at_jump = -1;
    for (int k = 0; k < g.np; k++) {
        at_kink = fabs(g.pb[k] - kink) < 1e-12 ? k : at_kink;
        at_band = fabs(g.pb[k] - band_lo) < 1e-12 ? k : at_band;
        at_jump = fabs(g.pb[k] - jump) < 1e-12 ? k : at_jump;
        at_soft = fabs(g.pb[k] - soft) < 1e-12 || fabs(g.pa[k] - soft) < 1e-12 ? k : at_soft;
    }
    assert_true(at_kink >= 0 && at_band >= 0 && at_jump >= 0);
    assert_int_equal(at_soft, -1);
    assert_true(g.kind[at_kink] & 2);     /* clustered at its upper end */
    assert_true(g.kind[at_kink + 1] & 1); /* and the next at its lower */
    assert_true(g.joined[at_band]);
    assert_false(g.joined[at_jump] || g.joined[at_kink]);
    double lw[4];
    /* the soft end: a point between the two panels' outermost nodes */
    int last = g.pstart[at_band + 1] - 1;
    double th = 0.5 * (g.th[last] + g.th[last + 1]);
    int j0 = plan_grid_weights(&g, th, lw);
    assert_true(j0 <= last && j0 + 3 > last);
    /* the jump: just below it, past the panel's last node, the nodes stay below */
    last = g.pstart[at_jump + 1] - 1;
    th = 0.5 * (g.th[last] + jump);
    j0 = plan_grid_weights(&g, th, lw);
    assert_true(j0 + 3 <= last);
    double v = 0.0;
    for (int i = 0; i < 4; i++)
        v += lw[i] * (1.0 + g.th[j0 + i] * (2.0 - g.th[j0 + i] * g.th[j0 + i]));
    assert_float_equal(v, 1.0 + th * (2.0 - th * th), 1e-9);
    /* every angle: 4 nodes inside the grid, weights summing to 1 */
    for (th = 0.0; th <= 0.5 * M_PI; th += 0.0013) {
        j0 = plan_grid_weights(&g, th, lw);
        assert_true(j0 >= 0 && j0 + 3 < g.n);
        assert_float_equal(lw[0] + lw[1] + lw[2] + lw[3], 1.0, 1e-9);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(smooth_limit_is_stokes),
        cmocka_unit_test(rough_energy_bounded_and_counted),
        cmocka_unit_test(helmholtz_reciprocity),
        cmocka_unit_test(fast_agrees_with_mc),
        cmocka_unit_test(correlated_shadowing_fast_agrees_with_mc),
        cmocka_unit_test(orders_follow_tolerance),
        cmocka_unit_test(detector_on_the_delta),
        cmocka_unit_test(hard_cases_are_sane),
        cmocka_unit_test(hard_cases_engines_agree),
        cmocka_unit_test(shadowing_off_diverges),
        cmocka_unit_test(plan_threads_change_nothing),
        cmocka_unit_test(lu_solves_what_it_factored),
        cmocka_unit_test(plan_points_are_a_plan_of_them),
        cmocka_unit_test(narrow_lobe_near_the_escape_cone),
        cmocka_unit_test(tilt_rings_converge_at_the_seed_kinks),
        cmocka_unit_test(plan_checks_its_input),
        cmocka_unit_test(grid_panels_interpolate_as_their_ends_say),
        cmocka_unit_test(cap_rules_average_as_the_sphere_does),
        cmocka_unit_test(detector_rule_is_the_smallest_that_does),
        cmocka_unit_test(hybrid_points_away_from_the_table),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
