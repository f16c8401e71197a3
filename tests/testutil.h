/* testutil.h - helpers shared by the simulator tests: plans, runs, and a
 * hemisphere integral of the plate's BSDF that is independent of the
 * engines' own bookkeeping (polar rings around a lobe centre, Gauss-Legendre
 * in the ring radius, panels graded toward the lobe). */
#ifndef TESTUTIL_H
#define TESTUTIL_H

#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "geom.h"
#include "quad.h"
#include "sim.h"

#define DEG (M_PI / 180.0)

static inline sim_scene tu_scene(void)
{
    sim_scene s;
    sim_scene_default(&s);
    return s;
}

/* The tests' own uniform numbers in [0, 1) (xorshift64), independent of
 * the library's generator. */
static inline double tu_uniform(unsigned long long *x)
{
    *x ^= *x << 13;
    *x ^= *x >> 7;
    *x ^= *x << 17;
    return (*x >> 11) * (1.0 / 9007199254740992.0);
}

/* The sanitizer build runs each test on lighter data (GONIO_TEST_LIGHT=1
 * from tests/run.sh): it checks memory and undefined behaviour, the
 * release build checks the statistics. */
static inline int tu_light(void)
{
    const char *v = getenv("GONIO_TEST_LIGHT");
    return v && *v;
}

/* Run and fail the test on error. */
static inline sim_result tu_run(const sim_scene *s, const sim_opts *o, const sim_point *p, size_t n)
{
    sim_result r;
    char err[SIM_ERRLEN];
    int rc = sim_run(s, o, p, n, &r, err, sizeof err);
    if (rc)
        fail_msg("sim_run: %s", err);
    return r;
}

/* Points of one curve: side, incidence (deg), angles a0..a1 step da (deg). */
static inline size_t tu_curve(sim_point *p, sim_side side, double ti, double a0, double a1, double da)
{
    size_t k = 0;
    for (double a = a0; a <= a1 + 1e-9; a += da)
        p[k++] = (sim_point){side, ti * DEG, a * DEG, 0.0};
    return k;
}

/* The largest |v - ref| over curves of per consecutive points, each in
 * units of its curve's peak of ref, with the worst point in *at. Points on
 * R within delta of the specular direction (a rough back's delta; delta < 0:
 * none) count in neither the peak nor the error. */
static inline int tu_in_delta(const sim_point *q, double delta)
{
    return q->side == SIM_SIDE_R && fabs(q->theta_s - q->theta_i) <= delta;
}

static inline double tu_error_of_peak(const sim_point *p, const double *v, const double *ref, size_t n, size_t per,
                                      double delta, size_t *at)
{
    double worst = 0.0;
    *at = 0;
    for (size_t c0 = 0; c0 < n; c0 += per) {
        double peak = 0.0;
        for (size_t k = c0; k < c0 + per; k++)
            if (!tu_in_delta(&p[k], delta))
                peak = fmax(peak, ref[k]);
        for (size_t k = c0; k < c0 + per; k++)
            if (!tu_in_delta(&p[k], delta) && fabs(v[k] - ref[k]) / peak > worst) {
                worst = fabs(v[k] - ref[k]) / peak;
                *at = k;
            }
    }
    return worst;
}

/* Direction (sample frame) -> the point that predicts it on a side. */
static inline sim_point tu_point_of(sim_vec w, double ti, sim_side side)
{
    /* omega_o = (-sin ts cos phi, -sin ts sin phi, +-cos ts) with ts >= 0 */
    double ts = acos(fmin(1.0, fabs(w.z)));
    double phi = atan2(-w.y, -w.x);
    if (ts < 1e-12)
        phi = 0.0;
    return (sim_point){side, ti, ts, phi};
}

/* Ring radii around a lobe centre: doubling from w, with the centre's
 * horizon (pi/2) as a breakpoint since integrands are cut there. */
