/* plate.c - the plate helpers that are not worth inlining. */
#include "plate.h"

#include "fresnel.h"

double plate_polished_out(const sim_scene *s, double mu)
{
    return (1.0 - sim_fresnel(mu, s->n, 1.0)) * plate_atten(s, mu) / (s->n * s->n);
}
