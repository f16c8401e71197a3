/* engine_mc.c - the Monte Carlo reference engine.
 *
 * Its own plate code: photons are traced through the plate one event at a
 * time (Fresnel at the polished face by weight splitting, the rough face by
 * sampling a facet normal from D and choosing reflection or refraction by
 * Fresnel, absorption per traverse, Russian roulette for weak photons).
 * At every rough-face event a next-event estimate goes to each detector
 * (a random direction inside the aperture, through the polished face where
 * the detector is on that side), so point-like apertures work. The only
 * delta, the first-surface reflection of a rough-back plate, is tallied
 * where its exit direction falls in an aperture. Energy is counted by where
 * the photons go, independently of the estimates.
 *
 * With multiple scattering (scene.scattering) the rough face is the
 * random walk on its microsurface (sim/walk.h): a photon's next direction
 * is the walk's exit, with its whole weight (nothing is lost between
 * facets), and each next-event estimate is one walk's evaluation toward
 * the detector (unbiased, every order). */
#include <gsl/gsl_rng.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fresnel.h"
#include "plate.h"
#include "walk.h"

#define MAX_EVENTS 100000
#define ROULETTE 0.01
#define WEIGHT_MAX 1e6 /* no photon of a face that keeps energy gets this heavy */
#define WALK_ORDERS 1000 /* facets a walk may meet before it is cut (its light counted lost) */

typedef struct {
    const sim_scene *s;
    sim_rough rough;
    sim_walk *walk;          /* multiple scattering: the face's random walk; NULL for single */
    const sim_point *pts;
    size_t n;
    sim_vec *centre, *u, *v; /* detector centres and their bases */
    double *tmp;             /* this photon's estimates */
    gsl_rng *rng;            /* &rng_own */
    gsl_rng rng_own;
    sim_energy e;
    int runaway; /* a photon outgrew WEIGHT_MAX or MAX_EVENTS */
} mc_ctx;

static sim_vec cap_sample(sim_vec c, sim_vec u, sim_vec v, double rho, double x1, double x2)
{
    if (rho <= 0.0)
        return c;
    double ct = 1.0 - x1 * (1.0 - cos(rho)), st = sqrt(fmax(0.0, 1.0 - ct * ct)), p = 2.0 * M_PI * x2;
    return sim_add(sim_scale(c, ct), sim_add(sim_scale(u, st * cos(p)), sim_scale(v, st * sin(p))));
}

/* The face's BSDF from wi toward d: the closed form, or with multiple
 * scattering one walk's estimate of it (its mean is the BSDF). */
static double face_bsdf(mc_ctx *c, sim_vec wi, sim_vec d)
{
    if (!c->walk)
        return sim_rough_bsdf(&c->rough, wi, d);
    return fabs(d.z) > 0 ? sim_walk_eval(c->walk, wi, d, c->rng, 0, WALK_ORDERS) / fabs(d.z) : 0.0;
}

/* Next-event estimates from a rough-face event with Walter wi, weight w. */
static void next_event(mc_ctx *c, sim_vec wi, double w)
{
    const sim_scene *s = c->s;
    double x1 = gsl_rng_uniform(c->rng), x2 = gsl_rng_uniform(c->rng);
    for (size_t k = 0; k < c->n; k++) {
        sim_vec o = cap_sample(c->centre[k], c->u[k], c->v[k], s->detector, x1, x2);
        sim_vec d = plate_to_local(s, o);
        double f;
        if (plate_side_of(s, c->pts[k].side) == PLATE_SIDE_A)
            f = d.z > 0 ? face_bsdf(c, wi, d) : 0.0;
        else {
            if (d.z >= 0)
                continue;
            /* leave through the polished face: the glass direction that
             * refracts into d, and the radiance it loses on the way */
            double gx = d.x / s->n, gy = d.y / s->n, gz = sqrt(fmax(0.0, 1.0 - gx * gx - gy * gy));
            f = face_bsdf(c, wi, sim_v(gx, gy, -gz));
            f *= (1.0 - sim_fresnel(gz, s->n, 1.0)) * plate_atten(s, gz) / (s->n * s->n);
        }
        c->tmp[k] += w * f * fabs(o.z) / fabs(c->centre[k].z);
    }
}

