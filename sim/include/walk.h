/* walk.h - light on the rough dielectric boundary as a random walk on its
 * Smith microsurface (Heitz, Hanika, d'Eon and Dachsbacher 2016,
 * "Multiple-scattering microfacet BSDFs with the Smith model"): every order
 * of scattering between facets, reflection and refraction, from either side.
 *
 * The microsurface has uncorrelated uniform heights (the Smith model's
 * answers do not depend on the height distribution) and the density of
 * sim_ndf; a path meets facets one after another, each seen as the
 * visible-normal density of its direction, chooses reflection or
 * refraction by Fresnel, and leaves when the next height along its
 * direction is above everything (or below, inside the glass). The walk
 * keeps all the energy (no path is lost but those cut at max_order), and
 * its first order alone is the classic microfacet BSDF with the
 * height-correlated masking-shadowing function (sim_rough's correlated
 * form). Frame and directions as rough.h: +z into the air (index 1), the
 * glass of index n below; directions point away from the surface. */
#ifndef SIM_WALK_H
#define SIM_WALK_H

#include <gsl/gsl_rng.h>

#include "geom.h"
#include "ndf.h"

#define SIM_WALK_CDF 4096 /* intervals of the tilt table that visible normals are drawn from (half over
                           * eight typical tilts, half over the rest) */

typedef struct {
    const sim_ndf *ndf; /* with shadowing on: the walk needs Smith's Lambda */
    double n;
    double th[SIM_WALK_CDF + 1], cdf[SIM_WALK_CDF + 1]; /* tilt and the CDF of D(th) sin th over it */
} sim_walk;

/* Prepare w for ndf (kept by pointer: it must outlive w) and glass of
 * index n. 0, or -1 with a message: shadowing off (the microsurface then
 * has no heights to walk on), n not in (1, 5], or a density with no mass
 * to draw from. Allocates nothing. */
int sim_walk_init(sim_walk *w, const sim_ndf *ndf, double n, char *err, size_t errlen);

/* One path of light arriving from wi (unit, wi.z != 0): its order (the
 * facets it met, at least 1) with *wo the direction it leaves in (wo.z > 0
 * the air side), or 0 when it met more than max_order facets (cut: its
 * energy is counted as lost by the caller). Draws from rng. Never fails. */
int sim_walk_sample(const sim_walk *w, sim_vec wi, gsl_rng *rng, int max_order, sim_vec *wo);

/* One estimate of f(wi, wo) |cos o| (the BSDF's share toward wo, 1/sr;
 * its mean over many calls is the value), by a walk from wi with a
 * next-event estimate toward wo at each facet (Heitz et al.'s eval): the
 * order-th scattering alone, or every order up to max_order (order 0).
 * Draws from rng. Never fails. */
double sim_walk_eval(const sim_walk *w, sim_vec wi, sim_vec wo, gsl_rng *rng, int order, int max_order);

#endif
