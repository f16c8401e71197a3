/* fresnel.c - unpolarised Fresnel terms (DESIGN.md section 3: light is unpolarised). */
#include "fresnel.h"

#include <math.h>

double sim_refract_cos(double cos_i, double eta_i, double eta_t)
{
    double r = eta_i / eta_t;
    double s2 = r * r * (1.0 - cos_i * cos_i);
    if (s2 >= 1.0)
        return -1.0;
    return sqrt(1.0 - s2);
}

double sim_fresnel(double cos_i, double eta_i, double eta_t)
{
    if (cos_i > 1.0)
        cos_i = 1.0;
    if (cos_i < 0.0)
        cos_i = 0.0;
    double cos_t = sim_refract_cos(cos_i, eta_i, eta_t);
    if (cos_t < 0.0)
        return 1.0;
    double rs = (eta_i * cos_i - eta_t * cos_t) / (eta_i * cos_i + eta_t * cos_t);
    double rp = (eta_t * cos_i - eta_i * cos_t) / (eta_t * cos_i + eta_i * cos_t);
    return 0.5 * (rs * rs + rp * rp);
}
