/* plan_grid.c - polar-angle grids in panels for the plan engine: where a
 * field has a kink (the polished face's critical angle, a seed's facet
 * total reflection) a panel ends, and the panel's map clusters the nodes
 * at that end so square-root behaviour there interpolates smoothly; where
 * it jumps (a rough front's seed) a panel ends without clustering; where
 * only the node density changes (a band) the field's interpolation
 * crosses the panel end. */
#include <math.h>
#include <stdlib.h>

#include "sim_plan.h"

static int by_angle(const void *a, const void *b)
{
    double x = ((const plan_break *)a)->th, y = ((const plan_break *)b)->th;
    return (x > y) - (x < y);
}

/* A panel's map from its variable u in [0, 1] to [0, 1]: flat (zero
 * slope) at each end that is a kink, so a square-root kink there is smooth
 * in u; straight at an end that is not one (the pole, the grid's top, a
 * jump, a piece of a long panel), where clustering would only waste nodes. */
enum { END_LO = 1, END_HI = 2 };

static double panel_map(int kind, double u, double *slope)
{
    switch (kind) {
    case END_LO | END_HI:
        *slope = 6.0 * u * (1.0 - u);
        return u * u * (3.0 - 2.0 * u);
    case END_LO:
        *slope = 2.0 * u;
        return u * u;
    case END_HI:
        *slope = 2.0 * (1.0 - u);
        return u * (2.0 - u);
    default:
        *slope = 1.0;
        return u;
    }
}

/* Its inverse. */
static double panel_unmap(int kind, double x)
{
    if (x <= 0.0)
        return 0.0;
    if (x >= 1.0)
        return 1.0;
    switch (kind) {
    case END_LO | END_HI:
        return 0.5 - sin(asin(1.0 - 2.0 * x) / 3.0);
    case END_LO:
        return sqrt(x);
    case END_HI:
        return 1.0 - sqrt(1.0 - x);
    default:
        return x;
    }
}

/* One panel [a, b] of m nodes, joined to the next or not. 0, or -1 when
 * the grid is full. */
static int add_panel(plan_grid *g, double a, double b, int m, int kind, int joined)
{
    double x[SIM_GL_MAX], w[SIM_GL_MAX];
    if (m > SIM_GL_MAX || g->n + m > PLAN_NMAX || g->np >= PLAN_PANELS)
        return -1;
    g->pa[g->np] = a;
    g->pb[g->np] = b;
    g->kind[g->np] = kind;
    g->joined[g->np] = joined;
    g->pstart[g->np] = g->n;
    sim_gl(m, 0.0, 1.0, x, w);
    for (int i = 0; i < m; i++, g->n++) {
        double slope, th = a + (b - a) * panel_map(kind, x[i], &slope);
        g->s[g->n] = x[i];
        g->th[g->n] = th;
        g->mu[g->n] = cos(th);
        g->w[g->n] = sin(th) * (b - a) * slope * w[i];
    }
    g->np++;
    return 0;
}

/* A soft break (only the density changes) within gap of a kink or jump
 * goes, so that merging close breaks never drops the kink for it (a band
 * edge 0.02 deg from a rough back's seed kink lost the kink: 0.044 %
 * instead of 0.018 % of peak, gauss 1 deg at 70 deg). */
static int drop_soft_near_hard(plan_break *br, int nb, double gap)
{
    int k = 0;
    for (int i = 0; i < nb; i++) {
        int keep = 1;
        for (int j = 0; j < nb && keep && br[i].kind == PLAN_BREAK_SOFT; j++)
            keep = br[j].kind == PLAN_BREAK_SOFT || fabs(br[j].th - br[i].th) >= gap;
        if (keep)
            br[k++] = br[i];
    }
    return k;
}

int plan_grid_build(plan_grid *g, double lo, double hi, const plan_break *breaks, int nbreaks, int total,
                    const plan_band *band)
{
    plan_break br[PLAN_PANELS + 2];
    int nb = 0;
    br[nb++] = (plan_break){lo, PLAN_BREAK_JUMP};
    br[nb++] = (plan_break){hi, PLAN_BREAK_JUMP};
    plan_break edges[2] = {{band ? band->lo : lo, PLAN_BREAK_SOFT}, {band ? band->hi : lo, PLAN_BREAK_SOFT}};
    for (int k = 0; k < nbreaks + 2 && nb < PLAN_PANELS; k++) {
        const plan_break *b = k < nbreaks ? &breaks[k] : &edges[k - nbreaks]; /* a band ends softly */
        if (b->th > lo && b->th < hi)
            br[nb++] = *b;
    }
    qsort(br, (size_t)nb, sizeof br[0], by_angle);
    const double min_gap = 0.3 * M_PI / 180.0;
    nb = drop_soft_near_hard(br, nb, min_gap);
    g->n = g->np = 0;
    double a = br[0].th;
    int kink_lo = 0;
    for (int k = 1; k < nb; k++) {
        double b = br[k].th;
        if (b - a < min_gap && k < nb - 1)
            continue; /* merged into the next panel */
        int in_band = band && a >= band->lo - 1e-12 && b <= band->hi + 1e-12;
        int m = (int)ceil((in_band ? band->total : total) * (b - a) / (0.5 * M_PI));
        if (m < 4)
            m = 4;
        int kink_hi = br[k].kind == PLAN_BREAK_KINK ? END_HI : 0;
        if (m > 24) { /* long panels in pieces: the interpolation stays local, GL stays small */
            int pieces = (m + 23) / 24;
            double step = (b - a) / pieces;
            for (int q = 0; q < pieces - 1; q++) {
                if (add_panel(g, a, a + step, (m + pieces - 1) / pieces, q == 0 ? kink_lo : 0, 1))
                    return -1;
                a += step;
                kink_lo = 0;
            }
            m = (m + pieces - 1) / pieces;
        }
        if (add_panel(g, a, b, m, kink_lo | kink_hi, br[k].kind == PLAN_BREAK_SOFT))
            return -1;
        a = b;
        kink_lo = br[k].kind == PLAN_BREAK_KINK ? END_LO : 0;
    }
    g->pstart[g->np] = g->n;
    return 0;
}

/* Lagrange weights at v over the 4 abscissae x[0..3]. */
static void lagrange4(const double *x, double v, double *lw)
{
    for (int i = 0; i < 4; i++) {
        double l = 1.0;
        for (int b = 0; b < 4; b++)
            if (b != i)
                l *= (v - x[b]) / (x[i] - x[b]);
        lw[i] = l;
    }
}

int plan_grid_weights(const plan_grid *g, double th, double *lw)
{
    int k = 0;
    while (k < g->np - 1 && th > g->pb[k])
        k++;
    int base = g->pstart[k], n = g->pstart[k + 1] - base;
    double v = panel_unmap(g->kind[k], (th - g->pa[k]) / (g->pb[k] - g->pa[k]));
    const double *x = g->s + base;
    if (v > x[n - 1] && k + 1 < g->np && g->joined[k]) { /* between this panel's last node and the next's first */
        lagrange4(g->th + base + n - 2, th, lw);
        return base + n - 2;
    }
    if (v < x[0] && k > 0 && g->joined[k - 1]) {
        lagrange4(g->th + base - 2, th, lw);
        return base - 2;
    }
    int j = 0;
    while (j < n && x[j] < v)
        j++;
    int start = j - 2;
    if (start > n - 4)
        start = n - 4;
    if (start < 0)
        start = 0;
    lagrange4(x + start, v, lw);
    return base + start;
}
