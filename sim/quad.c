/* quad.c - Gauss-Legendre nodes and spherical-cap rules. */
#include "quad.h"

#include <math.h>

#include "sim.h"

/* P_n(z) by the three-term recurrence, and P_n'(z) into *dp (|z| < 1). */
static double legendre(int n, double z, double *dp)
{
    double p0 = 1.0, p1 = z;
    for (int k = 2; k <= n; k++) {
        double p2 = ((2.0 * k - 1.0) * z * p1 - (k - 1.0) * p0) / k;
        p0 = p1;
        p1 = p2;
    }
    *dp = n * (z * p1 - p0) / (z * z - 1.0);
    return p1;
}

/* The roots of P_n by Newton's method from the asymptotic guess
 * cos(pi (i + 3/4) / (n + 1/2)); weights 2 / ((1 - x^2) P_n'(x)^2).
 * Newton converges in a few steps to rounding for every n up to
 * SIM_GL_MAX. Computed here rather than by GSL's glfixed tables, which
 * allocate for most orders and so can reach GSL's error handler. */
void sim_gl(int n, double a, double b, double *x, double *w)
{
    double mid = 0.5 * (a + b), half = 0.5 * (b - a);
    for (int i = 0; i < (n + 1) / 2; i++) {
        double z = cos(M_PI * (i + 0.75) / (n + 0.5)), dp;
        for (int it = 0; it < 50; it++) {
            double dz = legendre(n, z, &dp) / dp;
            z -= dz;
            if (fabs(dz) <= 1e-15)
                break;
        }
        legendre(n, z, &dp);
        double wi = half * 2.0 / ((1.0 - z * z) * dp * dp);
        /* z is the i-th largest root: the nodes ascend from a to b */
        x[n - 1 - i] = mid + half * z;
        x[i] = mid - half * z;
        w[n - 1 - i] = w[i] = wi;
    }
}

void sim_gl_table_build(sim_gl_table *t)
{
    for (int n = 1; n <= SIM_GL_MAX; n++)
        sim_gl(n, 0.0, 1.0, t->x[n], t->w[n]);
}

static void cap_add(sim_cap *rule, double r, double psi, double w)
{
    int k = rule->n++;
    rule->cr[k] = cos(r);
    rule->su[k] = sin(r) * cos(psi);
    rule->sv[k] = sin(r) * sin(psi);
    rule->w[k] = w;
}

void sim_cap_build(sim_cap *rule, int code, double rho)
{
    rule->n = 0;
    if (code <= SIM_CAP_CENTRE || rho <= 0.0) {
        cap_add(rule, 0.0, 0.0, 1.0);
        return;
    }
    if (code == SIM_CAP_DEG5) {
        /* Radon's degree-5 rule for the disk: centre 1/4, six at sqrt(2/3) r. */
        cap_add(rule, 0.0, 0.0, 0.25);
        for (int k = 0; k < 6; k++)
            cap_add(rule, rho * sqrt(2.0 / 3.0), k * M_PI / 3.0, 0.125);
        return;
    }
    int rings = code / SIM_CAP_RINGS(1);
    if (rings < 1)
        rings = 1;
    int per = 4 * rings + 4;
    while (rings * per > SIM_CAP_MAX) {
        rings--;
        per = 4 * rings + 4;
    }
    double s[SIM_GL_MAX], ws[SIM_GL_MAX];
    sim_gl(rings, 0.0, 1.0, s, ws);
    for (int i = 0; i < rings; i++) /* uniform in area: s = (r/rho)^2 */
        for (int j = 0; j < per; j++)
            cap_add(rule, rho * sqrt(s[i]), (j + 0.5 * (i & 1)) * 2.0 * M_PI / per, ws[i] / per);
}

void sim_cap_place(const sim_cap *rule, sim_vec c, sim_vec *dir)
{
    sim_vec u, v;
    sim_basis(c, &u, &v);
    for (int k = 0; k < rule->n; k++)
        dir[k] = sim_add(sim_scale(c, rule->cr[k]), sim_add(sim_scale(u, rule->su[k]), sim_scale(v, rule->sv[k])));
}

int sim_cap_code(double rho, double w, double per)
{
    if (rho <= 0.0)
        return SIM_CAP_CENTRE;
    /* The centre alone errs by about q^2/8 of the lobe's curvature term;
     * the degree-5 rule by about q^6. Rings, measured against 15 rings: a
     * gaussian (sigma 1 deg, caps of 0.5, 1 and 2 deg: q = 1, 2, 4) is
     * within 0.01 % of peak at ceil(q) + 1 rings, one ring fewer 0.2 to
     * 3 %; GGX alpha 0.1 (a peak twice as sharp as its tilt scale says)
     * with a 2 deg cap 0.07 % at ceil(q) + 1, 0.002 % at ceil(2q) + 1; a
     * table's kink (gauss 10 deg with nodes at 0, 2.5 and 5 deg, a 0.5 deg
     * cap: 0.16 % at 2 rings, 0.04 % at 3, 0.01 % at 4) as much. */
    double q = rho / fmax(w, 1e-9);
    if (q < 0.03)
        return SIM_CAP_CENTRE;
    if (q < 0.25)
        return SIM_CAP_DEG5;
    int rings = (int)ceil(fmin(2.0, fmax(1.0, per)) * q) + 1;
    if (rings > 15)
        rings = 15;
    return SIM_CAP_RINGS(rings);
}

/* Area of the intersection of two planar disks of radii a, b at distance d. */
static double lens_area(double d, double a, double b)
{
    if (d >= a + b)
        return 0.0;
    if (d <= fabs(a - b)) {
        double m = fmin(a, b);
        return M_PI * m * m;
    }
    double ca = (d * d + a * a - b * b) / (2 * d * a);
    double cb = (d * d + b * b - a * a) / (2 * d * b);
    ca = fmax(-1.0, fmin(1.0, ca));
    cb = fmax(-1.0, fmin(1.0, cb));
    double k = (-d + a + b) * (d + a - b) * (d - a + b) * (d + a + b);
    return a * a * acos(ca) + b * b * acos(cb) - 0.5 * sqrt(fmax(0.0, k));
}

double sim_cap_overlap(double dist, double rho, double delta)
{
    if (rho <= 0.0)
        return 0.0;
    if (delta <= 0.0)
        return dist <= rho * (1.0 + 1e-12) ? 1.0 : 0.0;
    return lens_area(dist, rho, delta) / (M_PI * delta * delta);
}
