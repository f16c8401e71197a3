/* test_export.c - the BSDF files of the rough face as a reader sees them
 * (tests/bsdf_reader.h parses them from the formats' documentation):
 * every value equals the face's BSDF at the angles the file states
 * (directions built here from the documented convention, the BSDF from
 * sim/ directly); every Zemax TIS line equals the integral of BSDF cos by
 * the tests' own ring quadrature; and the tables, linearly interpolated
 * and integrated as an optical-design program does, give back the TIS of
 * each block within 0.2 %. */
#include <gsl/gsl_errno.h>
#include <gsl/gsl_integration.h>
#include <stdint.h>
#include <time.h>

#include "bsdf_reader.h"
#include "export.h"
#include "fresnel.h"
#include "testutil.h"

enum { MAXI = 256 }; /* incidence nodes a file may have here */

/* The outgoing direction at (r, a) about a specular direction of polar
 * angle ts, the convention of export.h written out here independently. */
static sim_vec direction(int from_glass, int btdf, double ts, double r, double a)
{
    int up = from_glass == btdf; /* outgoing on the air side */
    double z = up ? 1 : -1;
    sim_vec s = sim_v(-sin(ts), 0, z * cos(ts)), nrm = sim_v(0, 0, z);
    sim_vec u = sim_add(nrm, sim_scale(s, -sim_dot(nrm, s)));
    u = sim_norm(u) > 1e-12 ? sim_unit(u) : sim_v(1, 0, 0);
    sim_vec v = sim_cross(s, u);
    return sim_add(sim_scale(s, cos(r)), sim_add(sim_scale(u, sin(r) * cos(a)), sim_scale(v, sin(r) * sin(a))));
}

/* The specular polar angle by Snell (grazing where light cannot refract). */
static double snell(int from_glass, int btdf, double n, double ti)
{
    if (!btdf)
        return ti;
    double s = from_glass ? n * sin(ti) : sin(ti) / n;
    return s >= 1 ? M_PI / 2 : asin(s);
}

static double expected(const sim_rough *rough, int from_glass, int btdf, double ti, double ts, double r, double a)
{
    sim_vec wo = direction(from_glass, btdf, ts, r, a);
    int up = from_glass == btdf;
    if ((up ? wo.z : -wo.z) <= 1e-12)
        return 0.0;
    sim_vec wi = sim_v(sin(ti), 0, from_glass ? -cos(ti) : cos(ti));
    return sim_rough_bsdf(rough, wi, wo);
}

/* Six significant digits; values below FIT_VALUE_MIN are written as 0. */
static void close_enough(double got, double want, const char *what)
{
    if (fabs(got - want) > 1e-5 * fabs(want) + FIT_VALUE_MIN)
        fail_msg("%s: file %.9g, model %.9g", what, got, want);
}

static void face_shadowed(fit_face *f, const char *spec, double n, int shadowing)
{
    sim_ndf_spec s;
    char err[SIM_ERRLEN];
    assert_int_equal(sim_ndf_parse(spec, &s, err, sizeof err), 0);
    assert_int_equal(fit_face_init(f, &s, n, shadowing, err, sizeof err), 0);
}

static void face_of(fit_face *f, const char *spec, double n) { face_shadowed(f, spec, n, SIM_SHADOW_SEPARABLE); }

/* A face refuses an index the plate could not have (it used to take any:
 * n = 1 has no critical angle, NaN no geometry at all) and a bad density. */
static void face_refuses_bad_input(void **st)
{
    (void)st;
    sim_ndf_spec s;
    char err[SIM_ERRLEN];
    fit_face f;
    assert_int_equal(sim_ndf_parse("gauss:sigma=10", &s, err, sizeof err), 0);
    const double bad_n[] = {1.0, 0.5, 5.5, NAN};
    for (size_t i = 0; i < sizeof bad_n / sizeof bad_n[0]; i++) {
        assert_int_equal(fit_face_init(&f, &s, bad_n[i], 1, err, sizeof err), -1);
        assert_non_null(strstr(err, "out of range (1, 5]"));
        fit_face_free(&f); /* safe after a failed init */
    }
    s.width = -1.0;
    assert_int_equal(fit_face_init(&f, &s, 1.5, 1, err, sizeof err), -1);
    fit_face_free(&f);
}

