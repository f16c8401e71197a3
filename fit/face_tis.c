/* face_tis.c - the fitted face's total integrated scatter (the Zemax
 * files' TIS lines) as an integral over facet normals rather than over
 * outgoing directions.
 *
 * With dw_o = 4 |i.h| dw_h for reflection and Walter et al.'s Jacobian for
 * refraction, BSDF |cos o| dw_o becomes, in facet space,
 *     D(h) |i.h| / |cos i| G2(i, o) (F or 1 - F) dw_h (G2 as sim_ndf_g2),
 * one factor for both scatter types. Along a ring of facets of one tilt t
 * (azimuth psi) everything but D depends on c = i.h alone, and c is linear
 * in cos psi, so the ring's kinks are values of c in closed form: the facet
 * turning away (c = 0), its total reflection (light from the glass), and
 * the outgoing direction reaching the horizon. The azimuth is split
 * exactly there; the tilt is split at the density's own panels and where a
 * kink first touches a ring (again closed form, in the plane of incidence).
 * For a ring density (theta0) the azimuth is also split where G1 of the
 * outgoing light turns fast. The old rule, over outgoing directions in
 * 1-deg panels, met the kinks inside its panels and needed 120 azimuths of
 * them to reach 2e-4 (8e-4 near grazing); this one is within 2e-6 of an
 * adaptive cubature (test_export) in about a hundredth of the time. */
#include <math.h>
#include <stdlib.h>

#include "export.h"
#include "ms.h"
#include "fresnel.h"
#include "sim_gl.h"

#define PSI_GL 12   /* nodes per azimuth piece (24 changed no TIS by 2e-6) */
#define MAX_KINKS 8 /* tangent tilts */
#define N_DEPTH 5   /* depths about a ring's tilt */
#define GRADE 1     /* tilt panels 0.5 deg either side of each tangent tilt (2: no change) */

typedef struct {
    const fit_face *f;
    double eta_i, eta_o, eta; /* eta = eta_i / eta_o */
    double si, ci, g1i;       /* the incidence, mirrored to +z */
    int brdf;
    double c_tir; /* below this c a facet totally reflects; -1 when none does */
    double depth[N_DEPTH]; /* the outgoing depths (cos) the azimuth is also split at */
    int n_depth;
    double x[PSI_GL], w[PSI_GL];
} tis_ctx;

/* The integrand but D, for a facet of tilt cosine ct with i.h = c. */
static double facet_value(const tis_ctx *k, double c, double ct)
{
    if (c <= 0.0)
        return 0.0;
    double F = sim_fresnel(c, k->eta_i, k->eta_o), oz;
    if (k->brdf)
        oz = 2.0 * c * ct - k->ci; /* o = 2 c h - i */
    else {
        double r = 1.0 - k->eta * k->eta * (1.0 - c * c);
        if (r <= 0.0)
            return 0.0;
        oz = -(-k->eta * k->ci + (k->eta * c - sqrt(r)) * ct); /* o = -eta i + (eta c - cos_t) h, its depth */
    }
    if (oz <= 0.0)
        return 0.0;
    return (k->brdf ? F : 1.0 - F) * sim_ndf_g2(&k->f->ndf, k->g1i, sim_ndf_g1(&k->f->ndf, oz), k->brdf) * c / k->ci;
}

/* The c at which the outgoing direction of a facet of tilt cosine ct is
 * z deep on its side (0: at the horizon; reflection: 2 c ct - cos i = z;
 * refraction: eta c - cos_t = (eta cos i - z) / ct, squared out), or -1
 * where none is. */
