/* test_rough.c - one rough dielectric boundary against closed forms of the
 * Walter model, Helmholtz reciprocity, energy (and its smooth limit, the
 * Fresnel equations), and its sampling against its evaluation. */
#include "fresnel.h"
#include "ndf.h"
#include "rough.h"
#include "testutil.h"

static sim_ndf make(const char *text, int shadowing)
{
    sim_ndf_spec s;
    sim_ndf d;
    char err[SIM_ERRLEN];
    if (sim_ndf_parse(text, &s, err, sizeof err) || sim_ndf_init(&d, &s, shadowing, err, sizeof err))
        fail_msg("%s: %s", text, err);
    return d;
}

/* Beckmann at normal incidence, written out here: D(0) = 1/(pi a^2) and
 * G1(normal) = 1, so f_r = F0 / (4 pi a^2) and, through the face,
 * f_t = n^2 (1 - F0) / (pi a^2 (n - 1)^2) (air to glass, eta_o = n). */
static void closed_form_normal_incidence(void **st)
{
    (void)st;
    double a = 0.2, n = 1.5, F0 = ((n - 1) / (n + 1)) * ((n - 1) / (n + 1));
    sim_ndf d = make("beckmann:alpha=0.2", 1);
    sim_rough r = {&d, n};
    sim_vec up = sim_v(0, 0, 1), down = sim_v(0, 0, -1);
    double fr = sim_rough_bsdf(&r, up, up);
    double ft = sim_rough_bsdf(&r, up, down);
    double fr_ref = F0 / (4 * M_PI * a * a), ft_ref = n * n * (1 - F0) / (M_PI * a * a * (n - 1) * (n - 1));
    assert_true(fabs(fr / fr_ref - 1) < 1e-9);
    assert_true(fabs(ft / ft_ref - 1) < 1e-9);
    /* from the glass side: eta_o = 1 and the same half vector */
    double ft2 = sim_rough_bsdf(&r, down, up);
    assert_true(fabs(ft2 / (ft_ref / (n * n)) - 1) < 1e-9);
    sim_ndf_free(&d);
}

/* Off normal, the Walter model for GGX with its closed-form Smith term,
 * written out independently for one reflection geometry. */
static void closed_form_ggx_reflection(void **st)
{
    (void)st;
    double a = 0.3, n = 1.5;
    sim_ndf d = make("ggx:alpha=0.3", 1);
    sim_rough r = {&d, n};
    double ti = 40 * DEG, to = 10 * DEG;
    sim_vec wi = sim_v(sin(ti), 0, cos(ti)), wo = sim_v(-sin(to), 0, cos(to));
    sim_vec h = sim_unit(sim_add(wi, wo));
    double ch = h.z, t2 = (1 - ch * ch) / (ch * ch);
    double D = a * a / (M_PI * pow(ch, 4) * pow(a * a + t2, 2));
    double lam_i = 0.5 * (-1 + sqrt(1 + a * a * tan(ti) * tan(ti)));
    double lam_o = 0.5 * (-1 + sqrt(1 + a * a * tan(to) * tan(to)));
    double F = sim_fresnel(sim_dot(wi, h), 1.0, n);
    double ref = F * D / ((1 + lam_i) * (1 + lam_o)) / (4 * cos(ti) * cos(to));
    assert_true(fabs(sim_rough_bsdf(&r, wi, wo) / ref - 1) < 1e-9);
    sim_ndf_free(&d);
}

/* Reciprocity in the radiance convention: f(i,o) / eta_o^2 = f(o,i) / eta_i^2. */
static void reciprocity(void **st)
{
    (void)st;
    const char *which[] = {"gauss:sigma=12", "cauchy:gamma=6,theta0=5", "beckmann:alpha=0.5", "hybrid:gauss:sigma=8;0:1,4:0"};
    double n = 1.7;
    for (int k = 0; k < 4; k++) {
        sim_ndf d = make(which[k], 1);
        sim_rough r = {&d, n};
        for (int t = 0; t < 200; t++) {
            double a1 = 0.3 + 0.011 * t, a2 = 0.05 + 0.007 * t, p = 0.3 * t;
            sim_vec wi = sim_v(sin(a1) * cos(p), sin(a1) * sin(p), t % 2 ? cos(a1) : -cos(a1));
            sim_vec wo = sim_v(sin(a2), 0, t % 3 ? cos(a2) : -cos(a2));
            double ei = wi.z > 0 ? 1 : n, eo = wo.z > 0 ? 1 : n;
            double f1 = sim_rough_bsdf(&r, wi, wo) / (eo * eo), f2 = sim_rough_bsdf(&r, wo, wi) / (ei * ei);
            assert_true(fabs(f1 - f2) <= 1e-9 * fmax(f1, f2) + 1e-300);
        }
        sim_ndf_free(&d);
    }
}

