/* grid.c - the export tables' grids and values. A program that reads the
 * tables interpolates them linearly in (radial angle, azimuth) and, between
 * blocks, in incidence; the grids are chosen so that what it integrates is
 * the model's TIS within 0.2 % in every block (tests/test_export.c reads
 * the files that way):
 * - radial: steps of 3 % of r (the error of a geometric grid is about half
 *   the square of its ratio), 1/20 of the lobe width in the core, at most
 *   1.5 deg, and closing in on two rings where lobes bend for every azimuth
 *   at normal incidence (the horizon, and from the glass the facets' total
 *   reflection at twice the critical angle);
 * - azimuth: at grazing incidence a lobe is as narrow in azimuth as the
 *   facet tilts, around 0 (and 180): steps of 2/3 of the tilt there; from
 *   the glass, near 90, where the critical angle's kink runs: 1 deg; 5 deg
 *   in between;
 * - incidence: 0 to 85 by 5, then 87, 89 and 89.5 (reflectance turns up
 *   toward grazing), and from the glass the critical angle and 0.5, 1, 2
 *   and 4 deg either side of it: a reader interpolating between blocks
 *   needs the bend of the reflectance there (from 0.27 to 0.99 within
 *   4 deg for a 1 deg lobe). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "export.h"

#define DEG (M_PI / 180.0)

/* deg rounded to 1e-6, in rad: the value a reader gets back from the
 * printed degrees is then the very one the table was computed at */
