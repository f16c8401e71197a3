/* sim.c - the simulator's front door: scene checks, grouping the plan by
 * incidence, engine dispatch, and the last guard that no value leaving the
 * library is NaN or negative. */
#include "sim.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ndf.h"
#include "plate.h"
#include "sim_plan.h"

#define DEG (M_PI / 180.0)

const char *sim_shadowing_name(int shadowing)
{
    static const char *name[] = {"off", "separable", "correlated"};
    return shadowing >= SIM_SHADOW_OFF && shadowing <= SIM_SHADOW_CORRELATED ? name[shadowing] : "unknown";
}

const char *sim_scattering_name(int scattering)
{
    return scattering == SIM_SCATTER_SINGLE ? "single" : scattering == SIM_SCATTER_MULTIPLE ? "multiple" : "unknown";
}

void sim_scene_default(sim_scene *s)
{
    memset(s, 0, sizeof *s);
    s->n = 1.5;
    s->thickness = 2.0;
    s->absorption = 0.0;
    s->rough = SIM_ROUGH_BACK;
    s->ndf.family = SIM_NDF_GAUSS;
    s->ndf.width = 10.0 * DEG;
    s->shadowing = 1;
    s->detector = 0.5 * DEG;
    s->divergence = 0.0;
}

int sim_scene_check(const sim_scene *s, char *err, size_t errlen)
{
    if (!(s->n > 1.0) || !(s->n <= 5.0)) {
        snprintf(err, errlen, "n = %g out of range (1, 5]", s->n);
        return -1;
    }
    if (!(s->thickness > 0.0) || !(s->thickness <= 1000.0)) {
        snprintf(err, errlen, "thickness = %g mm out of range (0, 1000]", s->thickness);
        return -1;
    }
    if (!(s->absorption >= 0.0) || !(s->absorption <= 1e3)) {
        snprintf(err, errlen, "absorption = %g /mm out of range [0, 1000]", s->absorption);
        return -1;
    }
    if (s->rough != SIM_ROUGH_BACK && s->rough != SIM_ROUGH_FRONT) {
        snprintf(err, errlen, "rough face must be back or front");
        return -1;
    }
    if (!(s->detector >= 0.0) || !(s->detector <= 10.0 * DEG)) {
        snprintf(err, errlen, "detector radius %g deg out of range [0, 10]", s->detector / DEG);
        return -1;
    }
    if (!(s->divergence >= 0.0) || !(s->divergence <= 5.0 * DEG)) {
        snprintf(err, errlen, "divergence %g deg out of range [0, 5]", s->divergence / DEG);
        return -1;
    }
    if (s->scattering != SIM_SCATTER_SINGLE && s->scattering != SIM_SCATTER_MULTIPLE) {
        snprintf(err, errlen, "scattering must be single or multiple");
        return -1;
    }
    if (s->shadowing != SIM_SHADOW_OFF && s->shadowing != SIM_SHADOW_SEPARABLE && s->shadowing != SIM_SHADOW_CORRELATED) {
        snprintf(err, errlen, "shadowing must be separable, correlated or off");
        return -1;
    }
    if (s->scattering == SIM_SCATTER_MULTIPLE && s->shadowing != SIM_SHADOW_CORRELATED) {
        snprintf(err, errlen, "multiple scattering needs correlated shadowing: the random walk's facets have "
                              "heights, and its first order is the height-correlated form (shadowing %s)",
                 sim_shadowing_name(s->shadowing));
        return -1;
    }
    return 0;
}

int sim_points_check(const sim_point *p, size_t n, char *err, size_t errlen)
{
    for (size_t i = 0; i < n; i++) {
        if (!(p[i].theta_i >= 0.0) || !(p[i].theta_i < 0.5 * M_PI)) {
            snprintf(err, errlen, "point %zu: incidence %g deg out of range [0, 90)", i + 1, p[i].theta_i / DEG);
            return -1;
        }
        if (!(fabs(p[i].theta_s) < 0.5 * M_PI) || !isfinite(p[i].phi)) {
            snprintf(err, errlen, "point %zu: scattering angle %g deg out of range (-90, 90)", i + 1,
                     p[i].theta_s / DEG);
            return -1;
        }
        if (p[i].side != SIM_SIDE_T && p[i].side != SIM_SIDE_R) {
            snprintf(err, errlen, "point %zu: side must be T or R", i + 1);
            return -1;
        }
    }
    return 0;
}

/* Order of the points by incidence (stable), so engines see groups. */
typedef struct { double ti; size_t i; } order_key;

static int cmp_key(const void *a, const void *b)
{
    const order_key *x = a, *y = b;
    if (x->ti != y->ti)
        return x->ti < y->ti ? -1 : 1;
    return (x->i > y->i) - (x->i < y->i);
}

