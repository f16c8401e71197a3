/* ms_facets.c - the facet integrals of the multiple-scattering tables
 * (ms.c): the first facet's (the albedo and the light it masks) and a ray
 * of the chain's (the light each next facet passes on or lets out), with
 * their kinks, and the closed-form density of a facet's outgoing light.
 * The frames and the quadrature: ms_int.h. */
#define _DEFAULT_SOURCE /* lgamma_r: the tables are made on several threads */
#include <math.h>

#include "fresnel.h"
#include "ms_int.h"
#include "quad.h"

/* The refracted light at a facet with c = v.m is -e v + b m: b, or NAN
 * where the facet totally reflects. */
static double refracted_b(const ms_job *j, double c)
{
    double k = 1.0 - j->e * j->e * (1.0 - c * c);
    return k > 0.0 ? j->e * c - sqrt(k) : NAN;
}

/* z of the light refracted at a facet of tilt cosine ct with c = v.m. */
static double refracted_z(const ms_job *j, double c, double ct) { return -j->e * j->vz + refracted_b(j, c) * ct; }

/* The kink values of c on a ring of tilt cosine ct. */
static int ring_kinks(const ms_job *j, double ct, double *K)
{
    int n = 0;
    K[n++] = 0.0;
    if (j->ct_tir > 0.0)
        K[n++] = j->ct_tir;
    if (!j->albedo)
        return n;
    K[n++] = j->vz / (2.0 * ct); /* reflected o.z = 2 c ct - vz = 0 */
    double lo = j->ct_tir, hi = 1.0, flo = refracted_z(j, lo + 1e-12, ct), fhi = refracted_z(j, hi, ct);
    if (isfinite(flo) && isfinite(fhi) && (flo < 0.0) != (fhi < 0.0)) { /* monotone in c */
        for (int it = 0; it < 36; it++) { /* to 1.5e-11 in c */
            double mid = 0.5 * (lo + hi), fm = refracted_z(j, mid, ct);
            if ((fm < 0.0) == (flo < 0.0))
                lo = mid, flo = fm;
            else
                hi = mid;
        }
        K[n++] = 0.5 * (lo + hi);
    }
    return n;
}

/* The kink functions on the plane of v (cos psi = cp, +-1), whose zeros in
 * the tilt are where a kink curve is tangent to a ring. */
static double kink_at(const ms_job *j, int k, double st, double ct, double cp)
{
    double c = j->vx * st * cp + j->vz * ct;
    switch (k) {
    case 0: return c;
    case 1: return c - j->ct_tir;
    case 2: return 2.0 * c * ct - j->vz;
    default: return refracted_z(j, c, ct);
    }
}

static double kink_fn(const ms_job *j, int k, double t, double cp) { return kink_at(j, k, sin(t), cos(t), cp); }

static int tilt_kinks(const ms_job *j, double *br)
{
    const ms_quad *q = j->q;
    int nb = 0, kinds = j->albedo ? 4 : 2;
    for (int k = 0; k < kinds; k++)
        for (int side = 0; side < 2 && !(k == 1 && j->ct_tir <= 0.0); side++) { /* no total reflection: k 0's */
            double cp = side ? -1.0 : 1.0, t0 = 0.0, f0 = kink_at(j, k, 0.0, 1.0, cp);
            for (int i = 1; i <= MS_SCAN && nb < MS_MAX_KINK; i++) {
                double t1 = q->scan_t[i], f1 = kink_at(j, k, q->scan_s[i], q->scan_c[i], cp);
                if (isfinite(f0) && isfinite(f1) && (f0 < 0.0) != (f1 < 0.0)) {
                    double a = t0, b = t1, fa = f0;
                    for (int it = 0; it < 24; it++) { /* a scan step (<= 0.0044 rad) to 3e-10 */
                        double mid = 0.5 * (a + b), fm = kink_fn(j, k, mid, cp);
                        if (isfinite(fm) && (fm < 0.0) == (fa < 0.0))
                            a = mid, fa = fm;
                        else
                            b = mid;
                    }
                    br[nb++] = 0.5 * (a + b);
                }
                t0 = t1;
                f0 = f1;
            }
        }
    return nb;
}