/* Every value of one table against the model; light at ti[i] (rad). */
static void check_values(const br_table *t, const sim_rough *rough, int from_glass, const double *ti, const char *what)
{
    int count = 0;
    for (int i = 0; i < t->ni; i++)
        for (int a = 0; a < t->na; a++)
            for (int r = 0; r < t->nr; r++) {
                double want = expected(rough, from_glass, t->btdf, ti[i], t->spec[i] * DEG, t->rad[r] * DEG,
                                       t->az[a] * DEG);
                close_enough(t->v[((size_t)i * t->na + a) * t->nr + r], want, what);
                count += want > 0;
            }
    assert_true(count > t->ni * t->na); /* the lobes are in the table */
}

/* The incidences a file must have, ascending: 0, 89 and 89.5 deg; from
 * the glass the critical angle (to 1e-5 deg) and nodes 0.5 deg either side
 * of it. */
static void check_incidences(const double *deg, int n, int from_glass, double nglass)
{
    double tc = asin(1 / nglass) / DEG;
    int have[6] = {0};
    for (int i = 0; i < n; i++) {
        if (i)
            assert_true(deg[i] > deg[i - 1]);
        have[0] |= deg[i] == 0;
        have[1] |= fabs(deg[i] - 89) < 1e-6; /* Zemax BTDF: Snell backwards from grazing */
        have[2] |= fabs(deg[i] - 89.5) < 1e-6;
        have[3] |= fabs(deg[i] - tc) < 1e-5;
        have[4] |= fabs(deg[i] - (tc - 0.5)) < 1e-5;
        have[5] |= fabs(deg[i] - (tc + 0.5)) < 1e-5;
    }
    assert_true(have[0] && have[1] && have[2]);
    assert_true(!from_glass || (have[3] && have[4] && have[5]));
}

static void ssdd_reads_back(void **st)
{
    (void)st;
    static const char *specs[] = {"gauss:sigma=6", "hybrid:cauchy:gamma=1;0:1,0.5:0.3,1:0"};
    for (int k = 0; k < 2; k++) {
        fit_face f;
        face_of(&f, specs[k], 1.5);
        for (int from = 0; from < 2; from++) {
            fit_buf b = {0};
            fit_export_ssdd(&f, (fit_from)from, specs[k], "2026-12-13", &b);
            assert_false(b.oom);
            assert_int_equal(strncmp(b.data, "VERSION 0.2\n", 12), 0);
            const char *p = b.data;
            for (int t = 0; t < 2; t++) {
                const char *blk = strstr(p, "DATA_TYPE"), *data = blk ? strstr(blk, "DATA ascii\n") : NULL;
                assert_non_null(data);
                char meta[16384];
                snprintf(meta, sizeof meta, "%.*s", (int)(data - blk), blk);
                static const char *keys[] = {"COLOR_MODEL monochrome", "PARAM_TYPE specular_coordinate_system",
                                             "REDUCTION_TYPE bilateral_symmetry", "SOURCE_TYPE generated", "DEVICE",
                                             "CREATION_DATE"};
                for (size_t q = 0; q < sizeof keys / sizeof keys[0]; q++)
                    assert_non_null(strstr(meta, keys[q]));
                br_table tb;
                assert_int_equal(br_read_ssdd(&p, &tb), 0);
                assert_int_equal(tb.btdf, t);
                assert_true(tb.ni > 10 && tb.nr > 10 && tb.na > 10);
                assert_true(tb.rad[tb.nr - 1] == 180 && tb.az[tb.na - 1] == 180);
                check_incidences(tb.inc, tb.ni, from, f.rough.n);
                double ti[MAXI];
                assert_true(tb.ni <= MAXI);
                for (int i = 0; i < tb.ni; i++) { /* PARAM4: each incidence's refraction (Snell) */
                    ti[i] = tb.inc[i] * DEG;
                    if (fabs(tb.spec[i] * DEG - snell(from, t, f.rough.n, ti[i])) > 1e-9)
                        fail_msg("offset at %g deg: specular %.9g, Snell %.9g", tb.inc[i], tb.spec[i],
                                 snell(from, t, f.rough.n, ti[i]) / DEG);
                }
                check_values(&tb, &f.rough, from, ti, "SSDD value");
                br_free(&tb);
            }
            fit_buf_free(&b);
        }
        fit_face_free(&f);
    }
}

