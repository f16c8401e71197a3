/* plan_grid.c - polar-angle grids in panels for the plan engine: where a
 * field has a kink (the polished face's critical angle, a seed's facet
 * total reflection) a panel ends, and a smoothstep map clusters the nodes
 * at panel ends so square-root behaviour there interpolates smoothly. */
#include <math.h>
#include <stdlib.h>

#include "plan.h"

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double smoothstep(double u)
{
    return u * u * (3.0 - 2.0 * u);
}

/* The root s in [0, 1] of s^2 (3 - 2 s) = x. */
static double inv_smoothstep(double x)
{
    if (x <= 0.0)
        return 0.0;
    if (x >= 1.0)
        return 1.0;
    return 0.5 - sin(asin(1.0 - 2.0 * x) / 3.0);
}

/* One panel [a, b] of m nodes. 0, or -1 when the grid is full. */
static int add_panel(plan_grid *g, double a, double b, int m)
{
    double x[SIM_GL_MAX], w[SIM_GL_MAX];
    if (m > SIM_GL_MAX || g->n + m > PLAN_NMAX || g->np >= PLAN_PANELS)
        return -1;
    g->pa[g->np] = a;
    g->pb[g->np] = b;
    g->pstart[g->np] = g->n;
    sim_gl(m, 0.0, 1.0, x, w);
    for (int i = 0; i < m; i++, g->n++) {
        double th = a + (b - a) * smoothstep(x[i]);
        g->s[g->n] = x[i];
        g->th[g->n] = th;
        g->mu[g->n] = cos(th);
        g->w[g->n] = sin(th) * (b - a) * 6.0 * x[i] * (1.0 - x[i]) * w[i];
    }
    g->np++;
    return 0;
}

int plan_grid_build(plan_grid *g, double lo, double hi, const double *breaks, int nbreaks, int total)
{
    double br[PLAN_PANELS + 2];
    int nb = 0;
    br[nb++] = lo;
    br[nb++] = hi;
    for (int k = 0; k < nbreaks && nb < PLAN_PANELS; k++)
        if (breaks[k] > lo && breaks[k] < hi)
            br[nb++] = breaks[k];
    qsort(br, (size_t)nb, sizeof br[0], cmp_double);
    const double min_gap = 0.3 * M_PI / 180.0;
    g->n = g->np = 0;
    double a = br[0];
    for (int k = 1; k < nb; k++) {
        double b = br[k];
        if (b - a < min_gap && k < nb - 1)
            continue; /* merged into the next panel */
        int m = (int)ceil(total * (b - a) / (0.5 * M_PI));
        if (m < 4)
            m = 4;
        if (m > 24) { /* long panels in pieces: the interpolation stays local, GL stays small */
            int pieces = (m + 23) / 24;
            double step = (b - a) / pieces;
            for (int q = 0; q < pieces - 1; q++) {
                if (add_panel(g, a, a + step, (m + pieces - 1) / pieces))
                    return -1;
                a += step;
            }
            m = (m + pieces - 1) / pieces;
        }
        if (add_panel(g, a, b, m))
            return -1;
        a = b;
    }
    g->pstart[g->np] = g->n;
    return 0;
}

int plan_grid_weights(const plan_grid *g, double th, double *lw)
{
    int k = 0;
    while (k < g->np - 1 && th > g->pb[k])
        k++;
    int base = g->pstart[k], n = g->pstart[k + 1] - base;
    double v = inv_smoothstep((th - g->pa[k]) / (g->pb[k] - g->pa[k]));
    const double *x = g->s + base;
    int j = 0;
    while (j < n && x[j] < v)
        j++;
    int start = j - 2;
    if (start > n - 4)
        start = n - 4;
    if (start < 0)
        start = 0;
    for (int i = 0; i < 4; i++) {
        double l = 1.0;
        for (int b = 0; b < 4; b++)
            if (b != i)
                l *= (v - x[start + b]) / (x[start + i] - x[start + b]);
        lw[i] = l;
    }
    return base + start;
}
