/* model.c - the fit's parameterisation.
 *
 * Widths move on a log scale squeezed by a logistic into the family
 * table's fit range (sim/family.h: 0.02 to 60 deg for gauss and cauchy,
 * alpha 5e-4 to 3), theta0 by a logistic into the table's [0, 60 deg],
 * hybrid log multipliers by tanh into +-6, and scales as exp(x). Every map
 * is smooth and bounded, so a trust-region step of any size gives a valid
 * density. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "family.h"
#include "model.h"

#define DEG (M_PI / 180.0)
#define LOGMUL_MAX 6.0
#define BOUND_EDGE 1e-3 /* logistic within this of 0 or 1: at the bound */

static double logistic(double x) { return 1.0 / (1.0 + exp(-x)); }

/* The log of the width's fit range (fit_model_init has checked f). */
static void width_range(sim_ndf_family f, double *lo, double *hi)
{
    const sim_family *fam = sim_family_of(f);
    *lo = log(fam->fit_min);
    *hi = log(fam->fit_max);
}

static double theta0_max(const fit_model *m) { return sim_family_of(m->family)->theta0_fit_max; }

void fit_model_init(fit_model *m, sim_ndf_family f, int theta0, int n_nodes, double span, fit_scale scale,
                    const double *incid, int n_incid)
{
    memset(m, 0, sizeof *m);
    m->family = f;
    m->theta0 = theta0 && sim_family_of(f)->theta0_fit_max > 0;
    m->n_nodes = n_nodes;
    m->span = span;
    m->n_scales = scale == FIT_SCALE_NONE ? 0 : scale == FIT_SCALE_GLOBAL ? 1 : n_incid;
    for (int k = 0; k < n_incid && k < FIT_CURVE_MAX; k++)
        m->incid[k] = incid[k];
    m->np = 1 + m->theta0 + n_nodes + m->n_scales;
}

/* Layout: [width, theta0?, nodes..., scales...]. */
static int first_node(const fit_model *m) { return 1 + m->theta0; }
static int first_scale(const fit_model *m) { return 1 + m->theta0 + m->n_nodes; }

double fit_model_value(const fit_model *m, const double *x, int j, double *deriv)
{
    double d, v;
    if (j == 0) {
        double lo, hi, s = logistic(x[0]);
        width_range(m->family, &lo, &hi);
        v = exp(lo + (hi - lo) * s);
        d = v * (hi - lo) * s * (1.0 - s);
    } else if (m->theta0 && j == 1) {
        double s = logistic(x[1]), t0 = theta0_max(m);
        v = t0 * s;
        d = t0 * s * (1.0 - s);
    } else if (j < first_scale(m)) {
        double t = tanh(x[j]);
        v = LOGMUL_MAX * t;
        d = LOGMUL_MAX * (1.0 - t * t);
    } else {
        v = exp(x[j]);
        d = v;
    }
    if (deriv)
        *deriv = d;
    return v;
}

void fit_model_apply(const fit_model *m, const double *x, sim_ndf_spec *spec, double *scales)
{
    memset(spec, 0, sizeof *spec);
    spec->family = m->family;
    spec->width = fit_model_value(m, x, 0, NULL);
    spec->theta0 = m->theta0 ? fit_model_value(m, x, 1, NULL) : m->theta0_fixed;
    if (m->n_nodes > 0) {
        int j0 = first_node(m);
        for (int k = 0; k < m->n_nodes; k++) {
            spec->node_tilt[k] = m->span * k / m->n_nodes;
            spec->node_logmul[k] = fit_model_value(m, x, j0 + k, NULL);
        }
        spec->node_tilt[m->n_nodes] = m->span;
        spec->node_logmul[m->n_nodes] = 0.0;
        spec->n_nodes = m->n_nodes + 1;
    }
    if (scales) {
        int n = m->n_scales > 1 ? m->n_scales : 1;
        for (int k = 0; k < n; k++)
            scales[k] = m->n_scales ? fit_model_value(m, x, first_scale(m) + k, NULL) : 1.0;
    }
}

void fit_model_start(const fit_model *m, double width, double theta0, double *x)
{
    double lo, hi;
    width_range(m->family, &lo, &hi);
    double s = (log(width) - lo) / (hi - lo);
    s = fmin(1.0 - 1e-6, fmax(1e-6, s));
    x[0] = log(s / (1.0 - s));
    if (m->theta0) {
        /* never exactly 0: the logistic's edge would hold it there */
        double t = fmin(0.95, fmax(0.02, theta0 / theta0_max(m)));
        x[1] = log(t / (1.0 - t));
    }
    for (int j = first_node(m); j < m->np; j++)
        x[j] = 0.0;
}

void fit_model_name(const fit_model *m, int j, char *buf, size_t len, int *is_angle)
{
    *is_angle = 0;
    if (j == 0) {
        const sim_family *fam = sim_family_of(m->family);
        snprintf(buf, len, "%s", fam->width_name);
        *is_angle = fam->unit == SIM_WIDTH_ANGLE;
    } else if (m->theta0 && j == 1) {
        snprintf(buf, len, "theta0");
        *is_angle = 1;
    } else if (j < first_scale(m)) {
        int k = j - first_node(m);
        snprintf(buf, len, "node@%g", round(m->span * k / m->n_nodes / DEG * 1000.0) / 1000.0);
    } else if (m->n_scales == 1)
        snprintf(buf, len, "scale");
    else
        snprintf(buf, len, "scale@%g", round(m->incid[j - first_scale(m)] / DEG * 1000.0) / 1000.0);
}

int fit_model_at_bound(const fit_model *m, const double *x, int j)
{
    if (j == 0 || (m->theta0 && j == 1)) {
        double s = logistic(x[j]);
        return s < BOUND_EDGE || s > 1.0 - BOUND_EDGE;
    }
    if (j < first_scale(m))
        return fabs(tanh(x[j])) > 1.0 - BOUND_EDGE;
    return 0;
}

double fit_model_node_x(double L)
{
    return atanh(fmax(-0.99, fmin(0.99, L / LOGMUL_MAX)));
}

int fit_model_scale_index(const fit_model *m, double ti)
{
    if (m->n_scales == 0)
        return -1;
    if (m->n_scales == 1)
        return 0;
    for (int k = 0; k < m->n_scales; k++)
        if (fabs(m->incid[k] - ti) < 1e-9)
            return k;
    return 0;
}
