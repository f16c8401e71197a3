/* ms.h - the multiply scattered part of the rough boundary's BSDF as an
 * evaluable model: energy compensation of the single-scattering BSDF
 * (sim_rough), smooth in the density's parameters, for the fast engine.
 *
 * What single scattering loses at incidence mu from either side,
 * 1 - E(mu) (E the single-scattering albedo, R + T), is given back as a
 * lobe that does not depend on azimuth and factors in the two polar
 * angles, one per pair of sides:
 *     air -> air      Ra(mu_i) Ra(mu_o) / Ka        glass -> glass  Rg(mu_i) Rg(mu_o) / Kg
 *     air -> glass    n^2 Ta(mu_i) Tg(mu_o) / J     glass -> air    Tg(mu_i) Ta(mu_o) / J
 * where R and T split 1 - E into the light that stays on the side it came
 * from and the light that crosses, K = 2 pi int R mu dmu and J = 2 pi int
 * Ta mu dmu = n^2 2 pi int Tg mu dmu. Each side's lobe then returns
 * exactly 1 - E (energy), and the pairs obey the n^2 rule (reciprocity).
 * The split is the second scattering's: light masked after its first
 * facet (1 - G2 / G1 of it) meets a second facet, seen as the visible
 * normals of its direction, and stays in the medium it is in by Fresnel;
 * where it then is is where the model puts all of it (the second order is
 * 55 to 99 % of the multiply scattered light in the random walk for GGX
 * and Beckmann 0.3 to 0.6). The side that crosses is rescaled to meet the
 * n^2 rule exactly (the two sides' estimates agree to a few per cent).
 * Frame and radiance convention as rough.h. */
#ifndef SIM_MS_H
#define SIM_MS_H

#include "ndf.h"

#define SIM_MS_N 46 /* table nodes in the polar angle, 0 to 90 deg */

typedef struct {
    double n;
    double E[2][SIM_MS_N]; /* single-scattering albedo from the air [0] and the glass [1] */
    double R[2][SIM_MS_N]; /* the multiply scattered light that stays on that side */
    double T[2][SIM_MS_N]; /* ... and that crosses (rescaled to the n^2 rule) */
    double K[2], J;        /* the normalisations above */
} sim_ms;

/* Tabulate m for the density d (its shadowing, as the single-scattering
 * part is) and glass of index n. 0, or -1 with a message: shadowing off
 * (without masking nothing is lost), or n not in (1, 5]. Allocates
 * nothing; m does not keep d. */
int sim_ms_init(sim_ms *m, const sim_ndf *d, double n, char *err, size_t errlen);

/* The multiply scattered BSDF (1/sr) from a direction of polar cosine
 * mu_i on side from_glass (0 air, 1 glass) to one of mu_o on side
 * to_glass: the model above. Never fails (0 at mu 0). */
double sim_ms_bsdf(const sim_ms *m, int from_glass, double mu_i, int to_glass, double mu_o);

/* The single-scattering albedo at mu from side from_glass, and the
 * multiply scattered light that stays on that side (crossing 0: R above)
 * or crosses (1: T): the tables interpolated. Never fail. */
double sim_ms_albedo(const sim_ms *m, int from_glass, double mu);
double sim_ms_share(const sim_ms *m, int from_glass, int crossing, double mu);

#endif
