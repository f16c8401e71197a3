/* ndf.h - microfacet normal densities prepared for evaluation.
 *
 * A prepared ndf holds what one parameter set needs: the normalisation
 * (integral of D(m) (m.n) over the hemisphere is 1), the Smith masking
 * table when there is no closed form, and the inverse CDF for sampling. */
#ifndef SIM_NDF_H
#define SIM_NDF_H

#include <stddef.h>

#include "family.h"
#include "geom.h"
#include "sim.h"

#define SIM_LAMBDA_N 256 /* intervals of the masking table in theta_v */

typedef struct {
    sim_ndf_spec spec;
    const sim_family *fam; /* the spec's row of the family table */
    int shadowing;
    double norm;       /* multiplies the unnormalised shape */
    double tilt_scale; /* typical facet tilt, rad (sigma, gamma or atan(alpha)) */
    double tilt_max;   /* D is negligible (< 1e-15 of its peak) beyond this tilt */
    int lambda_table;  /* 1: g table below, 0: closed-form Smith Lambda */
    /* g(th_v) = (1 + Lambda) cos th_v, so that G1 = cos th_v / g: no
     * cancellation near normal incidence, finite at grazing. */
    double g[SIM_LAMBDA_N + 1];
    double g_start;    /* the table spans [g_start, pi/2]; below, Lambda = 0 */
    double node_slope[SIM_HYBRID_MAX]; /* hybrid: the log multiplier's slope at each node (Steffen) */
    double glx[16], glw[16]; /* Gauss-Legendre reference nodes for panels */
    double glx8[8], glw8[8];   /* and the masking table's shorter rule */
    size_t n_cdf;      /* sampling table, built on demand */
    double *cdf_theta, *cdf;
} sim_ndf;

/* Prepare d for spec. Allocates nothing (only sim_ndf_prepare_sampling
 * does). A prepared ndf is read-only and safe to share. Returns 0, or -1
 * with a message: a family not in the table, the width, theta0 or a hybrid
 * node out of range (naming it), 1 or more than SIM_HYBRID_MAX nodes, a
 * last node's log multiplier not 0, or a density whose integral is not a
 * positive number (cannot be normalised). */
int sim_ndf_init(sim_ndf *d, const sim_ndf_spec *spec, int shadowing, char *err, size_t errlen);
/* Frees the sampling table (safe after a failed init, and twice). Never
 * fails. */
void sim_ndf_free(sim_ndf *d);

/* Density per solid angle of facet normals with cos(tilt) = cos_m. These
 * three never fail: 0 outside the hemisphere and beyond tilt_max. */
double sim_ndf_D(const sim_ndf *d, double cos_m);
/* The same at tilt th (rad) given directly: no acos in inner loops. */
double sim_ndf_D_tilt(const sim_ndf *d, double th);
/* The same with cos th given (an engine's fixed nodes keep it: cos was 8 %
 * of an evaluation's time). */
double sim_ndf_D_tilt_cos(const sim_ndf *d, double th, double cos_th);

/* Smith's Lambda for a direction with |cos theta_v| = cos_v (0 when
 * shadowing is off). Never fails: INFINITY where G1 is 0 (grazing). */
double sim_ndf_lambda(const sim_ndf *d, double cos_v);

/* 1 / (1 + Lambda): the masking probability of a front-facing facet. These
 * two never fail: a value in [0, 1]. */
double sim_ndf_g1(const sim_ndf *d, double cos_v);
/* The same for a direction at polar angle th with cos th = cos_v (>= 0). */
double sim_ndf_g1_theta(const sim_ndf *d, double th, double cos_v);

/* Smith's masking-shadowing of two directions that both face a facet, from
 * their G1 (ga, gb in [0, 1]): the product when shadowing is separable (1
 * when off), else height-correlated (sim_shadowing in sim.h): with
 * Lambda = 1/G1 - 1, 1 / (1 + La + Lb) for two directions on one side of
 * the surface, the Beta function B(1 + La, 1 + Lb) across it. 0 when
 * either is 0. Never fails. */
double sim_ndf_g2(const sim_ndf *d, double ga, double gb, int same_side);

/* Build the sampling table (needed by sim_ndf_sample); a second call keeps
 * the first one's. 0, or -1 with a message when out of memory (d is as
 * before). */
int sim_ndf_prepare_sampling(sim_ndf *d, char *err, size_t errlen);

/* Facet normal m (m.z > 0) from two uniform numbers, distributed as
 * D(m)(m.n); *weight corrects the tabulated sampling to exactly that pdf
 * (it is 1 up to the table's discretisation). Never fails once
 * sim_ndf_prepare_sampling has succeeded (before, it must not be called). */
sim_vec sim_ndf_sample(const sim_ndf *d, double u1, double u2, double *weight);

/* Tilt nodes and weights for integrals over [0, pi/2] against D: panels
 * adapted to the lobe, per_panel Gauss-Legendre nodes each (more than
 * SIM_GL_MAX are taken as SIM_GL_MAX). Returns the count. Never fails:
 * nodes past max are left out, so a count of max may be a cut rule. */
int sim_ndf_tilt_nodes(const sim_ndf *d, int per_panel, double *th, double *w, int max);
/* The same with the panels split at nk more tilts (kinks of the integrand;
 * those outside (0, tilt_max) are ignored, as are any past 80 breaks). */
int sim_ndf_tilt_nodes_kinks(const sim_ndf *d, int per_panel, const double *kinks, int nk, double *th, double *w,
                             int max);

/* Integrate f(theta) over [0, pi/2] with panels adapted to the ndf's
 * lobe (and an extra breakpoint at kink if 0 < kink < pi/2). Never fails. */
double sim_ndf_integrate(const sim_ndf *d, double (*f)(double th, void *ctx), void *ctx, double kink);
/* The same with nk breakpoints at kinks (those outside (0, tilt_max) are
 * ignored, and any past 80 breakpoints in all: the density's own
 * are at most 32). Never fails. */
double sim_ndf_integrate_kinks(const sim_ndf *d, double (*f)(double th, void *ctx), void *ctx, const double *kinks,
                               int nk);

#endif