/* The tests' own hemisphere integral of BSDF |cos|: rings around the
 * specular direction (testutil's quadrature). */
struct tis_ctx { const sim_rough *rough; sim_vec wi; int up; };

static double tis_integrand(sim_vec d, double wt, void *vp)
{
    (void)wt;
    struct tis_ctx *c = vp;
    if ((c->up ? d.z : -d.z) <= 0)
        return 0.0;
    return sim_rough_bsdf(c->rough, c->wi, d) * fabs(d.z);
}

static double own_tis(const fit_face *f, int from_glass, int btdf, double ti, double ts)
{
    sim_vec c = direction(from_glass, btdf, ts, 0, 0);
    struct tis_ctx ctx = {&f->rough, sim_v(sin(ti), 0, from_glass ? -cos(ti) : cos(ti)), from_glass == btdf};
    /* rings cut by the horizon converge slowly: this many nodes put the
     * reference within 3e-4 of a brute-force grid */
    return tu_sphere(tis_integrand, &ctx, c, fmax(f->width, 0.2 * DEG), 48, 512);
}

/* True incidence behind a Zemax AngleOfIncidence (the specular angle:
 * for BTDF the refracted one, Snell backwards). */
static double zemax_incidence(double spec_deg, int from_glass, int btdf, double n)
{
    if (!btdf)
        return spec_deg;
    double s = sin(spec_deg * DEG) * (from_glass ? 1.0 / n : n);
    return asin(fmin(s, 1.0)) / DEG;
}

static void zemax_reads_back(void **st)
{
    (void)st;
    fit_face f;
    face_of(&f, "gauss:sigma=6", 1.5);
    for (int from = 0; from < 2; from++)
        for (int t = 0; t < 2; t++) {
            fit_buf b = {0};
            fit_export_zemax(&f, (fit_from)from, (fit_scatter)t, "2026-12-13", &b);
            assert_false(b.oom);
            static const char *heads[] = {"Source Measured", "Symmetry PlaneSymmetrical", "SpectralContent Monochrome",
                                          "SampleRotation 1", "DataBegin", "DataEnd"};
            for (size_t h = 0; h < sizeof heads / sizeof heads[0]; h++)
                assert_non_null(strstr(b.data, heads[h]));
            br_table z;
            assert_int_equal(br_read_zemax(b.data, &z), 0);
            assert_int_equal(z.btdf, t);
            assert_true(z.rad[z.nr - 1] == 180 && z.az[z.na - 1] == 180);
            double ti[MAXI], deg[MAXI];
            assert_true(z.ni <= MAXI);
            for (int i = 0; i < z.ni; i++) {
                deg[i] = zemax_incidence(z.spec[i], from, t, f.rough.n);
                ti[i] = deg[i] * DEG;
            }
            if (from && t) { /* refraction from the glass ends at the critical angle, whose node is grazing */
                double tc = asin(1 / f.rough.n) / DEG;
                assert_true(fabs(deg[z.ni - 1] - tc) < 1e-5 && fabs(deg[z.ni - 2] - (tc - 0.5)) < 1e-5);
                assert_true(z.spec[z.ni - 1] > 89.9 && z.spec[z.ni - 1] < 90);
            } else
                check_incidences(deg, z.ni, from, f.rough.n);
            for (int i = 0; i < z.ni; i++) {
                if (tu_light() && i >= 3)
                    break;
                double own = own_tis(&f, from, t, ti[i], z.spec[i] * DEG);
                /* 3e-4: from the glass, facet-level TIR puts kinks in the
                 * reflection lobe's flanks that the rings here cross */
                if (fabs(z.tis[i] - own) > 3e-4 * own + 1e-9)
                    fail_msg("TIS at %g deg: file %.7g, integral %.7g", deg[i], z.tis[i], own);
            }
            check_values(&z, &f.rough, from, ti, "Zemax value");
            br_free(&z);
            fit_buf_free(&b);
        }
    fit_face_free(&f);
}

