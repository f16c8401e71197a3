/* geom.h - the few vector operations the simulator needs, and the one place
 * that turns the sample-frame angle conventions of DESIGN.md section 3 into
 * unit vectors. Header-only so the inner loops inline them. */
#ifndef SIM_GEOM_H
#define SIM_GEOM_H

#include <math.h>

typedef struct { double x, y, z; } sim_vec;

static inline sim_vec sim_v(double x, double y, double z) { sim_vec v = {x, y, z}; return v; }
static inline double sim_dot(sim_vec a, sim_vec b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
static inline sim_vec sim_add(sim_vec a, sim_vec b) { return sim_v(a.x + b.x, a.y + b.y, a.z + b.z); }
static inline sim_vec sim_scale(sim_vec a, double s) { return sim_v(a.x * s, a.y * s, a.z * s); }
static inline sim_vec sim_neg(sim_vec a) { return sim_v(-a.x, -a.y, -a.z); }
static inline sim_vec sim_cross(sim_vec a, sim_vec b)
{
    return sim_v(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}
static inline double sim_norm(sim_vec a) { return sqrt(sim_dot(a, a)); }
static inline sim_vec sim_unit(sim_vec a)
{
    double l = sim_norm(a);
    return l > 0 ? sim_scale(a, 1.0 / l) : a;
}
/* Angle between two unit vectors, accurate also for tiny angles. */
static inline double sim_angle(sim_vec a, sim_vec b)
{
    return atan2(sim_norm(sim_cross(a, b)), sim_dot(a, b));
}
/* Direction with polar angle acos(mu) from +z (or -z when down) and azimuth phi. */
static inline sim_vec sim_dir(double mu, double phi, int down)
{
    double s = sqrt(fmax(0.0, 1.0 - mu * mu));
    return sim_v(s * cos(phi), s * sin(phi), down ? -mu : mu);
}
/* Two unit vectors completing c to an orthonormal basis. */
static inline void sim_basis(sim_vec c, sim_vec *u, sim_vec *w)
{
    sim_vec t = fabs(c.z) < 0.9 ? sim_v(0, 0, 1) : sim_v(1, 0, 0);
    *u = sim_unit(sim_cross(t, c));
    *w = sim_cross(c, *u);
}

/* The facet normal that refracts a (in a medium of index ea) into b (ea's
 * other side, index eb), both pointing away from the surface (Walter et
 * al.'s generalised half vector -(ea a + eb b), oriented to +z): 1 with *h,
 * or 0 when a and b are parallel with equal indices (no facet does it). */
static inline int sim_refraction_half(sim_vec a, double ea, sim_vec b, double eb, sim_vec *h)
{
    sim_vec v = sim_add(sim_scale(a, ea), sim_scale(b, eb));
    double l = sim_norm(v);
    if (l < 1e-12)
        return 0;
    v = sim_scale(v, -1.0 / l);
    *h = v.z < 0 ? sim_neg(v) : v;
    return 1;
}

/* omega_i, pointing toward the source: (sin ti, 0, cos ti). */
static inline sim_vec sim_incident_dir(double ti)
{
    return sim_v(sin(ti), 0.0, cos(ti));
}
/* omega_o for the signed scattering angle ts, rotated by phi about the plate
 * normal (phi = 0 is the plane of incidence): reflection above the plate,
 * transmission below, the same sign rule on both sides. */
static inline sim_vec sim_scatter_dir(double ts, double phi, int transmission)
{
    return sim_v(-sin(ts) * cos(phi), -sin(ts) * sin(phi), transmission ? -cos(ts) : cos(ts));
}

#endif
