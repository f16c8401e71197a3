/* families.c - the table of density families (family.h) and each one's
 * shape, support, masking and start rules. A new family: its functions
 * here, a row in the table, an enum value in sim.h. */
#include "family.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define DEG (M_PI / 180.0)

/* ---- gauss: D ~ exp(-(th - th0)^2 / (2 sigma^2)) ---- */

static double gauss_shape(double th, double c, double w, double th0)
{
    (void)c;
    double u = (th - th0) / w;
    return exp(-0.5 * u * u);
}

/* exp(-u^2 / 2) < 1e-15 beyond u = 8.3 */
static double gauss_support(double w, double th0) { return th0 + 8.4 * w; }

/* half height at u = sqrt(2 ln 2) */
static double gauss_guess(double hwhm) { return hwhm / sqrt(2.0 * log(2.0)); }

/* ---- cauchy: D ~ 1 / (1 + ((th - th0) / gamma)^2) ---- */

static double cauchy_shape(double th, double c, double w, double th0)
{
    (void)c;
    double u = (th - th0) / w;
    return 1.0 / (1.0 + u * u);
}

static double cauchy_guess(double hwhm) { return hwhm; }

/* ---- beckmann: D = exp(-tan^2 / alpha^2) / (pi alpha^2 cos^4) ---- */

static double beckmann_shape(double th, double c, double a, double th0)
{
    (void)th;
    (void)th0;
    double s2 = 1.0 - c * c, a2 = a * a;
    if (c * c * a2 * 700.0 < s2) /* exp underflows: exactly 0, and no 0/0 at grazing */
        return 0.0;
    return exp(-s2 / (c * c * a2)) / (M_PI * a2 * c * c * c * c);
}

/* exp(-tan^2 / alpha^2) < 1e-15 beyond tan = 5.9 alpha */
static double beckmann_support(double a, double th0)
{
    (void)th0;
    return atan(5.9 * a);
}

static double beckmann_lambda(double a, double t)
{
    double x = 1.0 / (a * t);
    return x > 26.0 ? 0.0 : 0.5 * (erf(x) - 1.0) + exp(-x * x) / (2.0 * x * sqrt(M_PI));
}

/* exp(-tan^2 / alpha^2) halves at tan = alpha sqrt(ln 2) */
static double beckmann_guess(double hwhm) { return tan(hwhm) / sqrt(log(2.0)); }

/* ---- ggx: D = alpha^2 / (pi (alpha^2 cos^2 + sin^2)^2) ---- */

static double ggx_shape(double th, double c, double a, double th0)
{
    (void)th;
    (void)th0;
    double a2 = a * a, u = a2 * c * c + (1.0 - c * c);
    return a2 / (M_PI * u * u);
}

static double ggx_lambda(double a, double t) { return 0.5 * (-1.0 + sqrt(1.0 + a * a * t * t)); }

/* (alpha^2 + tan^2)^-2 halves at tan = alpha sqrt(sqrt 2 - 1) */
static double ggx_guess(double hwhm) { return tan(hwhm) / sqrt(sqrt(2.0) - 1.0); }

/* ---- shared ---- */

static double angle_tilt(double w) { return w; }
static double slope_tilt(double a) { return atan(a); }

/* Widths as angles: a SPEC up to 90 deg, the fit from 0.02 to 60 deg (a
 * lobe narrower than the finest detector, wider than anything still a
 * lobe); slopes: a SPEC up to alpha 100, the fit from 5e-4 to 3. theta0:
 * the fit up to 60 deg. */
static const sim_family table[] = {
    {SIM_NDF_GAUSS, "gauss", "sigma", SIM_WIDTH_ANGLE, 90.0 * DEG, 0.02 * DEG, 60.0 * DEG, 60.0 * DEG,
     gauss_shape, gauss_support, NULL, angle_tilt, gauss_guess},
    {SIM_NDF_CAUCHY, "cauchy", "gamma", SIM_WIDTH_ANGLE, 90.0 * DEG, 0.02 * DEG, 60.0 * DEG, 60.0 * DEG,
     cauchy_shape, NULL, NULL, angle_tilt, cauchy_guess},
    {SIM_NDF_BECKMANN, "beckmann", "alpha", SIM_WIDTH_SLOPE, 100.0, 5e-4, 3.0, 0.0,
     beckmann_shape, beckmann_support, beckmann_lambda, slope_tilt, beckmann_guess},
    {SIM_NDF_GGX, "ggx", "alpha", SIM_WIDTH_SLOPE, 100.0, 5e-4, 3.0, 0.0,
     ggx_shape, NULL, ggx_lambda, slope_tilt, ggx_guess},
};
#define N_FAMILIES ((int)(sizeof table / sizeof table[0]))

int sim_family_count(void) { return N_FAMILIES; }

const sim_family *sim_family_at(int i)
{
    return i >= 0 && i < N_FAMILIES ? &table[i] : NULL;
}

const sim_family *sim_family_of(sim_ndf_family id)
{
    for (int i = 0; i < N_FAMILIES; i++)
        if (table[i].id == id)
            return &table[i];
    return NULL;
}

const sim_family *sim_family_find(const char *name)
{
    for (int i = 0; name && i < N_FAMILIES; i++)
        if (!strcmp(table[i].name, name))
            return &table[i];
    return NULL;
}

const char *sim_family_list(char *buf, size_t len, const char *sep)
{
    size_t k = 0;
    if (len == 0)
        return buf;
    buf[0] = '\0';
    for (int i = 0; i < N_FAMILIES && k < len; i++) {
        int w = snprintf(buf + k, len - k, "%s%s", i ? sep : "", table[i].name);
        if (w < 0)
            break;
        k += (size_t)w;
    }
    return buf;
}