/* An adaptive reference for the TIS: GSL's Gauss-Kronrod over outgoing
 * directions, the polar angle outside and the azimuth inside, each
 * bisected until it meets 1e-9: it finds the kinks by itself, where
 * fit_face_tis is told them. */
struct cub_ctx {
    const sim_rough *rough;
    sim_vec wi;
    double z, th, st, ct;
    gsl_integration_workspace *in;
};

static double cub_azimuth(double ph, void *vp)
{
    struct cub_ctx *c = vp;
    return sim_rough_bsdf(c->rough, c->wi, sim_v(c->st * cos(ph), c->st * sin(ph), c->z * c->ct));
}

static double cub_polar(double th, void *vp)
{
    struct cub_ctx *c = vp;
    c->th = th;
    c->st = sin(th);
    c->ct = cos(th);
    gsl_function g = {cub_azimuth, c};
    double v, e;
    gsl_integration_qag(&g, 0.0, M_PI, 1e-10, 1e-9, 1000, GSL_INTEG_GAUSS21, c->in, &v, &e);
    return 2.0 * v * c->ct * c->st;
}

static double cubature_tis(const fit_face *f, int from_glass, int btdf, double ti)
{
    gsl_integration_workspace *in = gsl_integration_workspace_alloc(1000), *out = gsl_integration_workspace_alloc(1000);
    assert_non_null(in);
    assert_non_null(out);
    struct cub_ctx c = {&f->rough, sim_v(sin(ti), 0, from_glass ? -cos(ti) : cos(ti)), from_glass == btdf ? 1 : -1,
                        0, 0, 0, in};
    gsl_function g = {cub_polar, &c};
    double v, e;
    gsl_integration_qag(&g, 0.0, 0.5 * M_PI, 1e-10, 1e-9, 1000, GSL_INTEG_GAUSS21, out, &v, &e);
    gsl_integration_workspace_free(in);
    gsl_integration_workspace_free(out);
    return v;
}

/* fit_face_tis integrates over facet normals, split at its kinks; the
 * reference integrates over outgoing directions: two methods that share
 * only the BSDF. Narrow, wide, heavy-tailed, tabulated and ring-shaped
 * (theta0: G1 of the outgoing light falls steeply along a ring there)
 * densities, from either side, out to 85 deg (past the critical angle
 * from the glass; nearer grazing the reference itself fails). */
