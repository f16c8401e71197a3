/* ndf.c - normal densities: shapes, numerical normalisation, Smith masking
 * (closed form for Beckmann and GGX; otherwise from the projected-area
 * identity of Heitz 2014, which holds for any isotropic density) and
 * sampling by a tabulated inverse CDF. */
#define _DEFAULT_SOURCE /* lgamma_r: lgamma writes the global signgam, and G2 runs on the engines' threads */
#include "ndf.h"

#include "family.h"
#include "quad.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define HALF_PI (0.5 * M_PI)
#define PANEL_GL 16
#define MAX_BREAKS 80

/* The shape before normalisation, as a function of the tilt. */
static double base_shape(const sim_ndf *d, double th, double c)
{
    return d->fam->shape(th, c, d->spec.width, d->spec.theta0);
}

/* Steffen's monotone cubic (Steffen 1990, "A simple method for monotonic
 * interpolation in one dimension"): at each inner node the slope is the
 * least of the two secants and half the slope of the parabola through the
 * three nodes, with the secants' sign, and 0 where their signs differ, so
 * the curve never overshoots the data; at the ends the one-sided secant
 * (the paper's simplest choice, as GSL's gsl_interp_steffen). Computed here
 * rather than by gsl_interp, which allocates and so can reach GSL's error
 * handler. */
static void steffen_slopes(const double *x, const double *y, int n, double *dy)
{
    for (int i = 1; i + 1 < n; i++) {
        double h0 = x[i] - x[i - 1], h1 = x[i + 1] - x[i];
        double s0 = (y[i] - y[i - 1]) / h0, s1 = (y[i + 1] - y[i]) / h1;
        double p = (s0 * h1 + s1 * h0) / (h0 + h1);
        dy[i] = (copysign(1.0, s0) + copysign(1.0, s1)) * fmin(fabs(s0), fmin(fabs(s1), 0.5 * fabs(p)));
    }
    dy[0] = (y[1] - y[0]) / (x[1] - x[0]);
    dy[n - 1] = (y[n - 1] - y[n - 2]) / (x[n - 1] - x[n - 2]);
}

/* The cubic Hermite between the nodes around t (x[0] < t < x[n-1]). */
static double steffen_eval(const double *x, const double *y, const double *dy, int n, double t)
{
    int i = 0;
    while (i + 2 < n && t >= x[i + 1])
        i++;
    double h = x[i + 1] - x[i], u = t - x[i], s = (y[i + 1] - y[i]) / h;
    double a = (dy[i] + dy[i + 1] - 2.0 * s) / (h * h), b = (3.0 * s - 2.0 * dy[i] - dy[i + 1]) / h;
    return y[i] + u * (dy[i] + u * (b + u * a));
}

/* The table's log multiplier at th, the slopes given. */
static double logmul_at(const sim_ndf_spec *s, const double *slope, double th)
{
    int k = s->n_nodes;
    if (k == 0 || th >= s->node_tilt[k - 1])
        return 0.0;
    if (th <= s->node_tilt[0])
        return s->node_logmul[0];
    if (k > 2)
        return steffen_eval(s->node_tilt, s->node_logmul, slope, k, th);
    /* two nodes: linear in the log-multiplier */
    double f = (th - s->node_tilt[0]) / (s->node_tilt[1] - s->node_tilt[0]);
    return (1.0 - f) * s->node_logmul[0] + f * s->node_logmul[1];
}

static double correction(const sim_ndf *d, double th)
{
    return d->spec.n_nodes ? exp(logmul_at(&d->spec, d->node_slope, th)) : 1.0;
}

double sim_ndf_logmul(const sim_ndf_spec *s, double th)
{
    double slope[SIM_HYBRID_MAX];
    if (s->n_nodes > 2)
        steffen_slopes(s->node_tilt, s->node_logmul, s->n_nodes, slope);
    return logmul_at(s, slope, th);
}

