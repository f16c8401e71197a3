/* test_plate_ref.c - the reference solver (tests/ref/plate_ref.h) at a
 * coarse level: energy (the hemispherical integrals of its BSDF against its
 * own bookkeeping, which uses facet-space albedos, not the outputs; and
 * both against the Monte Carlo engine's photon count), Helmholtz
 * reciprocity of R on either plate and of T across the two (which holds
 * only with the n^2 of radiance right at both faces), agreement with the mc
 * engine at points near the escape cone, refusals, and no NaN or negative
 * value on hard cases. Then the fast engine, at its defaults, judged by
 * the reference on the scenes the issue tracker named hardest. */
#include "fresnel.h"
#include "plate_ref.h"
#include "testutil.h"

/* Coarse: level 1 with a looser cubature (the study shows level 1 within
 * 0.02 % of peak at its own tolerance; this is ~3 times looser). */
static ref_opts coarse(void)
{
    ref_opts o = {0};
    o.level = 1;
    o.eps = 3e-3;
    return o;
}

static sim_scene scene(const char *ndf, sim_rough_face face)
{
    sim_scene s = tu_scene();
    char err[SIM_ERRLEN];
    if (sim_ndf_parse(ndf, &s.ndf, err, sizeof err))
        fail_msg("%s", err);
    s.rough = face;
    s.detector = 0.0;
    return s;
}

static void run(const sim_scene *s, const sim_point *p, size_t n, double *v)
{
    ref_opts o = coarse();
    char err[SIM_ERRLEN];
    if (ref_plate_run(s, p, n, &o, v, err, sizeof err))
        fail_msg("ref_plate_run: %s", err);
}

/* The BSDF's integral of |cos| over one hemisphere, on rings around the
 * lobe centre (testutil's ring rule, evaluated by the reference). */
static double hemisphere(const sim_scene *s, double ti, sim_side side, double w, int n_r, int n_psi)
{
    size_t cap = 40 * (size_t)n_r * n_psi;
    struct tu_collect col = {malloc(sizeof(sim_point) * cap), malloc(sizeof(double) * cap), 0, ti, side};
    assert_non_null(col.p);
    assert_non_null(col.wt);
    tu_sphere(tu_collect_fn, &col, tu_specular(ti, side), w, n_r, n_psi);
    double *v = malloc(sizeof(double) * (col.k ? col.k : 1)), sum = 0.0;
    assert_non_null(v);
    run(s, col.p, col.k, v);
    for (size_t i = 0; i < col.k; i++)
        sum += col.wt[i] * v[i];
    free(v);
    free(col.p);
    free(col.wt);
    return sum;
}

static sim_energy mc_energy(const sim_scene *s, double ti, long n)
{
    sim_opts o = {0};
    o.engine = SIM_ENGINE_MC;
    o.samples = n;
    o.seed = 7;
    sim_point p = {SIM_SIDE_R, ti, 0.3, 0.0};
    sim_result r = tu_run(s, &o, &p, 1);
    sim_energy e = r.energy[0];
    sim_result_free(&r);
    return e;
}

/* Lossless plate, beckmann 0.1, ti 60 (half the glass light trapped):
 * the output integrates to the bookkeeping's R and T, and R + T + delta +
 * loss = 1; the bookkeeping agrees with the mc engine's photon count. */
