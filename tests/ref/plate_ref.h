/* plate_ref.h - an independent, deterministic, high-accuracy reference for
 * the diffuse BSDF of the plate, written to judge the fast engine (bench and
 * tests) by a method it does not share.
 *
 * The physical problem is sim_run's for a point detector and a collimated
 * beam: a plane-parallel plate (index n, thickness t, bulk absorption a) with
 * one polished face (Fresnel, unpolarised) and one rough face (sim/rough.h:
 * Walter et al. 2007 with separable Smith masking), all path orders between
 * the faces, TIR-trapped light included. The answer is the DIFFUSE BSDF
 * (1/sr, not cosine-weighted): everything that went through at least one
 * scattering at the rough face. The polished face's delta (first-surface
 * reflection F(ti) of a rough-back plate at ts = ti on R) is not in it.
 *
 * Method (see plate_ref.c for the details): the radiance g leaving the rough
 * face into the glass is the closed-form seed S (the beam's first scattering)
 * plus a smooth remainder h, which solves h = K P (S + h) exactly as a linear
 * system (all path orders at once): P is the polished face's round trip
 * (diagonal), K the rough face's glass-to-glass reflection. h is collocated
 * on a 2D grid of glass directions (Gauss-Legendre panels in the polar angle,
 * split at the critical angle; trigonometric interpolation in azimuth with
 * the mirror symmetry y -> -y), every kernel integral is an adaptive 2D
 * cubature over directions (so narrow lobes and the facet-level TIR kink are
 * resolved where they are), and each output is evaluated at its own
 * direction from the integral form (first order in closed form). */
#ifndef REF_PLATE_REF_H
#define REF_PLATE_REF_H

#include <stddef.h>

#include "sim.h"

#define REF_LEVEL_MAX 8

/* What one run used and did (optional output). */
typedef struct {
    int n_theta;      /* polar nodes of the glass grid */
    int n_modes;      /* M: 2M azimuth nodes on the circle, M + 1 by symmetry */
    size_t unknowns;  /* n_theta * (M + 1) */
    long evals;       /* integrand evaluations (cubature nodes), of which: */
    long evals_rows;  /* the kernel moments (once per run) */
    long evals_source;/* the source K P S at the nodes (once per incidence) */
    long integrals;   /* adaptive integrals done */
    long capped;      /* integrals that stopped at the cell limit (should be 0) */
} ref_stats;

typedef struct {
    int level;        /* resolution 1 .. REF_LEVEL_MAX, each finer; 0 means 2 */
    ref_stats *stats; /* optional: filled on success */
    /* For convergence studies, 0 = the level's choice: */
    double grid;      /* multiplies the polar and azimuth resolution */
    double eps;       /* relative tolerance of each integral */
    int p;            /* polar nodes per panel (2 .. 16) */
} ref_opts;

/* Energy of one incidence, fractions of the incident power, from the
 * solver's own field (a check of the discretisation: balance -> 0). */
typedef struct {
    double r, t;      /* diffuse R and T (what ref_plate_run's BSDF integrates to) */
    double delta;     /* the polished face's first-surface reflection (rough back) */
    double absorbed;  /* in the bulk */
    double lost;      /* the rough face's single-scattering loss, summed over all bounces */
    double balance;   /* 1 - (r + t + delta + absorbed + lost) */
} ref_energy;

/* The diffuse BSDF (1/sr) of the plate at the n points, into bsdf[n].
 * Needs a point detector and no divergence (s->detector = s->divergence = 0),
 * and shadowing on (without masking the face's BSDF, and the glass field,
 * grow like 1/cos toward grazing).
 * Points may have any phi (out of the plane of incidence too).
 * Returns 0, or -1 with a message: a bad scene or point, a density too
 * narrow for the grid limit at this level, out of memory. Never NaN or
 * negative. */
int ref_plate_run(const sim_scene *s, const sim_point *pts, size_t n, const ref_opts *o, double *bsdf,
                  char *err, size_t errlen);

/* The energy bookkeeping of one incidence theta_i (rad). 0 or -1 as above. */
int ref_plate_energy(const sim_scene *s, double theta_i, const ref_opts *o, ref_energy *e, char *err,
                     size_t errlen);

#endif
