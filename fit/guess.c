/* guess.c - the fit's starting width, read off the measured lobes.
 *
 * A facet tilted by tau turns reflected light by 2 tau (and by 2 n tau for
 * light reflected inside the glass and refracted out through the polished
 * face), and refracted light by about (n - 1) tau, so a lobe's half width
 * at half maximum, less the instrument's own width, gives the density's;
 * the family table's guess rule (sim/family.h) turns that half width into
 * the family's width. Each curve near normal incidence (where these factors hold) votes; the
 * median wins, so one odd curve cannot spoil the start. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "family.h"
#include "fit.h"

#define DEG (M_PI / 180.0)

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Points of one curve, sorted by ts: index list into obs. */
static size_t curve_points(const fit_obs *obs, size_t n, sim_side side, double ti, size_t *idx)
{
    size_t k = 0;
    for (size_t i = 0; i < n; i++)
        if (obs[i].p.side == side && fabs(obs[i].p.theta_i - ti) < 1e-9 && fabs(obs[i].p.phi) < 1e-9)
            idx[k++] = i;
    for (size_t a = 1; a < k; a++) /* insertion sort: curves are short */
        for (size_t b = a; b > 0 && obs[idx[b]].p.theta_s < obs[idx[b - 1]].p.theta_s; b--) {
            size_t t = idx[b];
            idx[b] = idx[b - 1];
            idx[b - 1] = t;
        }
    return k;
}

/* Half width at half maximum of one curve (rad), or -1. Points within the
 * instrument's reach of a rough-back plate's delta are left out. */
static double curve_hwhm(const sim_scene *s, const fit_obs *obs, const size_t *idx, size_t k)
{
    double reach = s->detector + s->divergence + 1e-9;
    int delta = s->rough == SIM_ROUGH_BACK && obs[idx[0]].p.side == SIM_SIDE_R;
    size_t ip = k;
    for (size_t a = 0; a < k; a++) {
        const sim_point *p = &obs[idx[a]].p;
        if (delta && fabs(p->theta_s - p->theta_i) <= reach)
            continue;
        if (ip == k || obs[idx[a]].value > obs[idx[ip]].value)
            ip = a;
    }
    if (ip == k || !(obs[idx[ip]].value > 0))
        return -1.0;
    double half = 0.5 * obs[idx[ip]].value, edge[2];
    for (int dir = 0; dir < 2; dir++) {
        edge[dir] = NAN;
        for (size_t a = ip;;) {
            size_t b = dir ? a + 1 : a - 1;
            if ((dir && a + 1 >= k) || (!dir && a == 0))
                break;
            double va = obs[idx[a]].value, vb = obs[idx[b]].value;
            if (vb <= half) {
                double ta = obs[idx[a]].p.theta_s, tb = obs[idx[b]].p.theta_s;
                edge[dir] = ta + (tb - ta) * (va - half) / (va - vb);
                break;
            }
            a = b;
        }
    }
    double w;
    if (isfinite(edge[0]) && isfinite(edge[1]))
        w = 0.5 * (edge[1] - edge[0]);
    else if (isfinite(edge[0]) || isfinite(edge[1]))
        w = fabs((isfinite(edge[0]) ? edge[0] : edge[1]) - obs[idx[ip]].p.theta_s);
    else
        return -1.0;
    /* the instrument widens a lobe; keep at least a quarter of it */
    double inst2 = 0.7 * (s->detector * s->detector + s->divergence * s->divergence);
    return sqrt(fmax(w * w - inst2, 0.0625 * w * w));
}

/* Half width of the density in tilt from a lobe's, for this curve's side. */
static double tilt_hwhm(const sim_scene *s, sim_side side, double hw)
{
    if (side == SIM_SIDE_T)
        return hw / (s->n - 1.0);
    return s->rough == SIM_ROUGH_FRONT ? hw / 2.0 : hw / (2.0 * s->n);
}

int fit_guess_width(const sim_scene *s, const fit_obs *obs, size_t n, sim_ndf_family family, double *width,
                    char *err, size_t errlen)
{
    const sim_family *fam = sim_family_of(family);
    if (!fam) {
        snprintf(err, errlen, "no width guess for family %d: not a family of the table", (int)family);
        return -1;
    }
    size_t *idx = malloc(sizeof(size_t) * (n ? n : 1));
    double *votes = malloc(sizeof(double) * (n ? n : 1));
    if (!idx || !votes) {
        free(idx);
        free(votes);
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    double tmin[2] = {INFINITY, INFINITY};
    for (size_t i = 0; i < n; i++)
        tmin[obs[i].p.side] = fmin(tmin[obs[i].p.side], obs[i].p.theta_i);
    size_t nv = 0;
    for (size_t i = 0; i < n; i++) {
        sim_side side = obs[i].p.side;
        double ti = obs[i].p.theta_i;
        int first = 1;
        for (size_t j = 0; j < i && first; j++)
            if (obs[j].p.side == side && fabs(obs[j].p.theta_i - ti) < 1e-9)
                first = 0;
        /* near normal incidence, or the side's smallest incidence */
        if (!first || (ti > 30.0 * DEG + 1e-9 && ti > tmin[side] + 1e-9))
            continue;
        size_t k = curve_points(obs, n, side, ti, idx);
        double hw = k >= 3 ? curve_hwhm(s, obs, idx, k) : -1.0;
        if (hw > 0) /* the family's rule (the table's), on a half width short of grazing */
            votes[nv++] = fam->guess(fmin(tilt_hwhm(s, side, hw), 1.4));
    }
    int rc = -1;
    if (nv > 0) {
        qsort(votes, nv, sizeof(double), cmp_double);
        *width = nv % 2 ? votes[nv / 2] : 0.5 * (votes[nv / 2 - 1] + votes[nv / 2]);
        rc = 0;
    } else
        snprintf(err, errlen, "no curve shows a lobe to start the fit from");
    free(idx);
    free(votes);
    return rc;
}
