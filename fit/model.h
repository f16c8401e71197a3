/* model.h - what the optimiser moves: an unconstrained vector x, mapped
 * smoothly onto a density (base width, theta0, hybrid log multipliers) and
 * the data scales, so that no step can leave a physical range or make a
 * NaN. Internal to fit/. */
#ifndef FIT_MODEL_H
#define FIT_MODEL_H

#include "fit.h"

typedef struct {
    sim_ndf_family family;
    int theta0;      /* theta0 is free */
    double theta0_fixed;
    int n_nodes;     /* free hybrid nodes at span * j / n_nodes, j < n_nodes */
    double span;     /* the table's last node (multiplier 1), rad */
    int n_scales;    /* 0, 1 (global) or one per incidence */
    double incid[FIT_CURVE_MAX];
    int np;
} fit_model;

/* Lay out the parameters; n_incid distinct incidences for per-incidence
 * scales. f must be a family of the table (sim/family.h), whose ranges the
 * width and theta0 move in. */
void fit_model_init(fit_model *m, sim_ndf_family f, int theta0, int n_nodes, double span, fit_scale scale,
                    const double *incid, int n_incid);

/* x -> the density (spec) and the scale of each incidence (scales[k] for
 * m->incid[k], 1 without scales). */
void fit_model_apply(const fit_model *m, const double *x, sim_ndf_spec *spec, double *scales);

/* Physical value of parameter j at x and its derivative d value / d x_j. */
double fit_model_value(const fit_model *m, const double *x, int j, double *deriv);

/* Unconstrained start for a width (rad or alpha), theta0 (rad) and scale 1. */
void fit_model_start(const fit_model *m, double width, double theta0, double *x);

/* Name of parameter j (as fit_param.name) and whether it is an angle shown
 * in degrees. 1 when x_j has run to the edge of its range. */
void fit_model_name(const fit_model *m, int j, char *buf, size_t len, int *is_angle);
int fit_model_at_bound(const fit_model *m, const double *x, int j);

/* The x of a hybrid node whose log multiplier is L (clamped inside the
 * range). */
double fit_model_node_x(double L);

/* Index of the scale for incidence ti (or -1 without scales). */
int fit_model_scale_index(const fit_model *m, double ti);

#endif
