/* ms_int.h - what the multiple-scattering tables (ms.c) and their facet
 * integrals (ms_facets.c) share: the nodes, the quadrature's fixed part,
 * and an integral's job. Internal to sim/.
 *
 * Every integral is over facet normals m = (sin t cos psi, sin t sin psi,
 * cos t) met by light along -v, v = (vx, 0, vz), on the density's own tilt
 * nodes, split where a kink curve touches a ring, and Gauss-Legendre in psi
 * over [0, pi] between each ring's kinks (the directions meeting the facets
 * lie in the xz plane: the integrand is even in psi). A side's frame has
 * its medium above (+z); the glass's is the air's turned over about x (y
 * and z change sign), with the same density of facets, and azimuths
 * measured from +x keep their cosine. */
#ifndef SIM_MS_INT_H
#define SIM_MS_INT_H

#include <math.h>

#include "ms.h"

#define MS_PER_PANEL 3 /* tilt nodes per panel of the density (its own, and split at the kinks): 2 left the plate's
                     * energy 0.4 % off, 4 the same as 3 */
#define MS_PER_PIECE 6 /* azimuth nodes per piece of a ring between kinks */
#define MS_MAX_TILT 512
#define MS_MAX_KINK 16
#define MS_NO (2 * SIM_MS_N)  /* exits: side by polar node */
#define MS_NS (2 * SIM_MS_NP) /* the chain's rays: side by travel angle (from that side's +z) */
#define MS_DTH (M_PI / 2.0 / SIM_MS_N)
#define MS_DAL (M_PI / (SIM_MS_NP - 1))

#define MS_SCAN 360 /* tilts a kink curve's tangency is looked for between */
#define MS_NPHI 24  /* azimuths of the chain's exits over [0, pi]: 1.5 per mode (32 and 48 the same) */

typedef struct {
    const sim_ndf *d;
    double eta[2];                       /* the index of each side's medium: air, glass */
    double gx[MS_PER_PIECE], gw[MS_PER_PIECE]; /* Gauss-Legendre on [0, 1] */
    double scan_t[MS_SCAN + 1], scan_s[MS_SCAN + 1], scan_c[MS_SCAN + 1]; /* over [0, tilt_max], sin, cos */
    double ex_c[MS_NPHI], ex_s[MS_NPHI];       /* the exits' azimuths: cos, sin */
    double ex_m[SIM_MS_MODES][MS_NPHI];     /* cos(m phi) there */
    double ex_st[SIM_MS_N], ex_ct[SIM_MS_N], ex_g[SIM_MS_N]; /* the exit nodes: sin, cos, G1 */
} ms_quad;

static inline double ms_angle_of(double z) { return acos(z > 1.0 ? 1.0 : z < -1.0 ? -1.0 : z); }

/* Linear hats on nodes x0 + k step (k < n), flat past the ends: x's lower
 * node, *t the upper one's weight. */
static inline int ms_hat(double x, double x0, double step, int n, double *t)
{
    double u = (x - x0) / step;
    if (!(u > 0.0)) {
        *t = 0.0;
        return 0;
    }
    if (u >= n - 1) {
        *t = 1.0;
        return n - 2;
    }
    int i = (int)u;
    *t = u - i;
    return i;
}

static inline double ms_node_th(int k) { return (k + 0.5) * MS_DTH; }

/* What an integral is of: light along -v, v = (vx, 0, vz), meeting facets
 * (c = v.m) on side s. albedo: v is the incidence, and the integrand has
 * kinks where the reflected and the refracted light reach the horizon;
 * otherwise (a ray of the chain, whose light leaves by ms_escape, smooth
 * at the horizon) only where facets turn away or totally reflect. */
typedef struct {
    const ms_quad *q;
    int s, albedo;
    double vx, vz, e, ct_tir; /* e = eta_s / eta_other; ct_tir: below this c a facet totally reflects (or 0) */
    double g1i;               /* albedo: G1 of the incidence */
    double lv, lg_lv;         /* a ray of the chain going down into its side's surface: Lambda of its reverse
                               * (see ms_escape, at least 1e-6), and ln Gamma(1 + lv); lv -1 otherwise */
    double acc[2];            /* albedo: the light that leaves after the first facet (E), the masked light;
                               * the chain: the facets' visible area, the light that leaves */
    double (*next)[SIM_MS_MODES]; /* per ray of the chain (MS_NS), per mode: the weights into it */
} ms_job;

/* The quadrature's fixed part for density d and glass of index n. */
void ms_quad_init(ms_quad *q, const sim_ndf *d, double n);

/* A job for light along -v on side s: the first facet's (albedo: v the
 * incidence; set g1i after) or a ray of the chain's. Its next is the
 * caller's to set before ms_integrate. */
void ms_job_init(ms_job *j, const ms_quad *q, int s, int albedo, double vx, double vz);

/* Integrate over the facets facing v into j's acc and next. */
void ms_integrate(ms_job *j);

/* The chance that light leaving a chain ray's next facet toward o gets out
 * (g1 = G1(o)), to the ray's own side or through to the other. */
double ms_escape(const ms_job *j, double g1, int same_side);

/* The density per solid angle of the directions light along -v (side s's
 * frame) leaves a facet in, toward o, over the visible area A (see
 * ms_facets.c). */
double ms_leave_density(const ms_quad *q, int s, sim_vec v, sim_vec o, double A);

#endif