static double depth_c(const tis_ctx *k, double ct, double z)
{
    if (ct <= 0.0)
        return -1.0;
    if (k->brdf)
        return (k->ci + z) / (2.0 * ct);
    double K = (k->eta * k->ci - z) / ct;
    if (K == 0.0)
        return -1.0;
    double c = (K * K - 1.0 + k->eta * k->eta) / (2.0 * K * k->eta);
    return k->eta * c - K >= 0.0 && c >= 0.0 && c <= 1.0 ? c : -1.0; /* the square root's branch */
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* The ring at tilt t: 2 int_0^pi of the facet value d psi, split where c
 * meets a kink. */
static double ring(double t, void *vp)
{
    const tis_ctx *k = vp;
    double st = sin(t), ct = cos(t), A = k->si * st, B = k->ci * ct;
    double D = sim_ndf_D_tilt_cos(&k->f->ndf, t, ct);
    if (D <= 0.0)
        return 0.0;
    if (A < 1e-12)
        return D * st * 2.0 * M_PI * facet_value(k, B, ct);
    /* the kinks, and the depths where G1 of the outgoing direction turns
     * fast (steep in psi where the density's mass sits at a large tilt) */
    double kinks[3 + N_DEPTH], br[3 + N_DEPTH + 2];
    int nk = 0, nb = 0;
    kinks[nk++] = 0.0;
    kinks[nk++] = k->c_tir;
    kinks[nk++] = depth_c(k, ct, 0.0);
    for (int j = 0; j < k->n_depth; j++)
        kinks[nk++] = depth_c(k, ct, k->depth[j]);
    br[nb++] = 0.0;
    br[nb++] = M_PI;
    for (int j = 0; j < nk; j++) {
        double u = (kinks[j] - B) / A; /* cos psi there */
        if (kinks[j] >= 0.0 && u > -1.0 && u < 1.0)
            br[nb++] = acos(u);
    }
    if (nb > 2)
        qsort(br, (size_t)nb, sizeof br[0], cmp_double);
    double sum = 0.0;
    for (int p = 0; p + 1 < nb; p++) {
        double a = br[p], h = br[p + 1] - a;
        if (h <= 1e-15 || facet_value(k, A * cos(a + 0.5 * h) + B, ct) <= 0.0)
            continue; /* nothing of the light goes this way on the whole piece */
        /* a smoothstep map: the nodes crowd the ends, where the square-root
         * kinks are */
        for (int i = 0; i < PSI_GL; i++) {
            double u = k->x[i], s = u * u * (3.0 - 2.0 * u), ds = 6.0 * u * (1.0 - u);
            sum += k->w[i] * ds * h * facet_value(k, A * cos(a + h * s) + B, ct);
        }
    }
    return D * st * 2.0 * sum;
}

/* Tilts at which a kink of c first touches a ring (at psi = 0 or pi, in
 * the plane of incidence). */
static int tangent_tilts(const tis_ctx *k, double ti, double *t)
{
    int n = 0;
    t[n++] = 0.5 * M_PI - ti; /* facets turning away */
    if (k->brdf) {            /* the reflected direction at the horizon */
        t[n++] = 0.5 * (0.5 * M_PI - ti);
        t[n++] = 0.5 * (0.5 * M_PI + ti);
    } else if (k->eta * k->si > 1.0) /* the refracted one: cos t = eta sin(ti - t) */
        t[n++] = atan((k->eta * k->si - 1.0) / (k->eta * k->ci));
    if (k->c_tir > 0.0) {
        double tc = acos(k->c_tir);
        t[n++] = fabs(ti - tc);
        t[n++] = ti + tc;
    }
    return n;
}

static double single_tis(const fit_face *f, fit_from from, fit_scatter type, double ti);

double fit_face_tis(const fit_face *f, fit_from from, fit_scatter type, double ti)
{
    double v = single_tis(f, from, type, ti);
    if (f->ms && cos(ti) > 0.0) /* the multiply scattered lobe's energy toward that side */
        v += sim_ms_energy(f->ms, from == FIT_FROM_GLASS, (from == FIT_FROM_GLASS) != (type == FIT_BTDF), cos(ti));
    return v;
}

static double single_tis(const fit_face *f, fit_from from, fit_scatter type, double ti)
{
    tis_ctx k = {.f = f, .brdf = type == FIT_BRDF, .si = sin(fabs(ti)), .ci = cos(ti)}; /* the face is symmetric */
    if (!(k.ci > 0.0))
        return 0.0;
    double n = f->rough.n;
    k.eta_i = from == FIT_FROM_AIR ? 1.0 : n;
    k.eta_o = from == FIT_FROM_AIR ? n : 1.0;
    k.eta = k.eta_i / k.eta_o;
    k.g1i = sim_ndf_g1(&f->ndf, k.ci);
    k.c_tir = k.eta > 1.0 ? sqrt(1.0 - 1.0 / (k.eta * k.eta)) : -1.0;
    sim_gl(PSI_GL, 0.0, 1.0, k.x, k.w);
    /* G1 of a direction e from the horizon changes where facets of tilt
     * about e turn from it: for a ring (theta0) that is a band a lobe wide
     * at the ring's tilt, steep along a ring of facets (12 nodes erred by
     * 4e-4 of the TIS there); depths at those elevations, a lobe width
     * apart (a centred lobe's band at the horizon is the kink's) */
    double w = f->ndf.tilt_scale, t0 = f->ndf.spec.theta0;
    static const double about[] = {-2, -1, 0, 1, 2};
    for (int j = 0; t0 > 0.0 && j < 5; j++)
        if (t0 + about[j] * w > 0.0 && t0 + about[j] * w < 0.5 * M_PI)
            k.depth[k.n_depth++] = sin(t0 + about[j] * w);
    double t[MAX_KINKS], kinks[(2 * GRADE + 1) * MAX_KINKS];
    int nt = tangent_tilts(&k, fabs(ti), t), nk = 0;
    for (int j = 0; j < nt; j++) /* panels graded toward each: square-root kinks */
        for (int g = -GRADE; g <= GRADE; g++)
            kinks[nk++] = t[j] + (g < 0 ? -1 : 1) * (g ? pow(4.0, abs(g) - 1) : 0.0) * 0.5 * M_PI / 180.0;
    return sim_ndf_integrate_kinks(&f->ndf, ring, &k, kinks, nk);
}