/* The first-surface reflection of the beam (rough back only): a delta. */
static void delta_tally(mc_ctx *c, sim_vec beam_local, double w)
{
    const sim_scene *s = c->s;
    if (s->detector <= 0.0)
        return;
    sim_vec out = plate_to_local(s, sim_v(beam_local.x, beam_local.y, -beam_local.z)); /* back to sample frame */
    double omega = 2.0 * M_PI * (1.0 - cos(s->detector));
    for (size_t k = 0; k < c->n; k++)
        if (plate_side_of(s, c->pts[k].side) == PLATE_SIDE_P &&
            sim_angle(out, c->centre[k]) <= s->detector)
            c->tmp[k] += w / (omega * fabs(c->centre[k].z));
}

/* The photon's way out of a rough-face event: 0 when it carries no light
 * on (masked: the single-scattering loss; or a walk cut at WALK_ORDERS). */
static int next_direction_single(mc_ctx *c, sim_vec wi, sim_vec *o, double *wt)
{
    double u[3] = {gsl_rng_uniform(c->rng), gsl_rng_uniform(c->rng), gsl_rng_uniform(c->rng)};
    return sim_rough_sample(&c->rough, wi, u, o, wt);
}
static int next_direction_walk(mc_ctx *c, sim_vec wi, sim_vec *o)
{
    return sim_walk_sample(c->walk, wi, c->rng, WALK_ORDERS, o) > 0;
}

static void trace_photon(mc_ctx *c, sim_vec beam)
{
    const sim_scene *s = c->s;
    sim_vec b = plate_to_local(s, beam), wi;
    double w = 1.0;
    if (s->rough == SIM_ROUGH_BACK) {
        double F = sim_fresnel(b.z, 1.0, s->n);
        delta_tally(c, b, F);
        c->e.r += F;
        w = 1.0 - F;
        double gx = b.x / s->n, gy = b.y / s->n, gz = sqrt(fmax(0.0, 1.0 - gx * gx - gy * gy));
        double a = plate_atten(s, gz);
        c->e.absorbed += w * (1.0 - a);
        w *= a;
        wi = sim_v(-gx, -gy, -gz);
    } else
        wi = sim_neg(b);
    double *out_a = s->rough == SIM_ROUGH_BACK ? &c->e.t : &c->e.r;
    double *out_p = s->rough == SIM_ROUGH_BACK ? &c->e.r : &c->e.t;
    for (int ev = 0; ev < MAX_EVENTS && w > 0.0; ev++) {
        c->e.orders = ev + 1 > c->e.orders ? ev + 1 : c->e.orders;
        next_event(c, wi, w);
        sim_vec o;
        double wt = 1.0;
        if (!(c->walk ? next_direction_walk(c, wi, &o) : next_direction_single(c, wi, &o, &wt))) {
            c->e.lost += w;
            return;
        }
        c->e.lost += w - w * wt; /* in expectation: the face's single-scattering loss */
        w *= wt;
        if (w > WEIGHT_MAX) {
            c->runaway = 1;
            return;
        }
        if (o.z > 0.0) { /* out into the rough face's air */
            *out_a += w;
            return;
        }
        double mu = -o.z, a = plate_atten(s, mu);
        c->e.absorbed += w * (1.0 - a);
        w *= a;
        double F = sim_fresnel(mu, s->n, 1.0);
        *out_p += w * (1.0 - F);
        w *= F;
        c->e.absorbed += w * (1.0 - a);
        w *= a;
        wi = sim_v(-o.x, -o.y, -mu); /* mirrored by the polished face, seen from the rough face */
        if (w < ROULETTE) {
            if (gsl_rng_uniform(c->rng) * ROULETTE > w)
                return;
            w = ROULETTE;
        }
    }
    if (w > 0.0)
        c->runaway = 1;
}