static double shape(const sim_ndf *d, double th)
{
    return base_shape(d, th, cos(th)) * correction(d, th);
}

double sim_ndf_D_tilt(const sim_ndf *d, double th)
{
    if (th > d->tilt_max || th < 0.0)
        return 0.0;
    return d->norm * base_shape(d, th, cos(th)) * correction(d, th);
}

double sim_ndf_D_tilt_cos(const sim_ndf *d, double th, double cos_th)
{
    if (th > d->tilt_max || th < 0.0)
        return 0.0;
    return d->norm * base_shape(d, th, cos_th) * correction(d, th);
}

double sim_ndf_D(const sim_ndf *d, double cos_m)
{
    if (cos_m <= 0.0)
        return 0.0;
    if (cos_m > 1.0)
        cos_m = 1.0;
    double th = acos(cos_m);
    if (th > d->tilt_max)
        return 0.0;
    return d->norm * base_shape(d, th, cos_m) * correction(d, th);
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Panel breakpoints over [0, pi/2]: multiples of the lobe width around
 * theta0, the hybrid nodes, the support limit and the caller's kinks
 * (those inside (0, tilt_max)). */
static int breakpoints(const sim_ndf *d, const double *kinks, int nk, double *br)
{
    static const double steps[] = {-8, -4, -2, -1, -0.5, 0, 0.5, 1, 2, 4, 8, 16, 32, 64};
    int nb = 0;
    double w = d->tilt_scale, c0 = d->spec.theta0;
    br[nb++] = 0.0;
    br[nb++] = d->tilt_max;
    for (size_t i = 0; i < sizeof steps / sizeof steps[0]; i++) {
        double t = c0 + steps[i] * w;
        if (t > 0.0 && t < d->tilt_max)
            br[nb++] = t;
    }
    for (int i = 0; i < d->spec.n_nodes && nb < MAX_BREAKS - 2; i++)
        if (d->spec.node_tilt[i] > 0.0 && d->spec.node_tilt[i] < d->tilt_max)
            br[nb++] = d->spec.node_tilt[i];
    for (int i = 0; i < nk && nb < MAX_BREAKS; i++)
        if (kinks[i] > 0.0 && kinks[i] < d->tilt_max)
            br[nb++] = kinks[i];
    qsort(br, (size_t)nb, sizeof br[0], cmp_double);
    return nb;
}

/* Panel quadrature with the rule x, w of m nodes on [-1, 1]. */
static double integrate_rule(const sim_ndf *d, double (*f)(double th, void *ctx), void *ctx, const double *kinks,
                             int nk, const double *x, const double *w, int m)
{
    double br[MAX_BREAKS];
    int nb = breakpoints(d, kinks, nk, br);
    double sum = 0.0;
    for (int p = 0; p + 1 < nb; p++) {
        double a = br[p], b = br[p + 1];
        if (b - a <= 1e-15)
            continue;
        double h = 0.5 * (b - a), c = 0.5 * (a + b);
        for (int i = 0; i < m; i++)
            sum += w[i] * h * f(c + h * x[i], ctx);
    }
    return sum;
}

double sim_ndf_integrate(const sim_ndf *d, double (*f)(double th, void *ctx), void *ctx, double kink)
{
    return integrate_rule(d, f, ctx, &kink, 1, d->glx, d->glw, PANEL_GL);
}

double sim_ndf_integrate_kinks(const sim_ndf *d, double (*f)(double th, void *ctx), void *ctx, const double *kinks,
                               int nk)
{
    return integrate_rule(d, f, ctx, kinks, nk, d->glx, d->glw, PANEL_GL);
}

int sim_ndf_tilt_nodes(const sim_ndf *d, int per_panel, double *th, double *w, int max)
{
    return sim_ndf_tilt_nodes_kinks(d, per_panel, NULL, 0, th, w, max);
}

int sim_ndf_tilt_nodes_kinks(const sim_ndf *d, int per_panel, const double *kinks, int nk, double *th, double *w,
                             int max)
{
    double br[MAX_BREAKS], x[SIM_GL_MAX], wx[SIM_GL_MAX];
    int nb = breakpoints(d, kinks, nk, br), k = 0;
    if (per_panel > SIM_GL_MAX)
        per_panel = SIM_GL_MAX;
    sim_gl(per_panel, -1.0, 1.0, x, wx);
    for (int p = 0; p + 1 < nb; p++) {
        double a = br[p], b = br[p + 1];
        if (b - a <= 1e-15)
            continue;
        for (int i = 0; i < per_panel && k < max; i++, k++) {
            th[k] = 0.5 * (a + b) + 0.5 * (b - a) * x[i];
            w[k] = 0.5 * (b - a) * wx[i];
        }
    }
    return k;
}

static double norm_integrand(double th, void *ctx)
{
    return 2.0 * M_PI * shape(ctx, th) * cos(th) * sin(th);
}

/* Projected area of the facets facing a direction at theta_v:
 * int D(m) max(0, v.m) d omega_m, the azimuth done in closed form. */
struct proj_ctx { const sim_ndf *d; double cv, sv; };

static double proj_integrand(double th, void *vp)
{
    struct proj_ctx *p = vp;
    double cm = cos(th), sm = sin(th);
    double A = p->cv * cm, B = p->sv * sm, P;
    if (B <= fabs(A))
        P = A > 0 ? 2.0 * M_PI * A : 0.0;
    else {
        double phi0 = acos(-A / B);
        P = 2.0 * (A * phi0 + B * sin(phi0));
    }
    return p->d->norm * shape(p->d, th) * sm * P;
}

static void build_lambda_table(sim_ndf *d)
{
    /* Only directions within tilt_max of grazing see facets from behind;
     * spend the whole table there, where G1 changes. */
    d->g_start = fmax(0.0, HALF_PI - d->tilt_max);
    for (int i = 0; i <= SIM_LAMBDA_N; i++) {
        double tv = d->g_start + (HALF_PI - d->g_start) * i / SIM_LAMBDA_N;
        struct proj_ctx p = {d, cos(tv), sin(tv)};
        /* 8 nodes a panel: the table is made at every evaluation of a fit,
         * and G1 agrees with 16 nodes' to 7e-7 (gauss 1 to 40 deg, cauchy) */
        double kink = HALF_PI - tv;
        d->g[i] = i == 0 ? cos(tv) : integrate_rule(d, proj_integrand, &p, &kink, 1, d->glx8, d->glw8, 8);
    }
}

static int check_spec(const sim_ndf_spec *s, char *err, size_t errlen)
{
    const sim_family *f = sim_family_of(s->family);
    if (!f) {
        snprintf(err, errlen, "ndf family %d is not one of the table's", (int)s->family);
        return -1;
    }
    if (!(s->width > 0.0) || !(s->width <= f->width_max)) {
        snprintf(err, errlen, "ndf %s %g out of range (0, %g]%s", f->width_name,
                 f->unit == SIM_WIDTH_ANGLE ? s->width * 180.0 / M_PI : s->width,
                 f->unit == SIM_WIDTH_ANGLE ? f->width_max * 180.0 / M_PI : f->width_max,
                 f->unit == SIM_WIDTH_ANGLE ? " deg" : "");
        return -1;
    }
    if (!isfinite(s->theta0) || s->theta0 < 0.0 || s->theta0 >= HALF_PI) {
        snprintf(err, errlen, "ndf theta0 out of range [0, 90) deg");
        return -1;
    }
    if (s->n_nodes < 0 || s->n_nodes > SIM_HYBRID_MAX || s->n_nodes == 1) {
        snprintf(err, errlen, "hybrid needs 2 to %d nodes", SIM_HYBRID_MAX);
        return -1;
    }
    for (int i = 0; i < s->n_nodes; i++) {
        if (!isfinite(s->node_tilt[i]) || !isfinite(s->node_logmul[i]) || s->node_tilt[i] < 0 ||
            s->node_tilt[i] >= HALF_PI || fabs(s->node_logmul[i]) > 50.0 ||
            (i > 0 && s->node_tilt[i] <= s->node_tilt[i - 1])) {
            snprintf(err, errlen, "hybrid node %d invalid (tilts increasing in [0, 90), |log multiplier| <= 50)", i + 1);
            return -1;
        }
    }
    if (s->n_nodes > 0 && s->node_logmul[s->n_nodes - 1] != 0.0) {
        snprintf(err, errlen, "hybrid: the last node's log multiplier must be 0 (continuous join)");
        return -1;
    }
    return 0;
}

int sim_ndf_init(sim_ndf *d, const sim_ndf_spec *spec, int shadowing, char *err, size_t errlen)
{
    memset(d, 0, sizeof *d);
    if (check_spec(spec, err, errlen) < 0)
        return -1;
    d->spec = *spec;
    d->fam = sim_family_of(spec->family);
    d->shadowing = shadowing;
    sim_gl(PANEL_GL, -1.0, 1.0, d->glx, d->glw);
    sim_gl(8, -1.0, 1.0, d->glx8, d->glw8);
    d->tilt_scale = sim_ndf_tilt_scale(spec);
    d->tilt_max = HALF_PI;
    if (d->fam->support)
        d->tilt_max = fmin(HALF_PI, d->fam->support(spec->width, spec->theta0));
    if (spec->n_nodes > 2)
        steffen_slopes(spec->node_tilt, spec->node_logmul, spec->n_nodes, d->node_slope);
    d->norm = 1.0;
    double z = sim_ndf_integrate(d, norm_integrand, d, -1.0);
    if (!(z > 0.0) || !isfinite(z)) {
        snprintf(err, errlen, "ndf cannot be normalised (integral %g)", z);
        sim_ndf_free(d);
        return -1;
    }
    d->norm = 1.0 / z;
    d->lambda_table = shadowing && !(d->fam->lambda && spec->n_nodes == 0);
    if (d->lambda_table)
        build_lambda_table(d);
    return 0;
}

void sim_ndf_free(sim_ndf *d)
{
    free(d->cdf_theta);
    free(d->cdf);
    d->cdf_theta = d->cdf = NULL;
}

double sim_ndf_lambda(const sim_ndf *d, double cos_v)
{
    double g1 = sim_ndf_g1(d, cos_v);
    return g1 > 0.0 ? 1.0 / g1 - 1.0 : INFINITY;
}

double sim_ndf_g2(const sim_ndf *d, double ga, double gb, int same_side)
{
    if (ga <= 0.0 || gb <= 0.0)
        return 0.0;
    if (d->shadowing != SIM_SHADOW_CORRELATED)
        return ga * gb;
    double a = 1.0 / ga, b = 1.0 / gb; /* 1 + Lambda */
    if (same_side)
        return 1.0 / (a + b - 1.0);
    int sa, sb, sab; /* all positive: the arguments are >= 1 */
    return exp(lgamma_r(a, &sa) + lgamma_r(b, &sb) - lgamma_r(a + b, &sab));
}

double sim_ndf_g1_theta(const sim_ndf *d, double th, double cos_v)
{
    if (!d->shadowing || cos_v >= 1.0)
        return 1.0;
    if (cos_v <= 0.0)
        return 0.0;
    if (!d->lambda_table)
        return sim_ndf_g1(d, cos_v);
    if (th <= d->g_start)
        return 1.0;
    /* cubic (Catmull-Rom) in the table: G1 turns fast near grazing */
    double x = (th - d->g_start) / (HALF_PI - d->g_start) * SIM_LAMBDA_N;
    int i = (int)x;
    if (i >= SIM_LAMBDA_N)
        i = SIM_LAMBDA_N - 1;
    double t = x - i;
    double p0 = d->g[i > 0 ? i - 1 : 0], p1 = d->g[i], p2 = d->g[i + 1];
    double p3 = d->g[i + 2 <= SIM_LAMBDA_N ? i + 2 : SIM_LAMBDA_N];
    double g = p1 + 0.5 * t * (p2 - p0 + t * (2 * p0 - 5 * p1 + 4 * p2 - p3 + t * (3 * (p1 - p2) + p3 - p0)));
    double r = g > 0.0 ? cos_v / g : 0.0;
    return r > 1.0 ? 1.0 : r;
}

double sim_ndf_g1(const sim_ndf *d, double cos_v)
{
    if (!d->shadowing)
        return 1.0;
    cos_v = fabs(cos_v);
    if (cos_v >= 1.0)
        return 1.0;
    if (cos_v <= 0.0)
        return 0.0;
    if (!d->lambda_table) {
        double lam = d->fam->lambda(d->spec.width, sqrt(1.0 - cos_v * cos_v) / cos_v);
        return 1.0 / (1.0 + fmax(0.0, lam));
    }
    return sim_ndf_g1_theta(d, acos(cos_v), cos_v);
}

/* ---- sampling ---- */


int sim_ndf_prepare_sampling(sim_ndf *d, char *err, size_t errlen)
{
    if (d->cdf)
        return 0;
    /* A fine grid: uniform sub-grids inside the lobe-adapted panels. */
    enum { PER = 96 };
    double br[MAX_BREAKS];
    int nb = breakpoints(d, NULL, 0, br);
    size_t n = (size_t)(nb - 1) * PER + 1;
    d->cdf_theta = malloc(n * sizeof(double));
    d->cdf = malloc(n * sizeof(double));
    if (!d->cdf_theta || !d->cdf) {
        free(d->cdf_theta);
        free(d->cdf);
        d->cdf_theta = d->cdf = NULL;
        snprintf(err, errlen, "out of memory for the ndf sampling table");
        return -1;
    }
    size_t k = 0;
    for (int p = 0; p + 1 < nb; p++)
        for (int j = (p == 0 ? 0 : 1); j <= PER; j++)
            d->cdf_theta[k++] = br[p] + (br[p + 1] - br[p]) * j / PER;
    d->n_cdf = k;
    d->cdf[0] = 0.0;
    double prev = norm_integrand(d->cdf_theta[0], d) * d->norm;
    for (size_t i = 1; i < k; i++) {
        double cur = norm_integrand(d->cdf_theta[i], d) * d->norm;
        d->cdf[i] = d->cdf[i - 1] + 0.5 * (prev + cur) * (d->cdf_theta[i] - d->cdf_theta[i - 1]);
        prev = cur;
    }
    return 0;
}

sim_vec sim_ndf_sample(const sim_ndf *d, double u1, double u2, double *weight)
{
    size_t n = d->n_cdf;
    double total = d->cdf[n - 1], target = u1 * total;
    size_t lo = 0, hi = n - 1;
    while (hi - lo > 1) {
        size_t mid = (lo + hi) / 2;
        if (d->cdf[mid] <= target)
            lo = mid;
        else
            hi = mid;
    }
    double c0 = d->cdf[lo], c1 = d->cdf[hi], t0 = d->cdf_theta[lo], t1 = d->cdf_theta[hi];
    double f = c1 > c0 ? (target - c0) / (c1 - c0) : 0.5;
    double th = t0 + f * (t1 - t0);
    /* The table samples a piecewise-constant pdf; weigh back to the true one. */
    double p_table = (c1 - c0) / ((t1 - t0) * total);
    double p_true = norm_integrand(th, (void *)d) * d->norm;
    *weight = p_table > 0.0 ? p_true / p_table : 0.0;
    double phi = 2.0 * M_PI * u2, s = sin(th);
    return sim_v(s * cos(phi), s * sin(phi), cos(th));
}