/* The integrand at one facet, weight w (dw_m and the density in it). */
static void facet(ms_job *j, double w, double st, double ct, double cp, double sp);

/* Integrate over the facets facing v: tilt panels split where kink curves
 * touch a ring, each ring's azimuth split at its kinks. */
void ms_integrate(ms_job *j)
{
    double br[MS_MAX_KINK], th[MS_MAX_TILT], tw[MS_MAX_TILT], K[4], ps[6];
    int nb = tilt_kinks(j, br), nt = sim_ndf_tilt_nodes_kinks(j->q->d, MS_PER_PANEL, br, nb, th, tw, MS_MAX_TILT);
    j->acc[0] = j->acc[1] = 0.0;
    for (int r = 0; r < nt; r++) {
        double st = sin(th[r]), ct = cos(th[r]), a = j->vx * st, b = j->vz * ct;
        double wr = tw[r] * sim_ndf_D_tilt_cos(j->q->d, th[r], ct) * st * 2.0; /* psi over [0, pi], twice */
        if (wr == 0.0 || b + fabs(a) <= 0.0)
            continue;
        int nk = ring_kinks(j, ct, K), np = 0;
        ps[np++] = 0.0;
        ps[np++] = M_PI;
        for (int k = 0; k < nk && fabs(a) > 1e-14; k++) {
            double cp = (K[k] - b) / a;
            if (cp > -1.0 && cp < 1.0)
                ps[np++] = acos(cp);
        }
        for (int x = 1; x < np; x++) /* sort the few */
            for (int y = x; y > 0 && ps[y] < ps[y - 1]; y--) {
                double tmp = ps[y];
                ps[y] = ps[y - 1];
                ps[y - 1] = tmp;
            }
        for (int p = 0; p + 1 < np; p++) {
            double lo = ps[p], hi = ps[p + 1];
            if (hi - lo < 1e-13 || a * cos(0.5 * (lo + hi)) + b <= 0.0)
                continue;
            for (int g = 0; g < MS_PER_PIECE; g++) {
                double u = j->q->gx[g], psi = lo + (hi - lo) * u * u * (3.0 - 2.0 * u);
                double wg = j->q->gw[g] * (hi - lo) * 6.0 * u * (1.0 - u);
                double cp = cos(psi);
                facet(j, wr * wg, st, ct, cp, sqrt(fmax(0.0, 1.0 - cp * cp))); /* psi in [0, pi] */
            }
        }
    }
}

void ms_job_init(ms_job *j, const ms_quad *q, int s, int albedo, double vx, double vz)
{
    *j = (ms_job){.q = q, .s = s, .albedo = albedo, .vx = vx, .vz = vz, .e = q->eta[s] / q->eta[!s], .lv = -1.0};
    j->ct_tir = j->e > 1.0 ? sqrt(1.0 - 1.0 / (j->e * j->e)) : 0.0;
    if (!albedo && vz > 0.0) {
        double g = sim_ndf_g1(q->d, vz);
        int sg;
        j->lv = g > 0.0 ? fmax(1.0 / g - 1.0, 1e-6) : -1.0; /* the limit lv -> 0 to an error of order lv */
        j->lg_lv = j->lv > 0.0 ? lgamma_r(1.0 + j->lv, &sg) : 0.0;
    }
}

