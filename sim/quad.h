/* quad.h - quadrature nodes: Gauss-Legendre (from GSL) and the rules for a
 * small spherical cap (detector aperture, beam cone). */
#ifndef SIM_QUAD_H
#define SIM_QUAD_H

#include "geom.h"

#define SIM_GL_MAX 64
#define SIM_CAP_MAX 1024

/* n Gauss-Legendre nodes and weights on [a, b] (1 <= n <= SIM_GL_MAX). */
void sim_gl(int n, double a, double b, double *x, double *w);

/* A rule on a spherical cap of angular radius rho around c: directions and
 * weights summing to 1 (the mean over the cap, area-weighted).
 * code 1: the centre only; 7: a degree-5 rule; 10*k: k rings of
 * Gauss-Legendre in area with 4k+4 directions each. Returns the count. */
int sim_cap_rule(int code, sim_vec c, double rho, sim_vec *dir, double *wt);

/* The rule code for a cap of radius rho over a lobe of width w (rad): the
 * smallest rule that keeps the relative averaging error near 1e-5. */
int sim_cap_code(double rho, double w);

/* Fraction of a uniform cone of half-angle delta, centred at angular
 * distance dist from a detector of angular radius rho, that falls inside
 * the detector (planar small-angle geometry). delta = 0: 1 if inside. */
double sim_cap_overlap(double dist, double rho, double delta);

#endif
