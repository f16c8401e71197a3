/* rough.c - Walter et al. 2007 microfacet reflection and refraction, with
 * Smith masking in the separable form G1(i,m) G1(o,m) or height-correlated
 * (sim_shadowing, the ndf's). */
#include <math.h>

#include "rough.h"

#include "fresnel.h"

static double g1(const sim_ndf *d, sim_vec v, sim_vec m)
{
    /* chi+: the facet must face v on the same side as the macro surface */
    if (sim_dot(v, m) * v.z <= 0.0)
        return 0.0;
    return sim_ndf_g1(d, v.z);
}

/* The masking-shadowing of wi and wo at facet m (both facing it). */
static double g2(const sim_ndf *d, sim_vec wi, sim_vec wo, sim_vec m)
{
    return sim_ndf_g2(d, g1(d, wi, m), g1(d, wo, m), wi.z * wo.z > 0.0);
}

double sim_rough_bsdf(const sim_rough *r, sim_vec wi, sim_vec wo)
{
    double ci = wi.z, co = wo.z;
    if (ci == 0.0 || co == 0.0)
        return 0.0;
    double eta_i = ci > 0 ? 1.0 : r->n, eta_o = co > 0 ? 1.0 : r->n;
    if (ci * co > 0.0) { /* reflection */
        sim_vec h = sim_unit(sim_add(wi, wo));
        if (h.z < 0)
            h = sim_neg(h);
        double D = sim_ndf_D(r->ndf, h.z);
        if (D <= 0.0)
            return 0.0;
        double G = g2(r->ndf, wi, wo, h);
        if (G <= 0.0)
            return 0.0;
        double F = sim_fresnel(fabs(sim_dot(wi, h)), eta_i, eta_i == 1.0 ? r->n : 1.0);
        return F * D * G / (4.0 * fabs(ci) * fabs(co));
    }
    sim_vec h; /* transmission */
    if (!sim_refraction_half(wi, eta_i, wo, eta_o, &h))
        return 0.0;
    double ih = sim_dot(wi, h), oh = sim_dot(wo, h);
    if (ih * oh >= 0.0) /* both on one side of the facet: not a refraction */
        return 0.0;
    double D = sim_ndf_D(r->ndf, h.z);
    if (D <= 0.0)
        return 0.0;
    double G = g2(r->ndf, wi, wo, h);
    if (G <= 0.0)
        return 0.0;
    double F = sim_fresnel(fabs(ih), eta_i, eta_o);
    if (F >= 1.0)
        return 0.0;
    double den = eta_i * ih + eta_o * oh;
    return fabs(ih) * fabs(oh) / (fabs(ci) * fabs(co)) * eta_o * eta_o * (1.0 - F) * D * G / (den * den);
}

int sim_rough_sample(const sim_rough *r, sim_vec wi, const double u[3], sim_vec *wo, double *weight)
{
    double wcorr;
    sim_vec m = sim_ndf_sample(r->ndf, u[0], u[1], &wcorr);
    double im = sim_dot(wi, m);
    if (im * wi.z <= 0.0) /* facet seen from behind: G1 = 0 */
        return 0;
    double eta_i = wi.z > 0 ? 1.0 : r->n, eta_t = wi.z > 0 ? r->n : 1.0;
    double c = fabs(im);
    sim_vec mf = im > 0 ? m : sim_neg(m); /* facet normal on wi's side */
    double F = sim_fresnel(c, eta_i, eta_t);
    sim_vec o;
    if (u[2] < F) {
        o = sim_add(sim_scale(mf, 2.0 * c), sim_neg(wi));
        if (o.z * wi.z <= 0.0)
            return 0;
    } else {
        double e = eta_i / eta_t, k = 1.0 - e * e * (1.0 - c * c);
        if (k < 0.0)
            return 0;
        o = sim_add(sim_scale(wi, -e), sim_scale(mf, e * c - sqrt(k)));
        o = sim_unit(o);
        if (o.z * wi.z >= 0.0)
            return 0;
    }
    double G = g2(r->ndf, wi, o, m);
    if (G <= 0.0)
        return 0;
    *wo = o;
    *weight = wcorr * c * G / (fabs(wi.z) * m.z);
    return 1;
}