static void energy_is_conserved(void **st)
{
    (void)st;
    double ti = 60.0 * DEG;
    for (int face = 0; face < (tu_light() ? 1 : 2); face++) {
        sim_scene s = scene("beckmann:alpha=0.1", face ? SIM_ROUGH_FRONT : SIM_ROUGH_BACK);
        ref_opts o = coarse();
        ref_energy e;
        char err[SIM_ERRLEN];
        if (ref_plate_energy(&s, ti, &o, &e, err, sizeof err))
            fail_msg("ref_plate_energy: %s", err);
        double tau = sim_ndf_tilt_scale(&s.ndf), wt = 0.5 * (s.n - 1.0) * tau;
        int nr = tu_light() ? 4 : 5, np = tu_light() ? 12 : 24;
        double R = hemisphere(&s, ti, SIM_SIDE_R, face ? tau : 0.5 * tau, nr, np);
        double T = hemisphere(&s, ti, SIM_SIDE_T, wt, nr, np);
        sim_energy m = mc_energy(&s, ti, tu_light() ? 20000 : 200000);
        print_message("rough %s: R %.5f (book %.5f) T %.5f (%.5f) delta %.5f lost %.5f balance %.1e sum %.5f; "
                      "mc R %.5f T %.5f lost %.5f\n",
                      face ? "front" : "back", R, e.r, T, e.t, e.delta, e.lost, e.balance, R + T + e.delta + e.lost,
                      m.r, m.t, m.lost);
        assert_true(fabs(e.balance) < 3e-4);
        assert_true(fabs(R - e.r) < 2e-3);
        assert_true(fabs(T - e.t) < 2e-3);
        assert_true(fabs(R + T + e.delta + e.lost - 1.0) < 3e-3);
        assert_true(e.absorbed == 0.0);
        /* mc: its R holds the first-surface delta */
        double tol = tu_light() ? 1.5e-2 : 4e-3;
        assert_true(fabs(m.r - (e.r + e.delta)) < tol);
        assert_true(fabs(m.t - e.t) < tol);
        assert_true(fabs(m.lost - e.lost) < 0.25 * tol);
    }
}

/* Helmholtz: f(ti -> ts) = f(|ts| -> sign(ts) ti) on R of either plate
 * (ts > 0 swaps the two directions across the normal's plane, ts < 0 keeps
 * the plane); on T across the two plates (the reversed path enters through
 * the other face). Air on both sides: no n^2 between the two ends. */
static void reciprocity(void **st)
{
    (void)st;
    static const double pairs[][2] = {{20, 50}, {60, -30}, {35, 75}, {10, -40}, {0, 40}};
    size_t np = tu_light() ? 2 : sizeof pairs / sizeof pairs[0];
    sim_scene s[2] = {scene("gauss:sigma=10", SIM_ROUGH_BACK), scene("gauss:sigma=10", SIM_ROUGH_FRONT)};
    sim_point p[2][20];
    double v[2][20];
    for (int f = 0; f < 2; f++) {
        size_t k = 0;
        for (size_t i = 0; i < np; i++) {
            double a = pairs[i][0] * DEG, b = pairs[i][1] * DEG;
            p[f][k++] = (sim_point){SIM_SIDE_R, a, b, 0.0};
            p[f][k++] = (sim_point){SIM_SIDE_R, fabs(b), b < 0 ? -a : a, 0.0};
            /* T: forward on the rough-back plate, reversed on the rough-front one */
            p[f][k++] = f ? (sim_point){SIM_SIDE_T, fabs(b), b < 0 ? -a : a, 0.0} : (sim_point){SIM_SIDE_T, a, b, 0.0};
        }
        run(&s[f], p[f], k, v[f]);
    }
    for (size_t i = 0; i < np; i++) {
        const double *b = v[0] + 3 * i, *f = v[1] + 3 * i;
        print_message("(%g, %g): R front %.6g %.6g, R back %.6g %.6g, T back->front %.6g %.6g\n", pairs[i][0],
                      pairs[i][1], f[0], f[1], b[0], b[1], b[2], f[2]);
        assert_true(fabs(f[0] - f[1]) < 2e-3 * fmax(f[0], f[1]));
        assert_true(fabs(b[0] - b[1]) < 2e-3 * fmax(b[0], b[1]));
        assert_true(fabs(b[2] - f[2]) < 2e-3 * fmax(b[2], f[2]));
    }
}

/* Points the fast engine finds hardest (R just inside the escape cone at
 * ti 60, T far from the lobe) against the mc engine, within 4 of its
 * standard errors (and 1 % of the value, for its floor). */