static void tis_against_cubature(void **st)
{
    (void)st;
    /* the last two with correlated shadowing (the BSDF's G2 is then no product) */
    static const char *specs[] = {"gauss:sigma=1",          "cauchy:gamma=6",
                                  "ggx:alpha=0.3",          "hybrid:gauss:sigma=10;0:1.2,2.5:0.6,5:0",
                                  "gauss:sigma=1,theta0=10", "cauchy:gamma=2,theta0=15",
                                  "ggx:alpha=0.6",          "cauchy:gamma=6"};
    enum { N_SEPARABLE = 6 };
    static const double deg[] = {0, 30, 60, 75, 85};
    double worst = 0.0;
    double t0 = (double)clock() / CLOCKS_PER_SEC;
    gsl_set_error_handler_off(); /* a roundoff warning leaves the estimate, which the comparison judges */
    for (size_t k = 0; k < sizeof specs / sizeof specs[0]; k++) {
        fit_face f;
        face_shadowed(&f, specs[k], 1.5, k < N_SEPARABLE ? SIM_SHADOW_SEPARABLE : SIM_SHADOW_CORRELATED);
        for (int from = 0; from < 2; from++)
            for (int t = 0; t < 2; t++)
                for (size_t i = 0; i < sizeof deg / sizeof deg[0]; i++) {
                    if (tu_light() && i % 2)
                        continue;
                    double ti = deg[i] * DEG;
                    double got = fit_face_tis(&f, (fit_from)from, (fit_scatter)t, ti);
                    double want = cubature_tis(&f, from, t, ti);
                    double rel = fabs(got - want) / fmax(want, 1e-5); /* beyond the critical angle both are 0 */
                    worst = fmax(worst, rel);
                    if (!(rel <= 1e-5))
                        fail_msg("%s%s from %s, %s at %g deg: TIS %.8f, cubature %.8f", specs[k],
                                 k < N_SEPARABLE ? "" : " (correlated)", from ? "glass" : "air", t ? "BTDF" : "BRDF",
                                 deg[i], got, want);
                }
        fit_face_free(&f);
    }
    print_message("facet-space TIS against adaptive cubature: worst %.2e relative (%.1f s)\n", worst, (double)clock() / CLOCKS_PER_SEC - t0);
}

/* From the air at normal incidence through an almost smooth face, the
 * BTDF's TIS approaches Fresnel's transmission: the exports are the face
 * alone, not the plate. */
static void tis_is_the_face_alone(void **st)
{
    (void)st;
    fit_face f;
    face_of(&f, "gauss:sigma=0.5", 1.5);
    double T = fit_face_tis(&f, FIT_FROM_AIR, FIT_BTDF, 0.0), R = fit_face_tis(&f, FIT_FROM_AIR, FIT_BRDF, 0.0);
    double F = sim_fresnel(1.0, 1.0, 1.5);
    print_message("smooth face: R %.6f (F %.6f), T %.6f (1 - F %.6f)\n", R, F, T, 1 - F);
    assert_true(fabs(R - F) < 1e-3 && fabs(T - (1 - F)) < 1e-3);
    fit_face_free(&f);
}

/* A reader's view of the exports: each block of each file, linearly
 * interpolated in the file's own coordinates and integrated by the reader
 * (bsdf_reader.h), against the TIS the file states (Zemax) or the model's
 * TIS at the incidence the file states (SSDD). */
/* Blocks carrying less than this (light from the glass far beyond the
 * critical angle transmits 1e-6) are held to 0.2 % of it, 1e-5 of the
 * incident power. */
#define TIS_FLOOR 0.005

typedef struct {
    double worst[2][2]; /* [ssdd|zemax][brdf|btdf]: max |reader - reference| / reference */
    double at[2][2];    /* incidence (deg, true) of the worst */
    double energy;      /* max |R + T (reader) - R + T (model)| / model, SSDD */
    double rmax;        /* the largest reflectance the reader integrates */
} reader_errs;

static void note(reader_errs *e, int kind, int btdf, double rel, double ti)
{
    if (rel > e->worst[kind][btdf]) {
        e->worst[kind][btdf] = rel;
        e->at[kind][btdf] = ti;
    }
}

/* The Zemax TIS line whose specular angle is spec_deg, or -1. */
static double zemax_tis_at(const br_table *z, double spec_deg)
{
    for (int i = 0; i < z->ni; i++)
        if (fabs(z->spec[i] - spec_deg) < 1e-6)
            return z->tis[i];
    return -1.0;
}