struct albedo { sim_rough *r; sim_vec wi; int side; };
static double albedo_f(sim_vec wo, double wt, void *p)
{
    struct albedo *a = p;
    (void)wt;
    if (a->side * wo.z <= 0)
        return 0.0;
    return sim_rough_bsdf(a->r, a->wi, wo) * fabs(wo.z);
}

/* Reflected and transmitted fractions by integration over the sphere. */
static void fractions(sim_rough *r, sim_vec wi, double *R, double *T)
{
    double n = r->n, ei = wi.z > 0 ? 1 : n, et = wi.z > 0 ? n : 1;
    double w = fmax(r->ndf->tilt_scale, 0.2 * DEG) / 2;
    struct albedo a = {r, wi, wi.z > 0 ? 1 : -1};
    sim_vec mirror = sim_v(-wi.x, -wi.y, wi.z);
    *R = tu_sphere(albedo_f, &a, mirror, w, 12, 96);
    a.side = -a.side;
    double s = sqrt(wi.x * wi.x + wi.y * wi.y) * ei / et;
    sim_vec straight = s < 1 ? sim_v(-wi.x * ei / et, -wi.y * ei / et, (wi.z > 0 ? -1 : 1) * sqrt(1 - s * s))
                             : sim_v(0, 0, wi.z > 0 ? -1 : 1);
    *T = s < 1 ? tu_sphere(albedo_f, &a, straight, w * (et > ei ? 0.5 : 1.0), 12, 96) : 0.0;
}

/* A nearly smooth face with shadowing off: R and T are Fresnel's. A rough
 * face with shadowing never returns more than it gets. */
static void energy_and_smooth_limit(void **st)
{
    (void)st;
    sim_ndf d = make("gauss:sigma=0.3", 0);
    sim_rough r = {&d, 1.5};
    for (double t = 0; t <= 70; t += 35) {
        for (int side = 1; side >= -1; side -= 2) {
            if (side < 0 && t > 35)
                continue; /* beyond the critical angle from the glass */
            sim_vec wi = sim_v(sin(t * DEG), 0, side * cos(t * DEG));
            double R, T, ei = side > 0 ? 1 : 1.5, et = side > 0 ? 1.5 : 1;
            fractions(&r, wi, &R, &T);
            double F = sim_fresnel(cos(t * DEG), ei, et);
            if (fabs(R - F) > 2e-3 * fmax(F, 0.05) || fabs(T - (1 - F)) > 2e-3)
                fail_msg("smooth limit at %g deg side %d: R %.5f T %.5f vs F %.5f", t, side, R, T, F);
        }
    }
    sim_ndf_free(&d);
    const char *rough[] = {"gauss:sigma=30", "cauchy:gamma=20", "ggx:alpha=0.8"};
    for (int k = 0; k < 3; k++) {
        sim_ndf g = make(rough[k], 1);
        sim_rough rr = {&g, 1.5};
        for (double t = 0; t <= 85; t += 17) {
            for (int side = 1; side >= -1; side -= 2) {
                double R, T;
                fractions(&rr, sim_v(sin(t * DEG), 0, side * cos(t * DEG)), &R, &T);
                if (!(R + T <= 1.0 + 2e-3) || R < 0 || T < 0)
                    fail_msg("%s at %g deg side %d: R + T = %.5f", rough[k], t, side, R + T);
            }
        }
        sim_ndf_free(&g);
    }
}

/* The sampler's weights average to the albedo the BSDF integrates to. */
static void sampling_matches_evaluation(void **st)
{
    (void)st;
    sim_ndf d = make("gauss:sigma=15", 1);
    char err[SIM_ERRLEN];
    assert_int_equal(sim_ndf_prepare_sampling(&d, err, sizeof err), 0);
    sim_rough r = {&d, 1.5};
    for (int side = 1; side >= -1; side -= 2) {
        sim_vec wi = sim_v(sin(30 * DEG), 0, side * cos(30 * DEG));
        double R, T, sr = 0, stt = 0;
        fractions(&r, wi, &R, &T);
        const int N = 400000;
        unsigned long long x = 2463534242ull;
        for (int k = 0; k < N; k++) {
            double u[3];
            for (int j = 0; j < 3; j++)
                u[j] = tu_uniform(&x);
            sim_vec o;
            double w;
            if (sim_rough_sample(&r, wi, u, &o, &w))
                (o.z * wi.z > 0 ? &sr : &stt)[0] += w;
        }
        sr /= N;
        stt /= N;
        if (fabs(sr - R) > 0.01 * fmax(R, 0.05) || fabs(stt - T) > 0.01)
            fail_msg("side %d: sampled R %.4f T %.4f, integrated R %.4f T %.4f", side, sr, stt, R, T);
    }
    sim_ndf_free(&d);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(closed_form_normal_incidence),
        cmocka_unit_test(closed_form_ggx_reflection),
        cmocka_unit_test(reciprocity),
        cmocka_unit_test(energy_and_smooth_limit),
        cmocka_unit_test(sampling_matches_evaluation),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
