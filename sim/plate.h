/* plate.h - what both engines share about the plate: the frame of the
 * rough face, Snell at the polished face, absorption per traverse, and the
 * engine entry points (internal to sim/). */
#ifndef SIM_PLATE_H
#define SIM_PLATE_H

#include "geom.h"
#include "rough.h"
#include "sim.h"

/* Sides seen from the rough face: A is the rough face's air side, P the
 * polished face's. Rough back: T = A, R = P; rough front: R = A, T = P. */
typedef enum { PLATE_SIDE_A = 0, PLATE_SIDE_P = 1 } plate_side;

static inline plate_side plate_side_of(const sim_scene *s, sim_side side)
{
    int a = (s->rough == SIM_ROUGH_BACK) == (side == SIM_SIDE_T);
    return a ? PLATE_SIDE_A : PLATE_SIDE_P;
}

/* Sample frame -> rough-face frame (+z into the rough face's air). The
 * mirror is harmless: the face is isotropic. */
static inline sim_vec plate_to_local(const sim_scene *s, sim_vec g)
{
    return s->rough == SIM_ROUGH_BACK ? sim_v(g.x, g.y, -g.z) : g;
}

/* Transmittance of one traverse of the plate at glass cosine mu. */
static inline double plate_atten(const sim_scene *s, double mu)
{
    if (s->absorption <= 0.0)
        return 1.0;
    return mu > 0.0 ? exp(-s->absorption * s->thickness / mu) : 0.0;
}

/* Glass radiance -> air radiance through the polished face for light that
 * crosses the plate at glass cosine mu and leaves (Fresnel, absorption of
 * the traverse, and the n^2 of radiance across an index step). */
double plate_polished_out(const sim_scene *s, double mu);

/* What the polished face returns of light going toward it at |cos| mu:
 * Fresnel reflection and the bulk attenuation both ways. */
double plate_round_trip(const sim_scene *s, double mu);

/* The direction facet h makes of v (refracted into the glass when v is in
 * the air, mirrored when v is in the glass) and d omega_gen / d omega_h; 0
 * where h does not face v or gen does not go into the glass. Used both
 * ways: from the light's arrival and back from an output direction. */
int plate_facet_map(double n, sim_vec v, sim_vec h, sim_vec *gen, double *jac);

/* The beam (direction of travel, sample frame) at its first arrival on the
 * rough face: Walter's wi (local frame) and the irradiance arriving there
 * per unit incident. */
void plate_first_arrival(const sim_scene *s, sim_vec beam, sim_vec *wi, double *e0);

/* The polished face's delta (a rough back's first-surface reflection) as
 * the detector disk centred on w sees it through the beam cone, in 1/sr. */
double plate_delta(const sim_scene *s, double ti, sim_vec w, plate_side side);

/* Air direction d (local frame, leaving through the polished face, d.z < 0)
 * -> the glass direction that refracts into it (d.z < 0 too). */
static inline sim_vec plate_glass_from_air(sim_vec d, double n)
{
    double gx = d.x / n, gy = d.y / n;
    return sim_v(gx, gy, -sqrt(fmax(0.0, 1.0 - gx * gx - gy * gy)));
}

/* Beam direction b (propagating, local frame, b.z > 0: entering through the
 * polished face from below) -> its refracted direction in the glass. */
static inline sim_vec plate_glass_from_beam(sim_vec b, double n)
{
    double gx = b.x / n, gy = b.y / n;
    return sim_v(gx, gy, sqrt(fmax(0.0, 1.0 - gx * gx - gy * gy)));
}

/* Solid angle of a detector of angular radius rho. */
static inline double plate_det_solid_angle(double rho)
{
    return 2.0 * M_PI * (1.0 - cos(rho));
}

/* The detector's and the beam's rule codes (sim_cap_code) for a density
 * whose narrowest feature is a facet tilt of scale tilt: a tilt turns an
 * exit by up to min(2, n - 1) times itself (reflection, refraction). The
 * rings follow the sharpness of a family's peak; a hybrid table's may hold
 * kinks and gets the most. */
void plate_cap_rules(const sim_scene *s, double tilt, int *det, int *beam);

/* The path-series engine's own resolution (engine_fast.c): its defaults,
 * user's non-zero fields on top. */
sim_fast_opts sim_fast_defaults_v1(const sim_scene *s);
sim_fast_opts sim_fast_resolve_v1(const sim_scene *s, const sim_fast_opts *user);
/* defaults with user's non-zero fields on top (sim.c) */
sim_fast_opts sim_fast_overlay(sim_fast_opts defaults, const sim_fast_opts *user);

int sim_fast_run(const sim_scene *s, const sim_fast_opts *o, const sim_ndf *ndf, const sim_point *pts,
                 size_t n, sim_result *res, char *err, size_t errlen);
int sim_mc_run(const sim_scene *s, const sim_opts *o, sim_ndf *ndf, const sim_point *pts, size_t n,
               sim_result *res, char *err, size_t errlen);

#endif
