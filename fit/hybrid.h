/* hybrid.h - deciding whether a base density needs a correction table near
 * tilt 0. Internal to fit/. */
#ifndef FIT_HYBRID_H
#define FIT_HYBRID_H

#include <stddef.h>

/* Wald-Wolfowitz runs test on the signs of the residuals r at the points
 * flagged in core (the lobes' cores, in data order, where consecutive
 * flagged points of one curve are neighbours; curve starts in newcurve).
 * Returns the z score: strongly negative when residuals come in long runs
 * of one sign (structure the model misses), about N(0,1) for noise; 0 when
 * there are too few points to tell. */
double fit_runs_z(const double *r, const int *core, const int *newcurve, size_t n);

/* Schwarz's Bayesian information criterion for n residuals with sum of
 * squares chi2 and k parameters: n ln(chi2 / n) + k ln n. */
double fit_bic(double chi2, size_t n, int k);

#endif