static void agrees_with_mc(void **st)
{
    (void)st;
    for (int face = 0; face < (tu_light() ? 1 : 2); face++) {
        sim_scene s = scene("gauss:sigma=10", face ? SIM_ROUGH_FRONT : SIM_ROUGH_BACK);
        sim_point p[] = {{SIM_SIDE_R, 60 * DEG, 66 * DEG, 0.0}, {SIM_SIDE_R, 60 * DEG, 72 * DEG, 0.0},
                         {SIM_SIDE_R, 60 * DEG, 78 * DEG, 0.0}, {SIM_SIDE_T, 60 * DEG, 10 * DEG, 0.0},
                         {SIM_SIDE_T, 30 * DEG, -40 * DEG, 0.0}};
        size_t n = sizeof p / sizeof p[0];
        double v[5];
        run(&s, p, n, v);
        sim_opts o = {0};
        o.engine = SIM_ENGINE_MC;
        o.samples = tu_light() ? 20000 : 400000;
        o.seed = 3;
        sim_result r = tu_run(&s, &o, p, n);
        for (size_t i = 0; i < n; i++) {
            print_message("rough %s %c ti %2.0f ts %3.0f: ref %.6g mc %.6g +- %.2g\n", face ? "front" : "back",
                          p[i].side == SIM_SIDE_T ? 'T' : 'R', p[i].theta_i / DEG, p[i].theta_s / DEG, v[i],
                          r.bsdf[i], r.std[i]);
            assert_true(fabs(v[i] - r.bsdf[i]) < 4.0 * r.std[i] + 0.01 * v[i]);
        }
        sim_result_free(&r);
    }
}

static void expect_refusal(const sim_scene *s, const sim_point *p, const ref_opts *o, const char *what)
{
    double v = -1.0;
    char err[SIM_ERRLEN] = "";
    assert_int_equal(ref_plate_run(s, p, 1, o, &v, err, sizeof err), -1);
    print_message("%s: %s\n", what, err);
    assert_true(strlen(err) > 0);
}

static void refuses_bad_input(void **st)
{
    (void)st;
    sim_scene s = scene("gauss:sigma=10", SIM_ROUGH_BACK);
    sim_point p = {SIM_SIDE_R, 30 * DEG, 20 * DEG, 0.0};
    ref_opts o = coarse();
    sim_scene d = s;
    d.detector = 0.5 * DEG;
    expect_refusal(&d, &p, &o, "detector");
    d = s;
    d.divergence = 0.2 * DEG;
    expect_refusal(&d, &p, &o, "divergence");
    d = s;
    d.n = 0.9;
    expect_refusal(&d, &p, &o, "n");
    ref_opts bad = o;
    bad.level = REF_LEVEL_MAX + 1;
    expect_refusal(&s, &p, &bad, "level");
    sim_point q = p;
    q.theta_i = 90 * DEG;
    expect_refusal(&s, &q, &o, "incidence");
    q = p;
    q.theta_s = -95 * DEG;
    expect_refusal(&s, &q, &o, "angle");
    q = p;
    q.side = (sim_side)7;
    expect_refusal(&s, &q, &o, "side");
    /* no masking: the face's BSDF and the glass field diverge at grazing */
    d = s;
    d.shadowing = 0;
    expect_refusal(&d, &p, &o, "shadowing off");
}

/* Hard cases of DESIGN.md section 4 that the reference can resolve: no NaN,
 * no negative value, and R and T both present. */
