/* test_export.c - the BSDF files of the rough face read back: every value
 * equals the face's BSDF at the angles the file states (directions built
 * here from the documented convention, the BSDF from sim/ directly), and
 * every Zemax TIS line equals the integral of BSDF cos computed here by the
 * tests' own ring quadrature. */
#include "export.h"
#include "fresnel.h"
#include "testutil.h"

typedef struct {
    const char *p;
} reader;

/* Next whitespace-separated token, or NULL at the end. */
static const char *token(reader *r, char *buf, size_t len)
{
    for (;;) {
        while (*r->p == ' ' || *r->p == '\t' || *r->p == '\n' || *r->p == '\r')
            r->p++;
        if (*r->p != '#')
            break;
        while (*r->p && *r->p != '\n') /* a comment line */
            r->p++;
    }
    if (!*r->p)
        return NULL;
    size_t k = 0;
    while (*r->p && *r->p != ' ' && *r->p != '\t' && *r->p != '\n' && *r->p != '\r') {
        if (k + 1 < len)
            buf[k++] = *r->p;
        r->p++;
    }
    buf[k] = '\0';
    return buf;
}

/* Numbers following key on its line. */
static int line_list(const char *text, const char *key, double *v, int max)
{
    const char *at = strstr(text, key);
    assert_non_null(at);
    at += strlen(key);
    int k = 0;
    char *end;
    while (k < max) {
        double x = strtod(at, &end);
        if (end == at)
            break;
        v[k++] = x;
        at = end;
        if (*at == '\n')
            break;
    }
    return k;
}

/* The convention of export.h, written out here independently. */
static sim_vec direction(int from_glass, int btdf, double n, double ti, double r, double a, double *spec_polar)
{
    double ts = ti;
    if (btdf) {
        double s = from_glass ? n * sin(ti) : sin(ti) / n;
        ts = s >= 1 ? M_PI / 2 : asin(s);
    }
    *spec_polar = ts;
    int up = from_glass == btdf; /* outgoing on the air side */
    double z = up ? 1 : -1;
    sim_vec s = sim_v(-sin(ts), 0, z * cos(ts)), nrm = sim_v(0, 0, z);
    sim_vec u = sim_add(nrm, sim_scale(s, -sim_dot(nrm, s)));
    u = sim_norm(u) > 1e-12 ? sim_unit(u) : sim_v(1, 0, 0);
    sim_vec v = sim_cross(s, u);
    return sim_add(sim_scale(s, cos(r)), sim_add(sim_scale(u, sin(r) * cos(a)), sim_scale(v, sin(r) * sin(a))));
}

static double expected(const sim_rough *rough, int from_glass, int btdf, double ti, double r, double a)
{
    double sp;
    sim_vec wo = direction(from_glass, btdf, rough->n, ti, r, a, &sp);
    int up = from_glass == btdf;
    if ((up ? wo.z : -wo.z) <= 1e-12)
        return 0.0;
    sim_vec wi = sim_v(sin(ti), 0, from_glass ? -cos(ti) : cos(ti));
    return sim_rough_bsdf(rough, wi, wo);
}

static void close_enough(double got, double want, const char *what)
{
    if (fabs(got - want) > 2e-8 * fabs(want) + 1e-14)
        fail_msg("%s: file %.9g, model %.9g", what, got, want);
}

static void face_of(fit_face *f, const char *spec, double n)
{
    sim_ndf_spec s;
    char err[SIM_ERRLEN];
    assert_int_equal(sim_ndf_parse(spec, &s, err, sizeof err), 0);
    assert_int_equal(fit_face_init(f, &s, n, 1, err, sizeof err), 0);
}