/* The chance that light leaving the chain's next facet toward o gets out
 * (g1 = G1(o)), to the ray's own side or through to the other. Smith's
 * heights: a ray starting at height u (the height's CDF, uniform over a
 * ray's starting points) that goes up and is masked meets its facet at a
 * height uniform again, where the mean G1 is right; one going down (its
 * reverse's Lambda lv) meets it below, at x with density
 * (1 + lv)(1 - x^lv) / lv, whence the light gets out to its side with
 * E[x^Lo] = g1 (1 + lv) / (1 + lv + Lo) and to the other side (whose
 * heights are 1 - x) with E[(1 - x)^Lo] = (1 + lv) / lv (g1 - B(1 + lv,
 * 1 + Lo)). Measured against the
 * walk: the mean G1 alone left the lobe from the glass at normal
 * incidence 10 % low at normal exit and twice the walk's at 85 deg. */
double ms_escape(const ms_job *j, double g1, int same_side)
{
    if (j->lv < 0.0 || g1 <= 0.0 || g1 >= 1.0)
        return g1;
    double lo = 1.0 / g1 - 1.0, lv = j->lv;
    if (!isfinite(lo))
        return g1;
    if (same_side)
        return g1 * (1.0 + lv) / (1.0 + lv + lo);
    /* g1 - B = -g1 expm1(ln B / g1): B / g1 = Gamma(1 + lv) Gamma(2 + Lo) / Gamma(2 + lv + Lo) is near 1
     * for a small lv, where the difference would cancel */
    int s2, s3;
    double e = -expm1(j->lg_lv + lgamma_r(2.0 + lo, &s2) - lgamma_r(2.0 + lv + lo, &s3));
    return fmax(0.0, fmin(1.0, (1.0 + lv) / lv * g1 * e));
}

/* cos of the azimuth of (x, y) from +x (0 for a vertical direction). */
static double cos_az(double x, double y)
{
    double r = hypot(x, y);
    return r > 1e-12 ? x / r : 0.0;
}

/* Weight w of light going on from a facet along o (unit, side's frame)
 * into the chain's rays, per mode. */
static void go(ms_job *j, int side, double ox, double oy, double oz, double w)
{
    double t, c = cos_az(ox, oy), cm[SIM_MS_MODES];
    int i = ms_hat(ms_angle_of(oz), 0.0, MS_DAL, SIM_MS_NP, &t) + side * SIM_MS_NP;
    cm[0] = 1.0;
    cm[1] = c;
    for (int m = 2; m < SIM_MS_MODES; m++)
        cm[m] = 2.0 * c * cm[m - 1] - cm[m - 2];
    double *lo = j->next[i], *hi = j->next[i + 1], wl = w * (1.0 - t), wh = w * t;
    for (int m = 0; m < SIM_MS_MODES; m++) {
        lo[m] += wl * cm[m];
        hi[m] += wh * cm[m];
    }
}

/* One facet m, weight w (dw_m and the density in it), met by light along
 * -v: reflection o = 2 c m - v stays in this medium; refraction
 * o = -e v + (e c - cos_t) m goes into the other, whose frame is this one
 * turned over. */
static void facet(ms_job *j, double w, double st, double ct, double cp, double sp)
{
    double mx = st * cp, my = st * sp, c = j->vx * mx + j->vz * ct;
    if (c <= 0.0)
        return;
    const ms_quad *q = j->q;
    int s = j->s;
    double F = sim_fresnel(c, q->eta[s], q->eta[!s]);
    double ox = 2.0 * c * mx - j->vx, oy = 2.0 * c * my, oz = 2.0 * c * ct - j->vz;
    double b = F < 1.0 ? refracted_b(j, c) : NAN;
    double tx = -j->e * j->vx + b * mx, ty = b * my, tz = -j->e * j->vz + b * ct; /* NAN where none */
    if (j->albedo) { /* the first facet: leaving as single scattering does (G2 / G1), else masked */
        double g1i = j->g1i, wv = w * c / j->vz * g1i; /* the visible normals of the incidence */
        double er = oz > 0.0 ? sim_ndf_g2(q->d, g1i, sim_ndf_g1(q->d, oz), 1) / g1i : 0.0;
        j->acc[0] += wv * F * er;
        j->acc[1] += wv * F * (1.0 - er);
        go(j, s, ox, oy, oz, wv * F * (1.0 - er));
        if (isfinite(tz)) {
            double et = tz < 0.0 ? sim_ndf_g2(q->d, g1i, sim_ndf_g1(q->d, -tz), 0) / g1i : 0.0;
            j->acc[0] += wv * (1.0 - F) * et;
            j->acc[1] += wv * (1.0 - F) * (1.0 - et);
            go(j, !s, tx, -ty, -tz, wv * (1.0 - F) * (1.0 - et));
        }
        return;
    }
    double wc = w * c, er = oz > 0.0 ? ms_escape(j, sim_ndf_g1(q->d, oz), 1) : 0.0;
    j->acc[0] += wc;
    j->acc[1] += wc * F * er;
    go(j, s, ox, oy, oz, wc * F * (1.0 - er));
    if (isfinite(tz)) {
        double et = tz < 0.0 ? ms_escape(j, sim_ndf_g1(q->d, -tz), 0) : 0.0;
        j->acc[1] += wc * (1.0 - F) * et;
        go(j, !s, tx, -ty, -tz, wc * (1.0 - F) * (1.0 - et));
    }
}

