/* ms.h - the multiply scattered part of the rough boundary's BSDF as an
 * evaluable model for the fast engine: smooth in the density's parameters,
 * exact in energy.
 *
 * Single scattering (sim_rough) keeps E(mu) of the light arriving at
 * incidence mu from either side (its albedo, by quadrature over facets);
 * the rest, 1 - E, is the light a facet masks after its first scattering.
 * Where that light goes follows a chain of facets: each ray meets the next
 * facet as the visible normals of its direction, reflects or refracts by
 * Fresnel, and leaves by Smith's masking of its new direction at the
 * height it met the facet (the first facet's escape is the correlated
 * G2 / G1, as in single scattering; a later ray that went down met its
 * facet below its start, where less light gets out to its side and more
 * through: to first order, each ray's start taken as a mean one).
 * The chain is a linear system over rays (side, travel angle), solved once
 * per azimuthal mode, for the light's exit per side and polar angle: the
 * model's lobe is
 *     f_ms(wi -> wo) = sum over m < SIM_MS_MODES of F_m(mu_i, mu_o) cos(m (phi_o - phi_i))
 * per pair of sides (phi the directions' azimuths, both pointing away from
 * the surface as in rough.h), tabulated on polar nodes (cubic in the
 * incidence, linear in the exit), made reciprocal and energy-exact by a
 * symmetric balance of the tables (1 - E exactly) and nowhere negative
 * (the higher modes damped toward Fejer's means as far as it takes). The
 * modes above 0 are what makes
 * the multiply scattered light lean forward at oblique incidence, as the
 * random walk's does (sim/walk.h, the reference it is tested against).
 * Frame and radiance convention as rough.h. */
#ifndef SIM_MS_H
#define SIM_MS_H

#include "ndf.h"

/* Measured against the walk (bench_scatter's curves; 12 polar nodes left
 * E 0.005 off at 80 deg, 10-deg travel nodes cost nothing in accuracy
 * against 7.5, 15-deg ones up to 0.4 % of peak): */
#define SIM_MS_N 18     /* polar nodes per side, the midpoints of 5-deg steps */
#define SIM_MS_NP 19    /* the chain's travel-angle nodes over [0, 180] deg, by 10 */
#define SIM_MS_MODES 16 /* azimuthal modes of the lobe: Beckmann 0.3's leaning lobe needs them, even where the
                         * plan keeps fewer, for the lobe to be positive without damping its lean (its plate's
                         * R 60 against the walk: 12 modes 1.3 % of peak, 16 0.6 %) */

typedef struct sim_ms_s {
    double n;
    double E[2][SIM_MS_N];                       /* single-scattering albedo from the air [0], the glass [1] */
    double F[SIM_MS_MODES][2][2][SIM_MS_N][SIM_MS_N]; /* [mode][from][to][mu_i node][mu_o node], 1/sr */
    double wmu[SIM_MS_N];                        /* int hat_k(theta) mu dmu: a node's share of a lobe's energy */
} sim_ms;

/* Tabulate m for the density d (its shadowing, as the single-scattering
 * part has it) and glass of index n. 0, or -1 with a message: shadowing
 * off (without masking nothing is lost), n not in (1, 5], out of memory,
 * or a chain with no solution. Keeps nothing allocated (m needs no free);
 * m does not keep d. */
int sim_ms_init(sim_ms *m, const sim_ndf *d, double n, char *err, size_t errlen);
/* sim_ms_init on up to `threads` threads (at most SIM_MS_THREADS; the
 * tables are the same on any number): the facet integrals and the modes'
 * solves shared. Fails as sim_ms_init. */
#define SIM_MS_THREADS 8
int sim_ms_init_on(sim_ms *m, const sim_ndf *d, double n, int threads, char *err, size_t errlen);

/* Mode `mode` (0 to SIM_MS_MODES - 1; others are 0) of the lobe from
 * polar cosine mu_i on side from_glass (0 air, 1 glass) to mu_o on side
 * to_glass: F_m above. Never fails. */
double sim_ms_mode(const sim_ms *m, int mode, int from_glass, double mu_i, int to_glass, double mu_o);

/* A polar angle's place in the tables (the incidence's cubic weights, the
 * exit's linear ones), for callers that read the lobe at the same angles
 * many times (an engine's grid). */
typedef struct {
    int i[4], o;
    double w[4], t;
} sim_ms_node;
/* The place of polar angle th (rad, [0, pi/2]). Never fails. */
void sim_ms_node_at(double th, sim_ms_node *x);
/* sim_ms_mode at two places. Never fails. */
double sim_ms_mode_at(const sim_ms *m, int mode, int from_glass, const sim_ms_node *in, int to_glass,
                      const sim_ms_node *out);

/* The lobe f_ms(wi -> wo) (1/sr) of two unit directions (wi.z, wo.z != 0:
 * their signs say the sides). Never fails (0 for a zero z). */
double sim_ms_bsdf(const sim_ms *m, sim_vec wi, sim_vec wo);

/* The single-scattering albedo at mu from side from_glass (the table,
 * interpolated), and the multiply scattered light's energy from there to
 * side to_glass (the lobe integrated: the two sides' add up to 1 - E).
 * Never fail. */
double sim_ms_albedo(const sim_ms *m, int from_glass, double mu);
double sim_ms_energy(const sim_ms *m, int from_glass, int to_glass, double mu);

#endif
