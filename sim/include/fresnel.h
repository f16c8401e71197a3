/* fresnel.h - unpolarised Fresnel reflectance of a smooth dielectric boundary. */
#ifndef SIM_FRESNEL_H
#define SIM_FRESNEL_H

/* Reflectance for light arriving with cos_i (>= 0) from a medium of index
 * eta_i into one of index eta_t: the mean of s and p, 1 under total internal
 * reflection. Never NaN for cos_i in [0, 1]. */
double sim_fresnel(double cos_i, double eta_i, double eta_t);

/* Cosine of the refracted angle, or -1 when the ray is totally reflected. */
double sim_refract_cos(double cos_i, double eta_i, double eta_t);

#endif
