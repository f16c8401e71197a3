/* plate.c - the plate helpers that are not worth inlining, shared by the
 * fast engine's two forms (engine_fast.c, plan*.c). */
#include <math.h>

#include "plate.h"

#include "family.h"
#include "fresnel.h"
#include "quad.h"

double plate_polished_out(const sim_scene *s, double mu)
{
    return (1.0 - sim_fresnel(mu, s->n, 1.0)) * plate_atten(s, mu) / (s->n * s->n);
}

double plate_round_trip(const sim_scene *s, double mu)
{
    double a = plate_atten(s, mu);
    return sim_fresnel(mu, s->n, 1.0) * a * a;
}

int plate_facet_map(double n, sim_vec v, sim_vec h, sim_vec *gen, double *jac)
{
    double vh = sim_dot(v, h);
    if (v.z > 0.0) {
        if (vh <= 0.0)
            return 0;
        double e = 1.0 / n, kk = 1.0 - e * e * (1.0 - vh * vh);
        *gen = sim_unit(sim_add(sim_scale(v, -e), sim_scale(h, e * vh - sqrt(kk))));
        double gh = sim_dot(*gen, h), den = vh + n * gh;
        *jac = den * den / (n * n * fabs(gh)); /* inverse of Walter's eq. 17 */
    } else {
        if (vh >= 0.0)
            return 0;
        *gen = sim_add(sim_scale(h, 2.0 * vh), sim_neg(v));
        *jac = 4.0 * fabs(vh);
    }
    return gen->z < 0.0;
}

void plate_first_arrival(const sim_scene *s, sim_vec beam, sim_vec *wi, double *e0)
{
    sim_vec b = plate_to_local(s, beam);
    if (s->rough == SIM_ROUGH_FRONT) {
        *wi = sim_neg(b);
        *e0 = 1.0;
        return;
    }
    sim_vec d0 = plate_glass_from_beam(b, s->n);
    *wi = sim_neg(d0);
    *e0 = (1.0 - sim_fresnel(b.z, 1.0, s->n)) * plate_atten(s, d0.z);
}

double plate_delta(const sim_scene *s, double ti, sim_vec w, plate_side side)
{
    if (s->rough != SIM_ROUGH_BACK || side != PLATE_SIDE_P || s->detector <= 0.0)
        return 0.0;
    double dist = sim_angle(w, sim_scatter_dir(ti, 0.0, 0));
    double frac = sim_cap_overlap(dist, s->detector, s->divergence);
    if (frac <= 0.0)
        return 0.0;
    return sim_fresnel(cos(ti), 1.0, s->n) * frac / plate_det_solid_angle(s->detector) / fabs(w.z);
}

/* How much sharper than its tilt scale a family's peak is: the tilt scale
 * over the sigma of the gaussian with the same curvature at the peak (1 for
 * a gaussian, sqrt 2 for Cauchy and Beckmann, 2 for GGX), by the shape's
 * fall over a small step. */
static double peak_sharpness(const sim_ndf_spec *d)
{
    const sim_family *f = sim_family_of(d->family);
    if (!f)
        return 2.0;
    double w = f->tilt_scale(d->width), t0 = d->theta0, h = 1e-3 * w;
    double d0 = f->shape(t0, cos(t0), d->width, t0), d1 = f->shape(t0 + h, cos(t0 + h), d->width, t0);
    double fall = d0 > 0.0 ? 1.0 - d1 / d0 : 0.0;
    return fall > 0.0 ? w / (h / sqrt(2.0 * fall)) : 2.0;
}

void plate_cap_rules(const sim_scene *s, double tilt, int *det, int *beam)
{
    double wout = tilt * fmin(2.0, s->n - 1.0);
    double per = s->ndf.n_nodes ? 2.0 : peak_sharpness(&s->ndf); /* a table may have kinks */
    *det = sim_cap_code(s->detector, wout, per);
    *beam = sim_cap_code(s->divergence, wout, per);
}