static void reader_check_face(const fit_face *f, int from, reader_errs *e, int verbose)
{
    br_table z[2];
    for (int t = 0; t < 2; t++) {
        fit_buf b = {0};
        fit_export_zemax(f, (fit_from)from, (fit_scatter)t, "2026-12-13", &b);
        assert_false(b.oom);
        assert_int_equal(br_read_zemax(b.data, &z[t]), 0);
        fit_buf_free(&b);
        assert_int_equal(z[t].btdf, t);
        for (int i = 0; i < z[t].ni; i++) {
            double got = br_block_tis(&z[t], i), want = z[t].tis[i];
            double ti = zemax_incidence(z[t].spec[i], from, t, f->rough.n);
            if (verbose)
                print_message("zemax %s %s ti %8.4f spec %8.4f: file TIS %.6f reader %.6f (%+.3f %%)\n",
                              from ? "glass" : "air", t ? "btdf" : "brdf", ti, z[t].spec[i], want, got,
                              100 * (got - want) / want);
            note(e, 1, t, fabs(got - want) / fmax(want, TIS_FLOOR), ti);
            if (!t)
                e->rmax = fmax(e->rmax, got);
        }
    }
    fit_buf b = {0};
    fit_export_ssdd(f, (fit_from)from, "test", "2026-12-13", &b);
    assert_false(b.oom);
    const char *p = b.data;
    br_table s[2];
    for (int t = 0; t < 2; t++) {
        assert_int_equal(br_read_ssdd(&p, &s[t]), 0);
        assert_int_equal(s[t].btdf, t);
    }
    assert_int_equal(s[0].ni, s[1].ni);
    for (int i = 0; i < s[0].ni; i++) {
        double got[2], want[2];
        for (int t = 0; t < 2; t++) {
            got[t] = br_block_tis(&s[t], i);
            /* the Zemax file's TIS of the same block, or where Zemax has
             * none (no refraction), the model's */
            want[t] = zemax_tis_at(&z[t], s[t].spec[i]);
            if (want[t] < 0)
                want[t] = fit_face_tis(f, (fit_from)from, (fit_scatter)t, s[t].inc[i] * DEG);
            if (verbose)
                print_message("ssdd  %s %s ti %8.4f spec %8.4f: model TIS %.6f reader %.6f (%+.3f %%)\n",
                              from ? "glass" : "air", t ? "btdf" : "brdf", s[t].inc[i], s[t].spec[i], want[t],
                              got[t], 100 * (got[t] - want[t]) / want[t]);
            note(e, 0, t, fabs(got[t] - want[t]) / fmax(want[t], TIS_FLOOR), s[t].inc[i]);
        }
        e->rmax = fmax(e->rmax, got[0]);
        double rt = got[0] + got[1], mt = want[0] + want[1];
        e->energy = fmax(e->energy, fabs(rt - mt) / mt);
    }
    for (int t = 0; t < 2; t++) {
        br_free(&s[t]);
        br_free(&z[t]);
    }
    fit_buf_free(&b);
}

/* A reader asked for an incidence between two SSDD nodes interpolates the
 * two blocks: the midpoints of every pair from the glass, against the
 * model's TIS there (fit_face_tis). Returns the worst |error| (fraction of
 * the incident power) between nodes within 1 deg of the critical angle. */
static double midpoints_from_glass(const fit_face *f, int verbose)
{
    fit_buf b = {0};
    fit_export_ssdd(f, FIT_FROM_GLASS, "test", "2026-12-13", &b);
    assert_false(b.oom);
    const char *p = b.data;
    br_table s[2];
    for (int t = 0; t < 2; t++)
        assert_int_equal(br_read_ssdd(&p, &s[t]), 0);
    double tc = asin(1.0 / f->rough.n) / DEG, worst = 0.0;
    for (int i = 0; i + 1 < s[0].ni; i++) {
        double mid = 0.5 * (s[0].inc[i] + s[0].inc[i + 1]);
        if (!verbose && (mid < tc - 1.0 || mid > tc + 1.0))
            continue;
        for (int t = 0; t < 2; t++) {
            double got = br_between_tis(&s[t], i, 0.5);
            double want = fit_face_tis(f, FIT_FROM_GLASS, (fit_scatter)t, mid * DEG);
            if (verbose)
                print_message("between %8.4f and %8.4f, %s at %8.4f: model %.5f reader %.5f (%+.5f)\n", s[0].inc[i],
                              s[0].inc[i + 1], t ? "T" : "R", mid, want, got, got - want);
            if (mid > tc - 1.0 && mid < tc + 1.0)
                worst = fmax(worst, fabs(got - want));
        }
    }
    br_free(&s[0]);
    br_free(&s[1]);
    fit_buf_free(&b);
    return worst;
}