static void hard_cases_are_sane(void **st)
{
    (void)st;
    struct { const char *ndf; double n, t, a; int front; double ti; } hc[] = {
        {"gauss:sigma=10", 1.5, 2, 0, 0, 85},          /* grazing */
        {"gauss:sigma=8", 1.05, 2, 0, 1, 40},          /* n near 1: the critical angle 72 deg */
        {"beckmann:alpha=0.15", 3.0, 2, 0, 0, 50},     /* strong trapping */
        {"gauss:sigma=6,theta0=5", 1.5, 2, 0, 1, 30},  /* tilted facets */
        {"cauchy:gamma=8", 1.5, 10, 1.0, 0, 45},       /* thick, absorbing */
        {"hybrid:gauss:sigma=8;0:0.7,4:0.3,8:0", 1.5, 2, 0, 0, 20},
    };
    size_t nc = tu_light() ? 2 : sizeof hc / sizeof hc[0];
    for (size_t c = 0; c < nc; c++) {
        sim_scene s = scene(hc[c].ndf, hc[c].front ? SIM_ROUGH_FRONT : SIM_ROUGH_BACK);
        s.n = hc[c].n;
        s.thickness = hc[c].t;
        s.absorption = hc[c].a;
        sim_point p[16];
        size_t n = 0;
        for (int side = 0; side < 2; side++)
            for (int k = -3; k <= 4; k++)
                p[n++] = (sim_point){side ? SIM_SIDE_R : SIM_SIDE_T, hc[c].ti * DEG, 22.0 * k * DEG, 0.0};
        double v[16], sum[2] = {0, 0};
        run(&s, p, n, v);
        for (size_t i = 0; i < n; i++) {
            assert_true(isfinite(v[i]) && v[i] >= 0.0);
            sum[p[i].side == SIM_SIDE_R] += v[i];
        }
        print_message("%s n %g %g mm a %g %s ti %g: sum T %.4g R %.4g\n", hc[c].ndf, hc[c].n, hc[c].t, hc[c].a,
                      hc[c].front ? "front" : "back", hc[c].ti, sum[0], sum[1]);
        assert_true(sum[0] > 0.0 && sum[1] > 0.0);
    }
}

/* The fast engine's defaults against the reference (level 2: within
 * 0.003 % of peak of level 4 on these scenes, README "Reference solver")
 * where it is weakest: R and T at ti 45 and 60, point detector, -89 to 89
 * deg. The error is in units of each curve's peak; the bound is the
 * engine's goal, 0.3 % (README's accuracy table: 0.1 to 0.2 % here). GGX
 * on a rough front is the case of the seed's jump (sim/plan.c seed_jumps):
 * without its panel break R at ti 45 erred by 0.48 % at grazing exits. */
static void fast_engine_within_reference(void **st)
{
    (void)st;
    struct { const char *ndf; int front; double bound; } sc[] = {
        {"beckmann:alpha=0.1", 0, 3e-3}, {"ggx:alpha=0.3", 0, 3e-3},
        {"beckmann:alpha=0.3", 1, 3e-3}, {"ggx:alpha=0.3", 1, 3e-3},
    };
    enum { NA = 90, NP = 2 * 2 * NA };
    size_t nc = tu_light() ? 1 : sizeof sc / sizeof sc[0];
    for (size_t c = 0; c < nc; c++) {
        sim_scene s = scene(sc[c].ndf, sc[c].front ? SIM_ROUGH_FRONT : SIM_ROUGH_BACK);
        s.divergence = 0.0;
        sim_point p[NP];
        size_t n = 0;
        for (int k = 0; k < 2; k++)
            for (int side = 0; side < 2; side++)
                for (int a = 0; a < NA; a++)
                    p[n++] = (sim_point){side ? SIM_SIDE_R : SIM_SIDE_T, (45.0 + 15.0 * k) * DEG,
                                         (-89.0 + 2.0 * a) * DEG, 0.0};
        static double ref[NP];
        ref_opts o = {0};
        o.level = 2;
        char err[SIM_ERRLEN];
        if (ref_plate_run(&s, p, n, &o, ref, err, sizeof err))
            fail_msg("ref_plate_run: %s", err);
        sim_opts fo = {0};
        sim_result r = tu_run(&s, &fo, p, n);
        size_t at;
        double worst = tu_error_of_peak(p, r.bsdf, ref, n, NA, -1.0, &at); /* the diffuse BSDF: no delta */
        print_message("%s rough %s: max error %.3f %% of peak at %c ti %g ts %g (fast %.5g, reference %.5g)\n",
                      sc[c].ndf, sc[c].front ? "front" : "back", 100.0 * worst, p[at].side == SIM_SIDE_R ? 'R' : 'T',
                      p[at].theta_i / DEG, p[at].theta_s / DEG, r.bsdf[at], ref[at]);
        assert_true(worst < sc[c].bound);
        sim_result_free(&r);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(energy_is_conserved),
        cmocka_unit_test(reciprocity),
        cmocka_unit_test(agrees_with_mc),
        cmocka_unit_test(refuses_bad_input),
        cmocka_unit_test(hard_cases_are_sane),
        cmocka_unit_test(fast_engine_within_reference),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
