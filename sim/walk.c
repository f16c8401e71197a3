/* walk.c - the microsurface random walk of Heitz et al. 2016 for a
 * dielectric boundary (walk.h says what it promises).
 *
 * Heights are uniform on [-1, 1]: C1(h) = (h + 1) / 2. A ray going along
 * wr from height h0 meets the microsurface above it with the masking of
 * Smith: it is unblocked up to height h with probability (C1(h0) /
 * C1(h))^Lambda(wr), Lambda of a downward direction being -1 - Lambda of
 * its reverse, so the next height is drawn in closed form, and an upward
 * ray leaves with probability C1(h0)^Lambda(wr) (Heitz et al. 2016, eq. 23
 * and their sampleHeight). Inside the glass the walk goes on on the mirror
 * image of the microsurface (heights and normals negated). The light is
 * always walked as arriving from the upper side: light from the glass is
 * walked in the frame mirrored in z, with the indices swapped.
 *
 * The families are not all slope-space ones (gauss and cauchy are in
 * tilt), so visible normals (density max(0, v.m) D(m) / norm) are drawn by
 * rejection: m from D(m) alone (the tilt from a tabulated CDF of
 * D(th) sin th, the azimuth uniform), kept with probability max(0, v.m) <=
 * 1. Exact but for the table, and no weights: each path carries the whole
 * of its energy, so what a walk conserves it conserves path by path. */
#include <math.h>
#include <stdio.h>

#include "fresnel.h"
#include "walk.h"

#define TRIES 100000 /* visible-normal draws before giving up (never seen: acceptance is about cos/G1) */

static double c1(double h) { return h <= -1.0 ? 0.0 : h >= 1.0 ? 1.0 : 0.5 * (h + 1.0); }
static double inv_c1(double u) { return u <= 0.0 ? -1.0 : u >= 1.0 ? 1.0 : 2.0 * u - 1.0; }

/* Smith's Lambda of a direction, signed: an upward one's, or for a
 * downward one -1 minus that of its reverse. */
static double lambda(const sim_walk *w, sim_vec d)
{
    return d.z > 0 ? sim_ndf_lambda(w->ndf, d.z) : -1.0 - sim_ndf_lambda(w->ndf, -d.z);
}

/* The next height along wr from h0 on the upper microsurface, or HUGE_VAL
 * when the ray leaves it. */
static double next_height(const sim_walk *w, sim_vec wr, double h0, double u)
{
    if (wr.z > 0.9999)
        return HUGE_VAL;
    if (wr.z < -0.9999)
        return inv_c1(u * c1(h0));
    if (fabs(wr.z) < 1e-4)
        return h0;
    double lam = lambda(w, wr);
    if (wr.z > 0) {
        double g1 = isinf(lam) ? 0.0 : pow(c1(h0), lam); /* it leaves unblocked */
        if (u >= 1.0 - g1) /* >=: with Lambda 0 (g1 1) it always leaves, u = 0 too */
            return HUGE_VAL;
    }
    return inv_c1(c1(h0) / pow(1.0 - u, 1.0 / lam));
}

/* A visible normal of the upper microsurface seen from v (of either sign
 * of v.z: see visible_density). */
static sim_vec visible_normal(const sim_walk *w, sim_vec v, gsl_rng *rng)
{
    for (int k = 0; k < TRIES; k++) {
        double u = gsl_rng_uniform(rng) * w->cdf[SIM_WALK_CDF];
        size_t lo = 0, hi = SIM_WALK_CDF;
        while (hi - lo > 1) { /* cdf[lo] <= u < cdf[hi] */
            size_t mid = (lo + hi) / 2;
            if (w->cdf[mid] <= u)
                lo = mid;
            else
                hi = mid;
        }
        double span = w->cdf[hi] - w->cdf[lo];
        double th = w->th[lo] + (span > 0 ? (u - w->cdf[lo]) / span : 0.5) * (w->th[hi] - w->th[lo]);
        double ph = 2.0 * M_PI * gsl_rng_uniform(rng);
        sim_vec m = sim_v(sin(th) * cos(ph), sin(th) * sin(ph), cos(th));
        if (gsl_rng_uniform(rng) < sim_dot(v, m))
            return m;
    }
    return sim_v(0.0, 0.0, 1.0);
}