/* The tables as an optical-design program reads them: every block of
 * every file, interpolated linearly and integrated, gives back its TIS
 * within 0.2 % (before the grids were refined: 2.5 % everywhere, 15 % at
 * 89 deg); R + T the model's within 0.2 %, so a reflectance under total
 * reflection stays within 0.2 % of 1; and between the nodes around the
 * critical angle a reader interpolating two blocks stays within 2 % of the
 * incident power of the model (across the old 40 and 45 deg nodes: 19.5 %).
 * A narrow lobe and two wide ones, both sides, both scatter types.
 * GONIO_TEST_VERBOSE=1 prints every block. */
static void tables_integrate_to_tis(void **st)
{
    (void)st;
    static const char *specs[] = {"gauss:sigma=1", "gauss:sigma=20", "beckmann:alpha=0.3"};
    int verbose = getenv("GONIO_TEST_VERBOSE") != NULL, nspec = tu_light() ? 1 : 3;
    for (int k = 0; k < nspec; k++) {
        fit_face f;
        face_of(&f, specs[k], 1.5);
        reader_errs e;
        memset(&e, 0, sizeof e);
        for (int from = 0; from < 2; from++)
            reader_check_face(&f, from, &e, verbose);
        print_message("%-20s worst |reader - TIS| / TIS: ssdd brdf %.3f %% (%g deg) btdf %.3f %% (%g deg), "
                      "zemax brdf %.3f %% (%g deg) btdf %.3f %% (%g deg); R+T %.3f %%; max R %.4f\n",
                      specs[k], 100 * e.worst[0][0], e.at[0][0], 100 * e.worst[0][1], e.at[0][1],
                      100 * e.worst[1][0], e.at[1][0], 100 * e.worst[1][1], e.at[1][1], 100 * e.energy, e.rmax);
        for (int kind = 0; kind < 2; kind++)
            for (int t = 0; t < 2; t++)
                assert_true(e.worst[kind][t] <= 2e-3);
        assert_true(e.energy <= 2e-3 && e.rmax <= 1.002);
        if (!tu_light()) {
            double mid = midpoints_from_glass(&f, verbose);
            print_message("%-20s between nodes near the critical angle: worst |reader - model| %.4f\n", specs[k], mid);
            assert_true(mid <= 0.02);
        }
        fit_face_free(&f);
    }
}

/* The reader itself, on a table written here by hand: a Lambertian BRDF
 * (1/pi on a coarse grid) integrates to 1 at normal incidence and, with the
 * specular direction at 60 deg, still to 1 (the table covers the whole
 * hemisphere out to 180 deg). */
static void reader_integrates_lambert(void **st)
{
    (void)st;
    fit_buf b = {0};
    fit_buf_printf(&b, "Source Measured\nSymmetry PlaneSymmetrical\nSpectralContent Monochrome\nScatterType BRDF\n"
                       "SampleRotation 1\n0\nAngleOfIncidence 2\n0\t60\nScatterAzimuth 7\n");
    for (int a = 0; a <= 180; a += 30)
        fit_buf_printf(&b, "%d%s", a, a < 180 ? "\t" : "\n");
    fit_buf_printf(&b, "ScatterRadial 13\n");
    for (int r = 0; r <= 180; r += 15)
        fit_buf_printf(&b, "%d%s", r, r < 180 ? "\t" : "\n");
    fit_buf_printf(&b, "\nMonochrome\nDataBegin\n");
    for (int i = 0; i < 2; i++) {
        fit_buf_printf(&b, "TIS 1\n");
        for (int k = 0; k < 7 * 13; k++)
            fit_buf_printf(&b, "%.17g%s", 1 / M_PI, k % 13 == 12 ? "\n" : "\t");
    }
    fit_buf_printf(&b, "DataEnd\n");
    assert_false(b.oom);
    br_table z;
    assert_int_equal(br_read_zemax(b.data, &z), 0);
    assert_int_equal(z.ni, 2);
    for (int i = 0; i < 2; i++)
        if (fabs(br_block_tis(&z, i) - 1) > 1e-6)
            fail_msg("Lambert at %g deg: %.9f", z.spec[i], br_block_tis(&z, i));
    assert_true(fabs(br_between_tis(&z, 0, 0.5) - 1) < 1e-6);
    br_free(&z);
    fit_buf_free(&b);
}