static int run_group(mc_ctx *c, const sim_opts *o, double ti, double *bsdf, double *stdv, int gidx)
{
    const sim_scene *s = c->s;
    long N = o->samples > 0 ? o->samples : 200000;
    double *sum = calloc(c->n * 2, sizeof(double));
    if (!sum)
        return -1;
    double *sum2 = sum + c->n;
    gsl_rng_set(c->rng, (o->seed ? o->seed : 1) * 1000003ul + (unsigned long)gidx * 7919ul);
    sim_vec beam = sim_neg(sim_incident_dir(ti)), bu, bv;
    sim_basis(beam, &bu, &bv);
    memset(&c->e, 0, sizeof c->e);
    for (long p = 0; p < N; p++) {
        memset(c->tmp, 0, c->n * sizeof(double));
        double x1 = gsl_rng_uniform(c->rng), x2 = gsl_rng_uniform(c->rng);
        trace_photon(c, cap_sample(beam, bu, bv, s->divergence, x1, x2));
        for (size_t k = 0; k < c->n; k++) {
            sum[k] += c->tmp[k];
            sum2[k] += c->tmp[k] * c->tmp[k];
        }
    }
    for (size_t k = 0; k < c->n; k++) {
        double m = sum[k] / N, var = (sum2[k] / N - m * m) / (N > 1 ? N - 1 : 1);
        bsdf[k] = m;
        stdv[k] = sqrt(fmax(0.0, var));
    }
    c->e.theta_i = ti;
    c->e.r /= N;
    c->e.t /= N;
    c->e.absorbed /= N;
    c->e.lost /= N;
    free(sum);
    return 0;
}

int sim_mc_run(const sim_scene *s, const sim_opts *o, sim_ndf *ndf, const sim_point *pts, size_t n,
               sim_result *res, char *err, size_t errlen)
{
    if (sim_ndf_prepare_sampling(ndf, err, errlen))
        return -1;
    mc_ctx c;
    memset(&c, 0, sizeof c);
    c.s = s;
    c.rough.ndf = ndf;
    c.rough.n = s->n;
    sim_walk *walk = NULL;
    if (s->scattering == SIM_SCATTER_MULTIPLE) {
        if (!(walk = malloc(sizeof *walk))) {
            snprintf(err, errlen, "out of memory in the mc engine");
            return -1;
        }
        if (sim_walk_init(walk, ndf, s->n, err, errlen)) {
            free(walk);
            return -1;
        }
        c.walk = walk;
    }
    c.centre = malloc(sizeof(sim_vec) * 3 * (n ? n : 1));
    c.tmp = malloc(sizeof(double) * (n ? n : 1));
    /* The generator's state is allocated here rather than by
     * gsl_rng_alloc, which reaches GSL's error handler when out of memory
     * (gsl_rng is a public struct: a type and its state). */
    c.rng_own.type = gsl_rng_mt19937;
    c.rng_own.state = calloc(1, gsl_rng_mt19937->size);
    c.rng = &c.rng_own;
    int rc = -1;
    if (!c.centre || !c.tmp || !c.rng_own.state) {
        snprintf(err, errlen, "out of memory in the mc engine");
        goto done;
    }
    c.u = c.centre + n;
    c.v = c.centre + 2 * n;
    int gidx = 0;
    for (size_t i = 0; i < n; gidx++) {
        size_t end = i;
        while (end < n && pts[end].theta_i == pts[i].theta_i)
            end++;
        c.pts = pts + i;
        c.n = end - i;
        for (size_t k = 0; k < c.n; k++) {
            c.centre[k] = sim_scatter_dir(c.pts[k].theta_s, c.pts[k].phi, c.pts[k].side == SIM_SIDE_T);
            sim_basis(c.centre[k], &c.u[k], &c.v[k]);
        }
        if (run_group(&c, o, pts[i].theta_i, res->bsdf + i, res->std + i, gidx)) {
            snprintf(err, errlen, "out of memory in the mc engine");
            goto done;
        }
        if (c.runaway) {
            snprintf(err, errlen, "%s: at incidence %g deg a photon's weight %s, so the path series diverges%s",
                     s->shadowing ? "mc" : "shadowing off", pts[i].theta_i * 180.0 / M_PI,
                     s->shadowing ? "did not decay" : "grew from bounce to bounce (without masking the rough "
                     "face returns more light than it receives at oblique directions)",
                     s->shadowing ? "" : "; turn shadowing on");
            goto done;
        }
        res->energy[res->n_energy++] = c.e;
        i = end;
    }
    rc = 0;
done:
    free(walk);
    free(c.rng_own.state);
    free(c.centre);
    free(c.tmp);
    return rc;
}
