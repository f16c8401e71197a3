/* rough.h - the rough dielectric boundary after Walter et al. 2007.
 *
 * Local frame: +z points into air (index 1), glass (index n) lies below.
 * Both directions point away from the surface (wi toward where the light
 * came from, wo toward where it goes), so one function serves air->air,
 * air->glass, glass->glass and glass->air. Radiance convention: the
 * transmission term carries eta_o^2, so integral f |cos o| d omega is the
 * fraction of the energy sent that way. */
#ifndef SIM_ROUGH_H
#define SIM_ROUGH_H

#include "geom.h"
#include "ndf.h"

typedef struct {
    const sim_ndf *ndf;
    double n; /* index of the glass */
} sim_rough;

/* BSDF (1/sr) from wi to wo, both unit vectors; 0 where the model has no
 * light (back-facing facets, total internal reflection for transmission).
 * Never fails. */
double sim_rough_bsdf(const sim_rough *r, sim_vec wi, sim_vec wo);

/* Sample an outgoing direction for wi from three uniform numbers: facet
 * normal from D(m)(m.n), reflection or refraction by Fresnel. Returns 1 with
 * *wo and *weight = f |cos o| / pdf, or 0 when the sampled path carries no
 * light (masked or invalid: the single-scattering loss). Never fails (0 is
 * an outcome, not an error; *wo and *weight are then untouched) once the
 * ndf's sampling table is prepared (sim_ndf_prepare_sampling). */
int sim_rough_sample(const sim_rough *r, sim_vec wi, const double u[3], sim_vec *wo, double *weight);

#endif