static inline int tu_ring_breaks(double w, double *br)
{
    int nb = 0;
    br[nb++] = 0.0;
    for (double r = w; r < M_PI; r *= 2.0)
        if (fabs(r - 0.5 * M_PI) > 1e-9)
            br[nb++] = r;
    br[nb++] = M_PI;
    for (int i = 1; i < nb; i++)
        if (br[i - 1] < 0.5 * M_PI && br[i] > 0.5 * M_PI) {
            memmove(br + i + 1, br + i, sizeof(double) * (size_t)(nb - i));
            br[i] = 0.5 * M_PI;
            nb++;
            break;
        }
    return nb;
}

/* Collects the ring nodes of one hemisphere as plate points to evaluate. */
struct tu_collect { sim_point *p; double *wt; size_t k; double ti; sim_side side; };

static inline double tu_sphere(double (*f)(sim_vec d, double wt, void *ctx), void *ctx, sim_vec c, double w,
                               int n_r, int n_psi);

static inline double tu_collect_fn(sim_vec d, double wt, void *vp)
{
    struct tu_collect *c = vp;
    int down = c->side == SIM_SIDE_T;
    if ((down ? -d.z : d.z) <= 1e-9 || fabs(d.z) > 1.0)
        return 0.0; /* other hemisphere: no light there */
    c->p[c->k] = tu_point_of(d, c->ti, c->side);
    if (fabs(c->p[c->k].theta_s) >= 0.5 * M_PI - 1e-9)
        return 0.0;
    c->wt[c->k++] = wt * fabs(d.z);
    return 0.0;
}

/* Integral of bsdf |cos| over one hemisphere (point detector), in rings of
 * radius r around centre c: r in panels graded from width w, psi uniform. */
static inline double tu_hemisphere(const sim_scene *s0, const sim_opts *o, double ti, sim_side side, sim_vec c,
                                   double w, int n_r, int n_psi)
{
    sim_scene s = *s0;
    s.detector = 0.0;
    s.divergence = 0.0;
    size_t cap = 40 * (size_t)n_r * n_psi;
    struct tu_collect col = {malloc(sizeof(sim_point) * cap), malloc(sizeof(double) * cap), 0, ti, side};
    assert_non_null(col.p);
    assert_non_null(col.wt);
    tu_sphere(tu_collect_fn, &col, c, w, n_r, n_psi);
    sim_result r = tu_run(&s, o, col.p, col.k);
    double sum = 0.0;
    for (size_t i = 0; i < col.k; i++)
        sum += col.wt[i] * r.bsdf[i];
    sim_result_free(&r);
    free(col.p);
    free(col.wt);
    return sum;
}

/* Straight-through (T) or mirror (R) direction of incidence ti. */
static inline sim_vec tu_specular(double ti, sim_side side)
{
    return sim_scatter_dir(ti, 0.0, side == SIM_SIDE_T);
}

#endif

/* Integral of f(d) over the sphere in rings around c; f gets each node's
 * weight too and returns 0 where it has nothing. */
static inline double tu_sphere(double (*f)(sim_vec d, double wt, void *ctx), void *ctx, sim_vec c, double w,
                               int n_r, int n_psi)
{
    double br[40], x[SIM_GL_MAX], xw[SIM_GL_MAX];
    int nb = tu_ring_breaks(w, br);
    sim_vec u, v;
    sim_basis(c, &u, &v);
    double sum = 0.0;
    for (int b = 0; b + 1 < nb; b++) {
        sim_gl(n_r, br[b], br[b + 1], x, xw);
        for (int i = 0; i < n_r; i++)
            for (int j = 0; j < n_psi; j++) {
                double psi = (j + 0.5) * 2.0 * M_PI / n_psi;
                sim_vec d = sim_add(sim_scale(c, cos(x[i])),
                                    sim_add(sim_scale(u, sin(x[i]) * cos(psi)), sim_scale(v, sin(x[i]) * sin(psi))));
                double wt = xw[i] * sin(x[i]) * 2.0 * M_PI / n_psi;
                sum += wt * f(d, wt, ctx);
            }
    }
    return sum;
}