/* One SSDD data block starting at text: check lists and every value. */
static const char *check_ssdd_block(const char *text, const sim_rough *rough, int from_glass, int btdf)
{
    static double p0[200], p2[200], p3[200], p4[200];
    const char *blk = strstr(text, "DATA_TYPE");
    assert_non_null(blk);
    assert_int_equal(strncmp(blk + 10, btdf ? "btdf" : "brdf", 4), 0);
    const char *data = strstr(blk, "DATA ascii\n");
    assert_non_null(data);
    char meta[4096];
    snprintf(meta, sizeof meta, "%.*s", (int)(data - blk), blk);
    assert_non_null(strstr(meta, "COLOR_MODEL monochrome"));
    assert_non_null(strstr(meta, "PARAM_TYPE specular_coordinate_system"));
    assert_non_null(strstr(meta, "SOURCE_TYPE generated"));
    assert_non_null(strstr(meta, "DEVICE"));
    assert_non_null(strstr(meta, "CREATION_DATE"));
    int n0 = line_list(meta, "PARAM0_LIST", p0, 200), n2 = line_list(meta, "PARAM2_LIST", p2, 200);
    int n3 = line_list(meta, "PARAM3_LIST", p3, 200);
    assert_true(n0 > 10 && n2 > 10 && n3 > 10);
    assert_true(p2[n2 - 1] == 180 && p3[n3 - 1] == 180);
    if (btdf) {
        assert_int_equal(line_list(meta, "PARAM4_LIST", p4, 200), n0);
        for (int i = 0; i < n0; i++) {
            double sp;
            direction(from_glass, 1, rough->n, p0[i] * DEG, 0, 0, &sp);
            close_enough(p4[i], sp / DEG - p0[i], "PARAM4 offset");
        }
    }
    reader rd = {data + strlen("DATA ascii\n")};
    char tok[64];
    int count = 0;
    for (int a = 0; a < n3; a++)
        for (int r = 0; r < n2; r++)
            for (int i = 0; i < n0; i++) {
                assert_non_null(token(&rd, tok, sizeof tok));
                double want = expected(rough, from_glass, btdf, p0[i] * DEG, p2[r] * DEG, p3[a] * DEG);
                close_enough(atof(tok), want, "SSDD value");
                count += want > 0;
            }
    assert_true(count > n0 * n3); /* the lobes are in the table */
    return rd.p;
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
            const char *rest = check_ssdd_block(b.data, &f.rough, from, 0);
            check_ssdd_block(rest, &f.rough, from, 1);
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

static double own_tis(const fit_face *f, int from_glass, int btdf, double ti)
{
    double sp;
    sim_vec c = direction(from_glass, btdf, f->rough.n, ti, 0, 0, &sp);
    struct tis_ctx ctx = {&f->rough, sim_v(sin(ti), 0, from_glass ? -cos(ti) : cos(ti)), from_glass == btdf};
    /* rings cut by the horizon converge slowly: this many nodes put the
     * reference within 3e-4 of a brute-force grid */
    return tu_sphere(tis_integrand, &ctx, c, fmax(f->width, 0.2 * DEG), 48, 512);
}

static void zemax_reads_back(void **st)
{
    (void)st;
    static double aoi[200], az[200], rad[200];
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
            assert_non_null(strstr(b.data, t ? "ScatterType BTDF" : "ScatterType BRDF"));
            /* each list: "Key count" then the values on the next line */
            const char *keys[] = {"AngleOfIncidence", "ScatterAzimuth", "ScatterRadial"};
            double *lists[] = {aoi, az, rad};
            int counts[3];
            for (int k = 0; k < 3; k++) {
                const char *at = strstr(b.data, keys[k]);
                assert_non_null(at);
                counts[k] = atoi(at + strlen(keys[k]));
                const char *nl = strchr(at, '\n');
                assert_int_equal(line_list(nl, "\n", lists[k], 200), counts[k]);
            }
            assert_true(rad[counts[2] - 1] == 90 && az[counts[1] - 1] == 180);
            /* the incidences behind the specular angles: the grid 0..85, 89
             * whose specular direction exists */
            double grid[20];
            int ng = 0;
            for (int g = 0; g <= 85; g += 5)
                grid[ng++] = g;
            grid[ng++] = 89;
            int ni = 0;
            for (int g = 0; g < ng; g++) {
                double sp;
                direction(from, t, f.rough.n, grid[g] * DEG, 0, 0, &sp);
                if (sp < M_PI / 2 - 1e-9) {
                    close_enough(aoi[ni], sp / DEG, "AngleOfIncidence");
                    grid[ni++] = grid[g];
                }
            }
            assert_int_equal(ni, counts[0]);
            reader rd = {strstr(b.data, "DataBegin") + 10};
            char tok[64];
            for (int i = 0; i < ni; i++) {
                assert_string_equal(token(&rd, tok, sizeof tok), "TIS");
                double tis = atof(token(&rd, tok, sizeof tok));
                if (!tu_light() || i < 3) {
                    double own = own_tis(&f, from, t, grid[i] * DEG);
                    /* 3e-4: from the glass, facet-level TIR puts kinks in the
                     * reflection lobe's flanks that the rings here cross */
                    if (fabs(tis - own) > 3e-4 * own + 1e-9)
                        fail_msg("TIS at %g deg: file %.7g, integral %.7g", grid[i], tis, own);
                }
                for (int a = 0; a < counts[1]; a++)
                    for (int r = 0; r < counts[2]; r++) {
                        assert_non_null(token(&rd, tok, sizeof tok));
                        close_enough(atof(tok), expected(&f.rough, from, t, grid[i] * DEG, rad[r] * DEG, az[a] * DEG),
                                     "Zemax value");
                    }
            }
            assert_string_equal(token(&rd, tok, sizeof tok), "DataEnd");
            fit_buf_free(&b);
        }
    fit_face_free(&f);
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

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(ssdd_reads_back),
        cmocka_unit_test(zemax_reads_back),
        cmocka_unit_test(tis_is_the_face_alone),
        cmocka_unit_test(curves_csv),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
