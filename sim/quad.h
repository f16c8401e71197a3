/* quad.h - quadrature nodes: Gauss-Legendre tables and the rules for a
 * small spherical cap (detector aperture, beam cone). */
#ifndef SIM_QUAD_H
#define SIM_QUAD_H

#include "geom.h"
#include "sim_gl.h"

#define SIM_CAP_MAX 1024

/* Every Gauss-Legendre rule up to SIM_GL_MAX on [0, 1], made once: inner
 * loops read them instead of asking GSL each time. */
typedef struct {
    double x[SIM_GL_MAX + 1][SIM_GL_MAX], w[SIM_GL_MAX + 1][SIM_GL_MAX];
} sim_gl_table;
void sim_gl_table_build(sim_gl_table *t);

/* A rule on a spherical cap of angular radius rho: offsets from the centre
 * and weights summing to 1 (the mean over the cap, area-weighted). It
 * depends only on (code, rho), so it is built once and placed per point. */
typedef struct {
    int n;
    double cr[SIM_CAP_MAX], su[SIM_CAP_MAX], sv[SIM_CAP_MAX]; /* cos r, sin r cos psi, sin r sin psi */
    double w[SIM_CAP_MAX];
} sim_cap;

/* code 1: the centre only; 7: a degree-5 rule; 10*k: k rings of
 * Gauss-Legendre in area with 4k+4 directions each. rho = 0: the centre. */
void sim_cap_build(sim_cap *rule, int code, double rho);

/* The rule's directions around the unit vector c. */
void sim_cap_place(const sim_cap *rule, sim_vec c, sim_vec *dir);

/* The rule code for a cap of radius rho over a lobe of width w (rad): the
 * smallest rule that keeps the relative averaging error near 1e-5. Past
 * the degree-5 rule, per rings per unit of rho / w (and one more): 1 for a
 * lobe as smooth as a gaussian of sigma w, up to 2 for one whose peak is
 * sharper or that may hold a kink (a hybrid table's cone at tilt 0). */
int sim_cap_code(double rho, double w, double per);

/* Fraction of a uniform cone of half-angle delta, centred at angular
 * distance dist from a detector of angular radius rho, that falls inside
 * the detector (planar small-angle geometry). delta = 0: 1 if inside. */
double sim_cap_overlap(double dist, double rho, double delta);

#endif