int sim_walk_init(sim_walk *w, const sim_ndf *ndf, double n, char *err, size_t errlen)
{
    if (!ndf->shadowing) {
        snprintf(err, errlen, "the random walk needs shadowing on: the microsurface's heights follow from Smith's Lambda");
        return -1;
    }
    if (!(n > 1.0 && n <= 5.0)) {
        snprintf(err, errlen, "glass index %g out of (1, 5]", n);
        return -1;
    }
    w->ndf = ndf;
    w->n = n;
    /* half the nodes over the core (to eight typical tilts past a ring's
     * theta0), half over the tail: a lobe of a few hundredths of a degree
     * with a long tail (GGX, cauchy) is drawn as finely as a wide one */
    double top = fmin(ndf->tilt_max, 0.5 * M_PI), core = fmin(top, ndf->spec.theta0 + 8.0 * ndf->tilt_scale);
    int half = core < top ? SIM_WALK_CDF / 2 : SIM_WALK_CDF;
    w->th[0] = w->cdf[0] = 0.0;
    double prev = 0.0;
    for (int k = 1; k <= SIM_WALK_CDF; k++) {
        double th = k <= half ? core * k / half : core + (top - core) * (k - half) / (SIM_WALK_CDF - half);
        double f = sim_ndf_D_tilt(ndf, th) * sin(th);
        w->th[k] = th;
        w->cdf[k] = w->cdf[k - 1] + 0.5 * (prev + f) * (th - w->th[k - 1]);
        prev = f;
    }
    if (!(w->cdf[SIM_WALK_CDF] > 0.0) || !isfinite(w->cdf[SIM_WALK_CDF])) {
        snprintf(err, errlen, "the density has no mass to draw facet normals from");
        return -1;
    }
    return 0;
}

/* A path on the microsurface: its direction of travel, height, the side
 * it is on, and the frame (light from the glass is walked mirrored in z,
 * its indices swapped). */
typedef struct {
    sim_vec wr;
    double h, eta_up, eta_lo;
    int up, flip;
} path;

static path path_start(const sim_walk *w, sim_vec wi)
{
    int flip = wi.z < 0;
    return (path){sim_v(-wi.x, -wi.y, flip ? wi.z : -wi.z), 2.0 /* above every facet */, flip ? w->n : 1.0,
                  flip ? 1.0 : w->n, 1, flip};
}

/* A direction in the path's frame, or back out of it (its own inverse). */
static sim_vec path_frame(const path *p, sim_vec d) { return p->flip ? sim_v(d.x, d.y, -d.z) : d; }

/* The next facet's height along the path: 0 when the path leaves. */
static int path_meets(const sim_walk *w, path *p, gsl_rng *rng)
{
    double u = gsl_rng_uniform(rng);
    p->h = p->up ? next_height(w, p->wr, p->h, u) : -next_height(w, sim_neg(p->wr), -p->h, u);
    return !isinf(p->h);
}

/* Scatter at the facet met: a visible normal of the side the light is on,
 * reflection or refraction by Fresnel. */
static void path_scatter(const sim_walk *w, path *p, gsl_rng *rng)
{
    sim_vec v = sim_neg(p->wr), m = p->up ? visible_normal(w, v, rng) : sim_neg(visible_normal(w, sim_neg(v), rng));
    double eta_i = p->up ? p->eta_up : p->eta_lo, eta_t = p->up ? p->eta_lo : p->eta_up;
    double c = fmax(sim_dot(v, m), 1e-12); /* <= 0 only from the table's last draw: a normal it could not find */
    if (gsl_rng_uniform(rng) < sim_fresnel(c, eta_i, eta_t))
        p->wr = sim_add(sim_neg(v), sim_scale(m, 2.0 * c));
    else {
        double e = eta_i / eta_t, k = 1.0 - e * e * (1.0 - c * c); /* k >= 0: F < 1 */
        p->wr = sim_unit(sim_add(sim_scale(v, -e), sim_scale(m, e * c - sqrt(fmax(0.0, k)))));
        p->up = !p->up;
    }
}