/* The density per solid angle of the directions light along -v (side s's
 * frame) leaves a facet in, toward o (unit; o.z > 0 this side, < 0 the
 * other side in this frame): the visible normals of v times Fresnel and
 * the Jacobian of the facet's reflection or refraction (Walter's BSDF with
 * |v.z| |o.z|, without the G terms), over the visible area A. */
double ms_leave_density(const ms_quad *q, int s, sim_vec v, sim_vec o, double A)
{
    double ei = q->eta[s], eo = o.z > 0.0 ? ei : q->eta[!s];
    if (o.z > 0.0) {
        sim_vec h = sim_add(v, o);
        double l = sim_norm(h);
        if (l < 1e-12 || h.z <= 0.0)
            return 0.0;
        h = sim_scale(h, 1.0 / l);
        double c = sim_dot(v, h), D = sim_ndf_D(q->d, h.z);
        return c > 0.0 && D > 0.0 ? sim_fresnel(c, ei, q->eta[!s]) * D / (4.0 * A) : 0.0;
    }
    sim_vec h;
    if (!sim_refraction_half(v, ei, o, eo, &h))
        return 0.0;
    double vh = sim_dot(v, h), oh = sim_dot(o, h);
    if (vh <= 0.0 || oh >= 0.0)
        return 0.0;
    double F = sim_fresnel(vh, ei, eo), D = sim_ndf_D(q->d, h.z);
    if (F >= 1.0 || D <= 0.0)
        return 0.0;
    double den = ei * vh + eo * oh;
    return vh * -oh * eo * eo * (1.0 - F) * D / (den * den * A);
}


void ms_quad_init(ms_quad *q, const sim_ndf *d, double n)
{
    *q = (ms_quad){.d = d, .eta = {1.0, n}};
    sim_gl(MS_PER_PIECE, 0.0, 1.0, q->gx, q->gw);
    for (int i = 0; i <= MS_SCAN; i++) {
        q->scan_t[i] = d->tilt_max * i / MS_SCAN;
        q->scan_s[i] = sin(q->scan_t[i]);
        q->scan_c[i] = cos(q->scan_t[i]);
    }
    for (int f = 0; f < MS_NPHI; f++) {
        q->ex_c[f] = cos(M_PI * (f + 0.5) / MS_NPHI);
        q->ex_s[f] = sin(M_PI * (f + 0.5) / MS_NPHI);
        for (int mode = 0; mode < SIM_MS_MODES; mode++)
            q->ex_m[mode][f] = cos(mode * M_PI * (f + 0.5) / MS_NPHI);
    }
    for (int k = 0; k < SIM_MS_N; k++) {
        q->ex_st[k] = sin(ms_node_th(k));
        q->ex_ct[k] = cos(ms_node_th(k));
        q->ex_g[k] = sim_ndf_g1(d, q->ex_ct[k]);
    }
}
