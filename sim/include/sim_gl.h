/* sim_gl.h - Gauss-Legendre nodes on an interval: the one quadrature of
 * sim/ that the layers above use (fit/'s exports integrate the face's BSDF
 * with it). */
#ifndef SIM_GL_H
#define SIM_GL_H

#define SIM_GL_MAX 64

/* n Gauss-Legendre nodes (ascending) and weights on [a, b] (1 <= n <=
 * SIM_GL_MAX; n <= 0 writes nothing). No allocation. Never fails. */
void sim_gl(int n, double a, double b, double *x, double *w);

#endif