static double printable(double rad)
{
    return round(rad / DEG * 1e6) / 1e6 * DEG;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* The critical angle from the glass, rounded down to 1e-6 deg so that the
 * node still refracts (its refracted direction lies within 0.02 deg of
 * grazing, and Zemax's BTDF keeps it). */
static double critical_node(const fit_face *f)
{
    return floor(asin(1.0 / f->rough.n) / DEG * 1e6 - 0.01) / 1e6 * DEG;
}

/* A regular node this close to one beside the critical angle adds
 * nothing. */
static int near_any(double t, const double *b, int nb)
{
    for (int j = 0; j < nb; j++)
        if (fabs(t - b[j]) < 0.75 * DEG)
            return 1;
    return 0;
}

int fit_grid_incidence(const fit_face *f, fit_from from, double *v)
{
    static const double grazing[] = {87.0, 89.0, 89.5};
    static const double beside[] = {-4.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 4.0};
    double b[sizeof beside / sizeof beside[0]];
    int nb = 0, k = 0;
    if (from == FIT_FROM_GLASS && f->rough.n > 1.0) {
        double tc = critical_node(f);
        for (size_t j = 0; j < sizeof beside / sizeof beside[0]; j++) {
            double t = beside[j] == 0.0 ? tc : printable(tc + beside[j] * DEG);
            if (t > 0.0 && t < 89.9 * DEG) /* an index near 1 puts it at grazing */
                b[nb++] = t;
        }
    }
    for (int t = 0; t <= 85; t += 5)
        if (!near_any(t * DEG, b, nb))
            v[k++] = t * DEG;
    for (size_t g = 0; g < sizeof grazing / sizeof grazing[0]; g++)
        if (!near_any(grazing[g] * DEG, b, nb))
            v[k++] = grazing[g] * DEG;
    for (int j = 0; j < nb; j++)
        v[k++] = b[j];
    qsort(v, (size_t)k, sizeof *v, cmp_double);
    return k;
}

/* What a grid depends on: the face and the side the light comes from. */
typedef struct {
    const fit_face *f;
    fit_from from;
} grid_ctx;

/* The slice of [x, hi) a density integral takes next (a 16th of the
 * step there) and the nodes it holds, *rho. */
static double slice(const grid_ctx *c, double (*step)(const grid_ctx *, double), double x, double hi, double *rho)
{
    double d = fmin(step(c, x) / 16.0, hi - x);
    *rho = d / step(c, x + 0.5 * d);
    return d;
}

/* Nodes strictly inside (lo, hi), evenly spaced in the cumulative density
 * 1 / step(x), appended at v + k (up to max); returns the new count. */
static int graded(const grid_ctx *c, double (*step)(const grid_ctx *, double), double lo, double hi, double *v, int k,
                  int max)
{
    double total = 0.0, rho;
    for (double x = lo; x < hi; total += rho)
        x += slice(c, step, x, hi, &rho);
    int n = (int)ceil(total - 1e-6), placed = 1;
    double unit = total / (n > 0 ? n : 1), acc = 0.0;
    for (double x = lo; x < hi && placed < n && k < max;) {
        double d = slice(c, step, x, hi, &rho);
        for (; placed < n && acc + rho >= placed * unit && k < max; placed++)
            v[k++] = printable(x + d * (placed * unit - acc) / rho);
        acc += rho;
        x += d;
    }
    return k;
}

/* The rings where lobes bend for every azimuth at normal incidence:
 * ascending, 1 or 2 of them (the facets reflect totally only from the
 * glass). */
static int radial_bends(const fit_face *f, fit_from from, double *b)
{
    double tir = from == FIT_FROM_GLASS && f->rough.n > 1.0 ? printable(2.0 * asin(1.0 / f->rough.n)) : 0.5 * M_PI;
    b[0] = fmin(tir, 0.5 * M_PI);
    b[1] = fmax(tir, 0.5 * M_PI);
    return b[1] > b[0] ? 2 : 1;
}

static double radial_step(const grid_ctx *c, double r)
{
    double h = fmin(fmax(0.03 * r, 0.05 * fmax(c->f->width, 0.01 * DEG)), 1.5 * DEG), b[2];
    int nb = radial_bends(c->f, c->from, b);
    for (int j = 0; j < nb; j++) /* a square-root rise of Fresnel's factor, the horizon's ridge */
        h = fmin(h, fmax(0.1 * DEG, 0.2 * fabs(r - b[j])));
    return h;
}

int fit_grid_radial(const fit_face *f, fit_from from, double rmax, double *v)
{
    grid_ctx c = {f, from};
    double b[2];
    int nb = radial_bends(f, from, b), k = 0;
    v[k++] = 0.0;
    for (int j = 0; j <= nb; j++) {
        double hi = j < nb ? b[j] : rmax;
        if (hi > rmax || hi <= v[k - 1])
            continue;
        k = graded(&c, radial_step, v[k - 1], hi, v, k, FIT_GRID_MAX - 3); /* room for the ends */
        v[k++] = hi;
    }
    return k;
}

static double azimuth_step(const grid_ctx *c, double a)
{
    double tilt = c->f->ndf.tilt_scale, h0 = fmin(fmax(tilt / 1.5, 0.2 * DEG), 5.0 * DEG);
    double h = fmin(fmax(h0, 0.1 * (a - 4.0 * tilt)), 5.0 * DEG);
    /* the facets' total reflection, from the glass only */
    return c->from == FIT_FROM_GLASS ? fmin(h, fmax(DEG, 0.1 * (0.5 * M_PI - a))) : h;
}

int fit_grid_azimuth(const fit_face *f, fit_from from, double *v)
{
    /* [0, 90] graded, the other half its mirror */
    grid_ctx c = {f, from};
    int k = 0;
    v[k++] = 0.0;
    k = graded(&c, azimuth_step, 0.0, 0.5 * M_PI, v, k, FIT_GRID_MAX / 2 - 1);
    int half = k;
    v[k++] = 0.5 * M_PI;
    for (int j = half - 1; j >= 0; j--)
        v[k++] = printable(M_PI - v[j]);
    return k;
}

/* Radial nodes that are 0, with both neighbours, in every row change no
 * interpolated value: leave them out. */
static void prune_radial(fit_table *t)
{
    int keep = 0;
    size_t rows = (size_t)t->ni * t->na;
    for (int r = 0; r < t->nr; r++) {
        int any = r == 0 || r == t->nr - 1;
        for (size_t q = 0; q < rows && !any; q++) {
            const double *row = t->v + q * t->nr;
            any = row[r - 1] != 0.0 || row[r] != 0.0 || row[r + 1] != 0.0;
        }
        if (!any)
            continue;
        for (size_t q = 0; q < rows; q++) /* keep <= r: compacting in place is safe */
            t->v[q * t->nr + keep] = t->v[q * t->nr + r];
        t->rad[keep++] = t->rad[r];
    }
    /* rows now hold keep values at stride nr: close the gaps */
    for (size_t q = 1; q < rows; q++)
        memmove(t->v + q * keep, t->v + q * t->nr, sizeof(double) * (size_t)keep);
    t->nr = keep;
}

int fit_table_build(const fit_face *f, fit_from from, fit_scatter type, const double *inc, int ni, double rmax,
                    fit_table *t)
{
    memset(t, 0, sizeof *t);
    t->ni = ni < FIT_GRID_MAX ? ni : FIT_GRID_MAX;
    memcpy(t->inc, inc, sizeof(double) * (size_t)t->ni);
    t->nr = fit_grid_radial(f, from, rmax, t->rad);
    t->na = fit_grid_azimuth(f, from, t->az);
    t->v = malloc(sizeof(double) * (size_t)t->ni * t->na * t->nr);
    if (!t->v)
        return -1;
    double *cs = malloc(sizeof(double) * 2 * (size_t)(t->nr + t->na));
    if (!cs) {
        fit_table_free(t);
        return -1;
    }
    /* the grid's sines and cosines once, the frame once per incidence
     * (fit_face_table_value works them out per value: a third of an
     * export) */
    double *cr = cs, *sr = cs + t->nr, *ca = sr + t->nr, *sa = ca + t->na;
    for (int r = 0; r < t->nr; r++)
        cr[r] = cos(t->rad[r]), sr[r] = sin(t->rad[r]);
    for (int a = 0; a < t->na; a++)
        ca[a] = cos(t->az[a]), sa[a] = sin(t->az[a]);
    for (int i = 0; i < t->ni; i++) {
        fit_frame fr;
        fit_face_frame(f, from, type, t->inc[i], &fr);
        for (int a = 0; a < t->na; a++)
            for (int r = 0; r < t->nr; r++)
                t->v[((size_t)i * t->na + a) * t->nr + r] =
                    fit_frame_table_value(f, &fr, fit_frame_dir(&fr, cr[r], sr[r], ca[a], sa[a]));
    }
    free(cs);
    prune_radial(t);
    return 0;
}

void fit_table_free(fit_table *t)
{
    free(t->v);
    t->v = NULL;
}