static size_t *incidence_order(const sim_point *p, size_t n)
{
    size_t m = n ? n : 1;
    size_t *idx = malloc(sizeof(size_t) * m);
    order_key *k = malloc(sizeof(order_key) * m);
    if (!idx || !k) {
        free(idx);
        free(k);
        return NULL;
    }
    for (size_t i = 0; i < n; i++)
        k[i] = (order_key){p[i].theta_i, i};
    qsort(k, n, sizeof *k, cmp_key);
    for (size_t i = 0; i < n; i++)
        idx[i] = k[i].i;
    free(k);
    return idx;
}

void sim_result_free(sim_result *r)
{
    free(r->bsdf);
    free(r->std);
    free(r->energy);
    memset(r, 0, sizeof *r);
}

sim_fast_opts sim_fast_resolve(const sim_scene *s, const sim_fast_opts *user)
{
    if (plan_needs_v1(s))
        return sim_fast_resolve_v1(s, user);
    return sim_fast_overlay(sim_fast_defaults(s), user);
}

/* n times s, at least lo. */
static int scaled(int n, double s, int lo)
{
    int v = (int)ceil(n * s - 1e-9);
    return v < lo ? lo : v;
}

sim_fast_opts sim_fast_overlay(sim_fast_opts f, const sim_fast_opts *user)
{
    if (user->scale > 0.0 && user->scale != 1.0) {
        double s = user->scale;
        f.n_mu = scaled(f.n_mu, s, 4);
        f.n_phi = scaled(f.n_phi, s, 2);
        f.n_out = scaled(f.n_out, s, 8);
        f.n_tilt = scaled(f.n_tilt, s, 2);
        f.n_psi = f.n_psi ? scaled(f.n_psi, s, 8) : 0;
    }
    f.scale = 0.0;
    if (user->n_mu) f.n_mu = user->n_mu;
    if (user->n_phi) f.n_phi = user->n_phi;
    if (user->n_out) f.n_out = user->n_out;
    if (user->n_tilt) f.n_tilt = user->n_tilt;
    if (user->det_rule) f.det_rule = user->det_rule;
    if (user->beam_rule) f.beam_rule = user->beam_rule;
    if (user->tol > 0) f.tol = user->tol;
    if (user->splat) f.splat = user->splat;
    if (user->n_psi) f.n_psi = user->n_psi;
    if (user->orders) f.orders = user->orders;
    return f;
}

int sim_run(const sim_scene *s, const sim_opts *o, const sim_point *pts, size_t n, sim_result *res,
            char *err, size_t errlen)
{
    memset(res, 0, sizeof *res);
    if (sim_scene_check(s, err, errlen) || sim_points_check(pts, n, err, errlen))
        return -1;
    sim_ndf ndf;
    if (sim_ndf_init(&ndf, &s->ndf, s->shadowing, err, errlen))
        return -1;
    size_t m = n ? n : 1;
    size_t *idx = incidence_order(pts, n);
    sim_point *sp = malloc(sizeof(sim_point) * m);
    double *v = malloc(sizeof(double) * m), *sd = calloc(m, sizeof(double));
    res->bsdf = malloc(sizeof(double) * m);
    res->energy = calloc(m, sizeof(sim_energy));
    int rc = -1;
    if (!idx || !sp || !v || !sd || !res->bsdf || !res->energy) {
        snprintf(err, errlen, "out of memory");
        goto done;
    }
    for (size_t i = 0; i < n; i++)
        sp[i] = pts[idx[i]];
    sim_result tmp = {.n = n, .bsdf = v, .std = sd, .energy = res->energy};
    if (o->engine == SIM_ENGINE_MC)
        rc = sim_mc_run(s, o, &ndf, sp, n, &tmp, err, errlen);
    else {
        sim_fast_opts fo = o->fast; /* each engine resolves its own defaults */
        {
            sim_plan *pl;
            rc = sim_plan_direct(s, sp, n, &fo, &pl, err, errlen);
            if (rc == 0) {
                rc = sim_plan_eval(pl, &s->ndf, v, tmp.energy, err, errlen);
                tmp.n_energy = (size_t)pl->n_inc;
                sim_plan_free(pl);
            }
        }
    }
    if (rc)
        goto done;
    res->n = n;
    res->n_energy = tmp.n_energy;
    for (size_t i = 0; i < n; i++) {
        if (!isfinite(v[i]) || v[i] < 0.0 || !isfinite(sd[i])) {
            snprintf(err, errlen, "internal error: invalid value %g at point %zu", v[i], idx[i] + 1);
            rc = -1;
            goto done;
        }
        res->bsdf[idx[i]] = v[i];
    }
    if (o->engine == SIM_ENGINE_MC) {
        res->std = malloc(sizeof(double) * m);
        if (!res->std) {
            snprintf(err, errlen, "out of memory");
            rc = -1;
            goto done;
        }
        for (size_t i = 0; i < n; i++)
            res->std[idx[i]] = sd[i];
    }
done:
    if (rc)
        sim_result_free(res);
    sim_ndf_free(&ndf);
    free(idx);
    free(sp);
    free(v);
    free(sd);
    return rc;
}