int sim_walk_sample(const sim_walk *w, sim_vec wi, gsl_rng *rng, int max_order, sim_vec *wo)
{
    path p = path_start(w, wi);
    for (int order = 0;; order++) {
        if (!path_meets(w, &p, rng)) {
            *wo = path_frame(&p, p.wr);
            return order;
        }
        if (order == max_order)
            return 0;
        path_scatter(w, &p, rng);
    }
}

/* Masking of the way out along d (pointing away) from height h of the
 * upper microsurface: C1(h)^Lambda(d), 0 for a downward d. */
static double leaves(const sim_walk *w, sim_vec d, double h)
{
    if (d.z <= 0.0)
        return 0.0;
    if (d.z > 0.9999)
        return 1.0;
    double lam = lambda(w, d);
    return isinf(lam) ? 0.0 : pow(c1(h), lam);
}

/* The visible-normal density of the upper microsurface seen from v at m:
 * max(0, v.m) D(m) / (v.z (1 + Lambda(v))), Lambda signed, so that a ray
 * going up inside the bumps (v.z < 0: the light inside the glass, walked
 * on the mirror image) sees the flanks facing it, normalised by
 * |v.z| Lambda(-v). */
static double visible_density(const sim_walk *w, sim_vec v, sim_vec m)
{
    double vm = sim_dot(v, m), norm = v.z * (1.0 + lambda(w, v));
    if (vm <= 0.0 || m.z <= 0.0 || !(norm > 0.0) || !isfinite(norm))
        return 0.0;
    return vm * sim_ndf_D(w->ndf, m.z) / norm;
}

/* The phase function (1/sr) from v (pointing back along the arriving
 * light) to wo at a facet of the side up says, indices eta_i (this side)
 * and eta_t (the other). */
static double phase(const sim_walk *w, sim_vec v, sim_vec wo, int up, double eta_i, double eta_t)
{
    double s = up ? 1.0 : -1.0; /* the lower microsurface is the upper one negated */
    if (wo.z * s > 0.0) { /* reflection */
        sim_vec h = sim_unit(sim_add(v, wo));
        double c = sim_dot(v, h);
        if (c <= 0.0)
            return 0.0;
        return 0.25 * visible_density(w, sim_scale(v, s), sim_scale(h, s)) / c * sim_fresnel(c, eta_i, eta_t);
    }
    double e = eta_t / eta_i;
    sim_vec h = sim_add(v, sim_scale(wo, e));
    double hl = sim_norm(h);
    if (hl < 1e-12)
        return 0.0;
    h = sim_scale(h, (h.z * s > 0 ? 1.0 : -1.0) / hl); /* toward the side the light is on */
    double c = sim_dot(v, h), oc = sim_dot(wo, h);
    if (c <= 0.0 || oc >= 0.0)
        return 0.0;
    double den = c + e * oc, F = sim_fresnel(c, eta_i, eta_t);
    return e * e * (1.0 - F) * visible_density(w, sim_scale(v, s), sim_scale(h, s)) * -oc / (den * den);
}

double sim_walk_eval(const sim_walk *w, sim_vec wi, sim_vec wo, gsl_rng *rng, int order, int max_order)
{
    path p = path_start(w, wi);
    sim_vec o = path_frame(&p, wo);
    double sum = 0.0;
    for (int k = 1; k <= max_order && (!order || k <= order) && path_meets(w, &p, rng); k++) {
        if (!order || k == order) { /* next-event estimate: scattered toward o here, and out unmasked */
            double eta_i = p.up ? p.eta_up : p.eta_lo, eta_t = p.up ? p.eta_lo : p.eta_up;
            double out = o.z > 0 ? leaves(w, o, p.h) : leaves(w, sim_neg(o), -p.h);
            double est = phase(w, sim_neg(p.wr), o, p.up, eta_i, eta_t) * out;
            if (isfinite(est))
                sum += est;
        }
        path_scatter(w, &p, rng);
    }
    return sum;
}