static void curves_csv(void **st)
{
    (void)st;
    fit_obs obs[2] = {{{SIM_SIDE_T, 0, -DEG, 0}, 1.5, 0.1}, {{SIM_SIDE_R, 30 * DEG, 2 * DEG, 0}, 0.25, 0}};
    double sim[2] = {1.4, 0.3}, scale[2] = {1, 1};
    fit_result r;
    memset(&r, 0, sizeof r);
    r.sim = sim;
    r.scale = scale;
    r.n_obs = 2;
    fit_buf b = {0};
    fit_export_curves(obs, 2, &r, &b);
    assert_string_equal(b.data, "side,theta_i,theta_s,measured,simulated,std\nT,0,-1,1.5,1.4,0.1\nR,30,2,0.25,0.3,\n");
    fit_buf_free(&b);
}

/* The tables' numbers are printf's "%.6g": fit_buf_value against
 * snprintf itself, text for text, on the cases %g decides between
 * (exponent or not, trailing zeros, rounding up across a power of ten,
 * exact ties, values a rounding away from a tie, signs, zero, NaN, inf,
 * subnormals) and on a million values spread over the tables' range. */
static void values_print_as_printf(void **st)
{
    (void)st;
    static const double edge[] = {0.0,     -0.0,     1.0,      0.5,       1e-4,      9.99999e-5, 9.999995e-5,
                                  1e-5,    123456.0, 999999.0, 999999.5,  1000000.0, 1234565.0,  1234575.0,
                                  0.1,     0.3,      2.5e-9,   1e-9,      9.9999951, 99999.95,   3.0e15,
                                  1e-300,  5e-324,   1e300,    -12.25,    -1e-7,     1e16,       INFINITY,
                                  NAN,     0.000123, 1.5e-17,  999999.49, 9.5,       0.00099999949, 1.234565,
                                  12.34565, -INFINITY, 0.0001234565};
    fit_buf b = {0};
    char want[64];
    long n = 0;
    uint64_t x = 88172645463325252ull;
    for (int i = 0; i < (int)(sizeof edge / sizeof edge[0]) + 1000000; i++) {
        double v;
        if (i < (int)(sizeof edge / sizeof edge[0]))
            v = edge[i];
        else { /* log-uniform over 1e-12 .. 1e8 (xorshift) */
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            v = pow(10.0, -12.0 + 20.0 * (double)(x >> 11) / 9007199254740992.0);
        }
        for (int side = 0; side < 2; side++, v = nextafter(v, INFINITY)) { /* and the next double up */
            b.len = 0;
            fit_buf_value(&b, v, '|');
            assert_false(b.oom);
            snprintf(want, sizeof want, "%.6g|", v);
            n++;
            if (strcmp(b.data, want))
                fail_msg("%.17g: \"%s\", printf \"%s\"", v, b.data, want);
        }
    }
    print_message("fit_buf_value: %ld values, each as printf writes it\n", n);
    fit_buf_free(&b);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(face_refuses_bad_input),
        cmocka_unit_test(ssdd_reads_back),
        cmocka_unit_test(zemax_reads_back),
        cmocka_unit_test(tis_is_the_face_alone),
        cmocka_unit_test(tis_against_cubature),
        cmocka_unit_test(reader_integrates_lambert),
        cmocka_unit_test(tables_integrate_to_tis),
        cmocka_unit_test(curves_csv),
        cmocka_unit_test(values_print_as_printf),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
