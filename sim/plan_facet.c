/* plan_facet.c - integrals over facet normals for the plan engine.
 *
 * The light leaving the rough face toward wo is an integral over facet
 * normals h of D(h) times the facet's geometry times the light arriving
 * along the direction h makes of wo. D depends on the tilt of h only, so h
 * runs on rings of fixed tilt; along a ring (azimuth psi) the integrand
 * has square-root kinks where the facet angle reaches the critical angle
 * (light from the glass), where the facet turns away, and where the
 * generated direction crosses the glass horizon or an angle where the
 * glass field's interpolation kinks (the polished face's critical cosine,
 * each incidence's seed total reflection or jump: without the seeds'
 * splits gauss 1 deg's R at 75/84 deg moved 0.05 % of peak at random as
 * n_tilt went from 32 to 64, and x3 stood 0.079 % from x4; with them
 * 0.015 %, at no cost in the store. Splitting the rings' tilt at those
 * curves' tangencies as well, as at the critical angle's, gave 0.008 %
 * for a third more evaluation time: not kept). For an output in the plane of incidence each kink is
 * where h.wo (linear in cos psi) takes a value found in closed form (or by
 * bisection for refraction), so the azimuth is split there exactly and
 * each piece gets Gauss-Legendre nodes through a smoothstep map. */
#include <math.h>
#include <stdlib.h>

#include "fresnel.h"
#include "sim_plan.h"


double plan_geo_factor(double n, sim_vec wi, sim_vec wo, sim_vec h)
{
    double ci = wi.z, co = wo.z;
    if (ci == 0.0 || co == 0.0)
        return 0.0;
    double eta_i = ci > 0 ? 1.0 : n, eta_o = co > 0 ? 1.0 : n;
    double ih = sim_dot(wi, h), oh = sim_dot(wo, h);
    if (ih * ci <= 0.0 || oh * co <= 0.0) /* chi+ of both G1 */
        return 0.0;
    if (ci * co > 0.0)
        return sim_fresnel(fabs(ih), eta_i, eta_i == 1.0 ? n : 1.0) / (4.0 * fabs(ci) * fabs(co));
    if (ih * oh >= 0.0)
        return 0.0;
    double F = sim_fresnel(fabs(ih), eta_i, eta_o);
    if (F >= 1.0)
        return 0.0;
    double den = eta_i * ih + eta_o * oh;
    return fabs(ih) * fabs(oh) / (fabs(ci) * fabs(co)) * eta_o * eta_o * (1.0 - F) / (den * den);
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* z of the direction refracted into the glass from air direction with
 * wo.z = wz through a facet of tilt cos ct at h.wo = k (monotone in k). */
static double refracted_z(double n, double wz, double ct, double k)
{
    double e = 1.0 / n;
    return -e * wz + (e * k - sqrt(1.0 - e * e * (1.0 - k * k))) * ct;
}

/* The k in [klo, khi] where refracted_z crosses z0, or NAN. */
static double refracted_k(double n, double wz, double ct, double klo, double khi, double z0)
{
    double flo = refracted_z(n, wz, ct, klo) - z0, fhi = refracted_z(n, wz, ct, khi) - z0;
    if ((flo < 0) == (fhi < 0))
        return NAN;
    for (int it = 0; it < 60; it++) {
        double mid = 0.5 * (klo + khi), fm = refracted_z(n, wz, ct, mid) - z0;
        if ((fm < 0) == (flo < 0))
            klo = mid, flo = fm;
        else
            khi = mid;
    }
    return 0.5 * (klo + khi);
}

/* The azimuths psi in (0, pi) of a ring where h.wo = k, appended to br. */
static int add_k(double k, double wx, double wz, double st, double ct, double *br, int nb)
{
    if (!isfinite(k) || fabs(wx * st) < 1e-14)
        return nb;
    double c = (k - wz * ct) / (wx * st);
    if (c > -1.0 && c < 1.0)
        br[nb++] = acos(c);
    return nb;
}

int plan_facet_nodes(const sim_plan *p, sim_vec wo, const double *tilt, const double *tw, int rings, int kpsi,
                     plan_fnode *out, int max)
{
    double n = p->n, muc = p->muc, wx = wo.x, wz = wo.z;
    int k = 0;
    for (int r = 0; r < rings; r++) {
        double t = tilt[r], st = sin(t), ct = cos(t), br[PLAN_PANELS + 8];
        int nb = 0;
        br[nb++] = 0.0;
        br[nb++] = M_PI;
        nb = add_k(0.0, wx, wz, st, ct, br, nb); /* the facet turns away */
        if (wz < 0.0) { /* reflection inside the glass */
            nb = add_k(-muc, wx, wz, st, ct, br, nb);            /* facet-level critical angle */
            for (int q = 0; q < p->nkmu; q++)                    /* generated at a kink of the field */
                nb = add_k((wz - p->kmu[q]) / (2.0 * ct), wx, wz, st, ct, br, nb);
            nb = add_k(wz / (2.0 * ct), wx, wz, st, ct, br, nb); /* generated at the horizon */
        } else { /* refraction from the air */
            double klo = fmax(1e-12, wz * ct - fabs(wx) * st), khi = fmin(1.0, wz * ct + fabs(wx) * st);
            if (khi > klo) {
                for (int q = 0; q < p->nkmu; q++)
                    nb = add_k(refracted_k(n, wz, ct, klo, khi, -p->kmu[q]), wx, wz, st, ct, br, nb);
                nb = add_k(refracted_k(n, wz, ct, klo, khi, 0.0), wx, wz, st, ct, br, nb);
            }
        }
        qsort(br, (size_t)nb, sizeof br[0], cmp_double);
        for (int s = 0; s + 1 < nb; s++) {
            double a = br[s], b = br[s + 1];
            if (b - a < 1e-13)
                continue;
            int m = (int)ceil(kpsi * (b - a) / M_PI);
            if (m < 3)
                m = 3;
            if (m > SIM_GL_MAX)
                m = SIM_GL_MAX;
            const double *gx = p->gl->x[m], *gw = p->gl->w[m];
            for (int q = 0; q < m && k < max; q++) {
                double u = gx[q], psi = a + (b - a) * u * u * (3.0 - 2.0 * u);
                double dpsi = (b - a) * 6.0 * u * (1.0 - u);
                out[k].h = sim_v(st * cos(psi), st * sin(psi), ct);
                out[k].w = 2.0 * tw[r] * st * gw[q] * dpsi; /* both halves of the azimuth */
                out[k++].ring = r;
            }
        }
    }
    return k;
}
