/* engine_fast.c - the deterministic plate engine the fit uses.
 *
 * The first interaction with the rough face (the collimated beam, after the
 * polished face where the light enters there) is evaluated in closed form
 * at every detector and beam-cone node of every requested point, so narrow
 * lobes and the detector average are exact up to the cap rule. Light that
 * reaches the rough face a second time or later is smooth: it is carried on
 * a grid of glass directions (Gauss-Legendre in mu, split at the critical
 * angle where Fresnel has its kink) in azimuthal Fourier modes, which
 * decouple for an isotropic face. The polished face is diagonal on that
 * grid (Fresnel and absorption per direction). Path orders stop when the
 * energy left, with a geometric tail estimate, is below the tolerance.
 * The multiply scattered radiance leaving through the rough face is
 * integrated over facet normals (that kernel is narrow and lives where D
 * does), with the smooth glass field interpolated locally in mu; through
 * the polished face it is integrated on the glass grid itself. Both are put
 * on a polar-angle grid and interpolated by cubic splines to the detector
 * centres. A lobe narrower than the grid (tilt scale below 3 deg) is not
 * sampled but splatted onto it in facet space, which keeps its energy, and
 * its polished-side output is integrated in facet space too. */
#include <gsl/gsl_spline.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fresnel.h"
#include "plate.h"
#include "quad.h"

#define MAX_ORDERS 20000
#define GROWING_ORDERS 5 /* orders in a row whose energy grew: the series diverges */
#define DIVERGED (-2)
#define NARROW_LOBE (3.0 * M_PI / 180.0) /* tilt scale below which lobes are splatted */

typedef struct {
    const sim_scene *s;
    sim_rough rough;
    int N;                  /* glass nodes */
    double mu[2 * SIM_GL_MAX], mw[2 * SIM_GL_MAX]; /* cosines; mu * weight */
    double pol[2 * SIM_GL_MAX];                    /* polished face round trip */
    int Np, M;              /* azimuth samples on [0, pi]; highest mode */
    double *ck;             /* (M+1) x Np: W_l cos(m phi_l), for kernels */
    double *ca;             /* (M+1) x Np: Fourier analysis weights */
    double *R;              /* (M+1) x N x N glass-to-glass reflection */
    int n_mu;               /* nodes per panel: [0, muc] in mu, escape cone in u */
    double muc;
    double v[2 * SIM_GL_MAX];  /* the panel variable of each node */
    int Nh;                 /* facet-normal nodes for the last scattering */
    double *hq;             /* Nh x 4: facet normal (x, y, z) at azimuth in [0, pi], weight */
    int No;                 /* output polar grid */
    double *th_out;
    double *out[2][2];      /* [side][azimuth 0 or pi]: No x (M+1) x N, or NULL */
    double tol;
    sim_cap det, beam;      /* aperture and beam-cone rules, built once */
    int narrow;             /* lobe narrower than the grid: splat, facet-space output */
    int exact2;             /* rough front: order 2 leaves through the rough face exactly */
} fast_ctx;

sim_fast_opts sim_fast_defaults_v1(const sim_scene *s)
{
    sim_fast_opts o;
    memset(&o, 0, sizeof o);
    double w = sim_ndf_tilt_scale(&s->ndf);
    double deg = w * 180.0 / M_PI;
    /* Multiply scattered light is at least twice as wide as one lobe; the
     * glass grid's accuracy is set by the escape-cone edge, not the lobe. */
    double f = sqrt(10.0 / fmax(deg, 0.5));
    o.n_mu = 24;
    o.n_phi = (int)fmin(48.0, ceil(24.0 * fmax(1.0, f)));
    o.n_out = 46;
    o.n_tilt = 4;
    plate_cap_rules(s, w, &o.det_rule, &o.beam_rule);
    o.tol = 1e-6;
    o.splat = w < NARROW_LOBE ? SIM_SPLAT_ON : SIM_SPLAT_OFF;
    return o;
}

sim_fast_opts sim_fast_resolve_v1(const sim_scene *s, const sim_fast_opts *user)
{
    sim_fast_opts f = sim_fast_overlay(sim_fast_defaults_v1(s), user);
    f.n_psi = 0; /* not a setting of this engine */
    return f;
}

static void ctx_free(fast_ctx *c)
{
    free(c->ck);
    free(c->ca);
    free(c->R);
    free(c->hq);
    free(c->th_out);
    for (int i = 0; i < 4; i++)
        free(c->out[i / 2][i % 2]);
}

/* Back from the rough face, off the polished face and back again. */

static void build_grid(fast_ctx *c, int n_mu)
{
    double n = c->s->n, muc = sqrt(1.0 - 1.0 / (n * n));
    double x[SIM_GL_MAX], w[SIM_GL_MAX];
    c->N = 0;
    c->n_mu = n_mu;
    c->muc = muc;
    sim_gl(n_mu, 0.0, muc, x, w);
    for (int i = 0; i < n_mu; i++, c->N++) {
        c->mu[c->N] = c->v[c->N] = x[i];
        c->mw[c->N] = x[i] * w[i];
    }
    /* Inside the escape cone Fresnel goes like sqrt(mu - muc): with
     * mu = muc + (1 - muc) u^2 the integrands are smooth in u. */
    sim_gl(n_mu, 0.0, 1.0, x, w);
    for (int i = 0; i < n_mu; i++, c->N++) {
        c->v[c->N] = x[i];
        c->mu[c->N] = muc + (1.0 - muc) * x[i] * x[i];
        c->mw[c->N] = c->mu[c->N] * w[i] * 2.0 * (1.0 - muc) * x[i];
    }
    for (int i = 0; i < c->N; i++)
        c->pol[i] = plate_round_trip(c->s, c->mu[i]);
}

static int build_fourier(fast_ctx *c)
{
    int Np = c->Np, M = c->M;
    c->ck = malloc(sizeof(double) * (size_t)((M + 1) * Np));
    c->ca = malloc(sizeof(double) * (size_t)((M + 1) * Np));
    if (!c->ck || !c->ca)
        return -1;
    double h = M_PI / (Np - 1);
    for (int m = 0; m <= M; m++)
        for (int l = 0; l < Np; l++) {
            double W = 2.0 * h * ((l == 0 || l == Np - 1) ? 0.5 : 1.0); /* [0,2pi] by evenness */
            c->ck[m * Np + l] = W * cos(m * l * h);
            /* the Nyquist mode M is sampled as (-1)^l: its norm is 2 pi, like mode 0 */
            c->ca[m * Np + l] = c->ck[m * Np + l] / (m == 0 || m == Np - 1 ? 2.0 * M_PI : M_PI);
        }
    return 0;
}

/* Fourier coefficients of the samples g[l] (an even function of phi). */
static void analyse(const fast_ctx *c, const double *g, double *a, int stride)
{
    for (int m = 0; m <= c->M; m++) {
        const double *w = c->ca + m * c->Np;
        double s = 0.0;
        for (int l = 0; l < c->Np; l++)
            s += w[l] * g[l];
        a[m * stride] = s;
    }
}

/* Kernel modes: dst[m * mstride] = sum_l ck[m][l] K[l] * scale. */
static void kernel_modes(const fast_ctx *c, const double *K, double scale, double *dst, size_t mstride)
{
    for (int m = 0; m <= c->M; m++) {
        const double *w = c->ck + m * c->Np;
        double s = 0.0;
        for (int l = 0; l < c->Np; l++)
            s += w[l] * K[l];
        dst[(size_t)m * mstride] = s * scale;
    }
}

static sim_vec glass_tr_wi(const fast_ctx *c, int j)
{
    /* light travelling up toward the rough face at azimuth 0; Walter's wi
     * points back along it */
    return sim_neg(sim_dir(c->mu[j], 0.0, 0));
}

static int build_reflection(fast_ctx *c)
{
    int N = c->N, Np = c->Np;
    size_t sz = (size_t)(c->M + 1) * N * N;
    c->R = malloc(sizeof(double) * sz);
    if (!c->R)
        return -1;
    double K[4 * SIM_GL_MAX];
    for (int j = 0; j < N; j++) {
        sim_vec wi = glass_tr_wi(c, j);
        for (int i = 0; i < N; i++) {
            for (int l = 0; l < Np; l++)
                K[l] = sim_rough_bsdf(&c->rough, wi, sim_dir(c->mu[i], M_PI * l / (Np - 1), 1));
            kernel_modes(c, K, c->mw[j], c->R + (size_t)i * N + j, (size_t)N * N);
        }
    }
    return 0;
}

/* Facet-normal nodes: tilt panels adapted to D, azimuth at midpoints of
 * [0, pi] with double weight: in-plane outputs are symmetric in y, and
 * out-of-plane ones evaluate the mirrored half as well. */
static int build_hquad(fast_ctx *c, int n_hphi, int n_tilt)
{
    double th[512], wt[512];
    int nt = sim_ndf_tilt_nodes(c->rough.ndf, n_tilt, th, wt, 512);
    c->Nh = nt * n_hphi;
    c->hq = malloc(sizeof(double) * 4 * (size_t)c->Nh);
    if (!c->hq)
        return -1;
    double h = M_PI / n_hphi;
    for (int i = 0, k = 0; i < nt; i++)
        for (int l = 0; l < n_hphi; l++, k++) {
            double phi = (l + 0.5) * h;
            c->hq[4 * k] = sin(th[i]) * cos(phi);
            c->hq[4 * k + 1] = sin(th[i]) * sin(phi);
            c->hq[4 * k + 2] = cos(th[i]);
            c->hq[4 * k + 3] = 2.0 * wt[i] * sin(th[i]) * h;
        }
    return 0;
}

/* Where mu sits on the grid: the first node of its panel and the panel
 * variable (mu below the critical cosine, u in the escape cone). */
static double panel_coord(const fast_ctx *c, double mu, int *base)
{
    if (mu < c->muc) {
        *base = 0;
        return mu;
    }
    *base = c->n_mu;
    return sqrt(fmax(0.0, (mu - c->muc) / (1.0 - c->muc)));
}

/* Four-point Lagrange weights at mu over the panel that holds it. */
static int interp_weights(const fast_ctx *c, double mu, double *lw)
{
    int base, n = c->n_mu;
    double v = panel_coord(c, mu, &base);
    const double *x = c->v + base;
    int k = 0;
    while (k < n && x[k] < v)
        k++;
    int start = k - 2;
    if (start > n - 4)
        start = n - 4;
    if (start < 0)
        start = 0;
    int cnt = n < 4 ? n : 4;
    for (int a = 0; a < cnt; a++) {
        double l = 1.0;
        for (int b = 0; b < cnt; b++)
            if (b != a)
                l *= (v - x[start + b]) / (x[start + a] - x[start + b]);
        lw[a] = l;
    }
    for (int a = cnt; a < 4; a++)
        lw[a] = 0.0;
    return base + start;
}


/* The last scattering in facet-normal space: for side A the transmission
 * kernel is narrow in the glass direction (it moves a third as fast as the
 * facet), and for a narrow lobe so is side P's reflection; integrate over
 * the facets where D lives. wo is the direction the last scattering sends
 * light to (air for A, glass for P), which is also what tells facet_map the
 * side. For each facet node, fn gets Walter's wi of that scattering and the
 * weight that multiplies the radiance arriving along -wi. One half of the
 * azimuths (mirror = -1: the other). */
typedef void (*facet_fn)(void *ctx, sim_vec wi, double val);

static void facet_out(const fast_ctx *c, sim_vec wo, double weight, double mirror, facet_fn fn, void *ctx)
{
    for (int k = 0; k < c->Nh; k++) {
        const double *q = c->hq + 4 * k;
        sim_vec wi;
        double jac;
        if (!plate_facet_map(c->s->n, wo, sim_v(q[0], mirror * q[1], q[2]), &wi, &jac))
            continue;
        double f = sim_rough_bsdf(&c->rough, wi, wo);
        if (f > 0.0)
            fn(ctx, wi, weight * q[3] * f * fabs(wi.z) * jac);
    }
}

/* Both halves of the azimuths, or one with double weight in the plane of
 * incidence, where the integrand is even in y. */
static void facet_out_all(const fast_ctx *c, sim_vec wo, double weight, int in_plane, facet_fn fn, void *ctx)
{
    if (in_plane)
        facet_out(c, wo, weight, 1.0, fn, ctx);
    else {
        facet_out(c, wo, 0.5 * weight, 1.0, fn, ctx);
        facet_out(c, wo, 0.5 * weight, -1.0, fn, ctx);
    }
}

/* The smooth field S interpolated where the facet sends us: row weights. */
struct row_acc { const fast_ctx *c; double *o; };

static void row_fn(void *vp, sim_vec wi, double val)
{
    struct row_acc *r = vp;
    const fast_ctx *c = r->c;
    int N = c->N, M1 = c->M + 1;
    /* S is indexed by the propagation direction -wi */
    double mu = -wi.z, phi = atan2(-wi.y, -wi.x), lw[4];
    int j0 = interp_weights(c, mu, lw);
    double c1 = cos(phi), cm1 = 1.0, cm = 1.0;
    for (int m = 0; m < M1; m++) {
        double *row = r->o + (size_t)m * N + j0;
        for (int a = 0; a < 4; a++)
            row[a] += val * cm * lw[a];
        double next = m == 0 ? c1 : 2.0 * c1 * cm - cm1;
        cm1 = cm;
        cm = next;
    }
}

/* Side P in glass-direction space: the kernel (reflection inside the glass,
 * about twice the facet lobe wide) is sampled on the grid itself, whose
 * split at the critical angle follows the field's kink there exactly. */
static void output_row_glass(const fast_ctx *c, sim_vec d, double *o)
{
    int N = c->N, Np = c->Np;
    sim_vec wo = plate_glass_from_air(d, c->s->n);
    double scale = plate_polished_out(c->s, -wo.z), K[4 * SIM_GL_MAX];
    /* rotate so the output sits at azimuth 0; mode m then picks up
     * cos(m phi_o), which is +-1 in the plane of incidence */
    double phio = atan2(wo.y, wo.x), rho = hypot(wo.x, wo.y);
    for (int j = 0; j < N; j++) {
        sim_vec wi = glass_tr_wi(c, j);
        for (int l = 0; l < Np; l++) {
            double a = M_PI * l / (Np - 1);
            K[l] = sim_rough_bsdf(&c->rough, wi, sim_v(rho * cos(a), rho * sin(a), wo.z));
        }
        kernel_modes(c, K, c->mw[j] * scale, o + j, (size_t)N);
    }
    for (int m = 1; m <= c->M; m++) {
        double cm = cos(m * phio);
        for (int j = 0; j < N; j++)
            o[(size_t)m * N + j] *= cm;
    }
}

/* One output direction: the row o ((M+1) x N) such that the multiply
 * scattered radiance leaving along d (local frame) is sum o[m][j] S[m][j]. */
static void output_row(const fast_ctx *c, plate_side side, sim_vec d, double *o)
{
    if (side == PLATE_SIDE_P && !c->narrow) {
        output_row_glass(c, d, o);
        return;
    }
    memset(o, 0, sizeof(double) * (size_t)(c->M + 1) * c->N);
    double scale = 1.0;
    sim_vec wo = d;
    if (side == PLATE_SIDE_P) {
        wo = plate_glass_from_air(d, c->s->n);
        scale = plate_polished_out(c->s, -wo.z);
    }
    struct row_acc acc = {c, o};
    facet_out_all(c, wo, scale, fabs(d.y) <= 1e-12, row_fn, &acc);
}

static int build_output(fast_ctx *c, plate_side side)
{
    size_t rowsz = (size_t)(c->M + 1) * c->N;
    for (int az = 0; az < 2; az++) {
        double *o = malloc(sizeof(double) * rowsz * (size_t)c->No);
        if (!o)
            return -1;
        c->out[side][az] = o;
        for (int q = 0; q < c->No; q++)
            output_row(c, side, sim_dir(cos(c->th_out[q]), az ? M_PI : 0.0, side == PLATE_SIDE_P), o + q * rowsz);
    }
    return 0;
}

/* Hat weights in the panel variable: where a direction at mu deposits its
 * energy on the grid (conservative: the weights sum to 1, and a lobe
 * narrower than a cell keeps its energy). Returns the first node. */
static int splat_weights(const fast_ctx *c, double mu, double *hw)
{
    int base, n = c->n_mu;
    double v = panel_coord(c, mu, &base);
    const double *x = c->v + base;
    if (v <= x[0] || n == 1) {
        hw[0] = 1.0;
        hw[1] = 0.0;
        return base;
    }
    if (v >= x[n - 1]) {
        hw[0] = 0.0;
        hw[1] = 1.0;
        return base + n - 2;
    }
    int k = 0;
    while (x[k + 1] < v)
        k++;
    double t = (v - x[k]) / (x[k + 1] - x[k]);
    hw[0] = 1.0 - t;
    hw[1] = t;
    return base + k;
}

/* Scatter light arriving along Walter's wi into glass directions heading
 * for the polished face, over the facet nodes; for each, call back with
 * the direction and the flux it carries (per unit arriving irradiance). */
typedef void (*splat_fn)(void *ctx, sim_vec wo, double flux);

static void scatter_into_glass(const fast_ctx *c, sim_vec wi, splat_fn fn, void *ctx)
{
    for (int k = 0; k < c->Nh; k++) {
        const double *q = c->hq + 4 * k;
        sim_vec wo;
        double jac;
        if (!plate_facet_map(c->s->n, wi, sim_v(q[0], q[1], q[2]), &wo, &jac))
            continue;
        double f = sim_rough_bsdf(&c->rough, wi, wo);
        if (f > 0.0)
            fn(ctx, wo, q[3] * f * fabs(wo.z) * jac);
    }
}

/* Deposit a flux heading for the polished face at direction wo into the
 * field modes a (stride N) of light back at the rough face, after the
 * polished face's round trip, times scale. */
struct deposit { const fast_ctx *c; double *a; double scale; };

static void deposit_fn(void *vp, sim_vec wo, double flux)
{
    struct deposit *d = vp;
    const fast_ctx *c = d->c;
    int N = c->N;
    double mu = -wo.z, hw[2], phi = atan2(wo.y, wo.x), pol = plate_round_trip(c->s, mu);
    int j = splat_weights(c, mu, hw);
    double c1 = cos(phi), cm1 = 1.0, cm = 1.0;
    for (int m = 0; m <= c->M; m++) {
        double norm = m == 0 ? 2.0 * M_PI : M_PI;
        for (int b = 0; b < 2; b++)
            if (hw[b] > 0.0)
                d->a[(size_t)m * N + j + b] += d->scale * pol * flux * hw[b] * cm / (norm * c->mw[j + b]);
        double next = m == 0 ? c1 : 2.0 * c1 * cm - cm1;
        cm1 = cm;
        cm = next;
    }
}

/* A narrow lobe's glass-to-glass reflection, built by splatting each node's
 * scattered light onto the grid: sampling a kernel narrower than the grid
 * at the nodes would create or lose light at every bounce (and trapped
 * light bounces hundreds of times), splatting keeps each node's albedo. */
struct rdeposit { const fast_ctx *c; int j; };

static void rdeposit_fn(void *vp, sim_vec wo, double flux)
{
    struct rdeposit *d = vp;
    const fast_ctx *c = d->c;
    int N = c->N;
    double hw[2], phi = atan2(wo.y, wo.x);
    int i = splat_weights(c, -wo.z, hw);
    double c1 = cos(phi), cm1 = 1.0, cm = 1.0;
    for (int m = 0; m <= c->M; m++) {
        double *Rm = c->R + (size_t)m * N * N;
        for (int b = 0; b < 2; b++)
            Rm[(size_t)(i + b) * N + d->j] += flux * hw[b] * cm * c->mw[d->j] / c->mw[i + b];
        double next = m == 0 ? c1 : 2.0 * c1 * cm - cm1;
        cm1 = cm;
        cm = next;
    }
}

static int build_reflection_splat(fast_ctx *c)
{
    int N = c->N;
    c->R = calloc((size_t)(c->M + 1) * N * N, sizeof(double));
    if (!c->R)
        return -1;
    for (int j = 0; j < N; j++) {
        struct rdeposit d = {c, j};
        scatter_into_glass(c, glass_tr_wi(c, j), rdeposit_fn, &d);
    }
    return 0;
}

/* Flux a direction scatters back into the glass, per unit arriving, by
 * facet-space quadrature (exact for any lobe width). */
static void sum_fn(void *vp, sim_vec wo, double flux)
{
    (void)wo;
    *(double *)vp += flux;
}

static double glass_albedo(const fast_ctx *c, sim_vec wi)
{
    double sum = 0.0;
    scatter_into_glass(c, wi, sum_fn, &sum);
    return sum;
}

/* A sampled kernel a little narrower than the grid resolves gains or loses
 * light at every bounce, and trapped light bounces hundreds of times: give
 * each column the albedo of its direction, in every mode alike. */
static void conserve_reflection(fast_ctx *c)
{
    int N = c->N;
    for (int j = 0; j < N; j++) {
        double nys = 0.0;
        for (int i = 0; i < N; i++)
            nys += c->R[(size_t)i * N + j] * c->mw[i] / c->mw[j];
        double f = nys > 0.0 ? glass_albedo(c, glass_tr_wi(c, j)) / nys : 1.0;
        for (int m = 0; m <= c->M; m++)
            for (int i = 0; i < N; i++)
                c->R[(size_t)m * N * N + (size_t)i * N + j] *= f;
    }
}


/* First-order radiance toward detector direction w (sample frame) on side. */
static double first_order(const fast_ctx *c, sim_vec wi, double e0, sim_vec w, plate_side side)
{
    sim_vec d = plate_to_local(c->s, w);
    if (side == PLATE_SIDE_A)
        return d.z > 0 ? e0 * sim_rough_bsdf(&c->rough, wi, d) : 0.0;
    if (d.z >= 0)
        return 0.0;
    sim_vec dg = plate_glass_from_air(d, c->s->n);
    return e0 * sim_rough_bsdf(&c->rough, wi, dg) * plate_polished_out(c->s, -dg.z);
}

/* Radiance back at the rough face, propagating along p (p.z > 0), after
 * the first scattering of light arriving along Walter's wi with irradiance
 * e0, and the polished face's round trip (a mirror in z). */
static double seed_radiance(const fast_ctx *c, sim_vec wi, double e0, sim_vec p)
{
    return e0 * plate_round_trip(c->s, p.z) * sim_rough_bsdf(&c->rough, wi, sim_v(p.x, p.y, -p.z));
}

/* Order 2 leaving a rough front face toward d (local frame): the seed in
 * closed form under the facet-space integral. Light that crossed the plate
 * once and comes back out through the face it entered is as narrow as the
 * face's transmission lobe twice over, far narrower than the glass grid,
 * and it is half of a rough front face's reflection. */
struct order2_acc { const fast_ctx *c; sim_vec wi; double e0, sum; };

static void order2_fn(void *vp, sim_vec wi, double val)
{
    struct order2_acc *a = vp;
    a->sum += val * seed_radiance(a->c, a->wi, a->e0, sim_neg(wi));
}

static double second_order(const fast_ctx *c, sim_vec wi, double e0, sim_vec w)
{
    sim_vec d = plate_to_local(c->s, w);
    if (d.z <= 0.0)
        return 0.0;
    struct order2_acc a = {c, wi, e0, 0.0};
    facet_out_all(c, d, 1.0, fabs(d.y) <= 1e-12, order2_fn, &a);
    return a.sum;
}

/* The light back at the rough face after its first scattering and the
 * polished face's round trip: a (modes x N). A lobe the grid resolves is
 * sampled at the nodes; a narrower one is splatted so it keeps its energy. */
static void seed_field(const fast_ctx *c, sim_vec wi, double e0, double *a)
{
    if (c->narrow) {
        struct deposit d = {c, a, e0};
        scatter_into_glass(c, wi, deposit_fn, &d);
        return;
    }
    int N = c->N, Np = c->Np;
    double g[4 * SIM_GL_MAX];
    for (int i = 0; i < N; i++) {
        for (int l = 0; l < Np; l++)
            g[l] = seed_radiance(c, wi, e0, sim_dir(c->mu[i], M_PI * l / (Np - 1), 0));
        analyse(c, g, a + i, N);
    }
}

/* Sum the path orders >= 2 of the light arriving back at the rough face
 * into S[PLATE_SIDE_P] and, for side A, the orders the grid carries there
 * (>= 3 when order 2 is done exactly) into S[PLATE_SIDE_A]. Returns 0, -1 (out of memory), or
 * DIVERGED when the energy of successive orders keeps growing (a face
 * whose albedo exceeds 1, as one without shadowing does at oblique
 * directions, feeding light trapped by TIR) or never falls below tol. */
static int multiple_scattering(const fast_ctx *c, sim_vec beam, double *S[2], int *orders)
{
    int N = c->N, M1 = c->M + 1;
    double *a = calloc((size_t)M1 * N * 2, sizeof(double));
    if (!a)
        return -1;
    double *t = a + (size_t)M1 * N;
    sim_vec wi;
    double e0;
    plate_first_arrival(c->s, beam, &wi, &e0);
    seed_field(c, wi, e0, a);
    memset(S[0], 0, sizeof(double) * (size_t)M1 * N);
    memset(S[1], 0, sizeof(double) * (size_t)M1 * N);
    double prev = -1.0;
    int k, growing = 0, rc = DIVERGED;
    for (k = 2; k < MAX_ORDERS; k++) {
        double flux = 0.0;
        for (int j = 0; j < N; j++)
            flux += 2.0 * M_PI * a[j] * c->mw[j];
        int on_a = k > 2 || !c->exact2;
        for (size_t x = 0; x < (size_t)M1 * N; x++) {
            S[PLATE_SIDE_P][x] += a[x];
            S[PLATE_SIDE_A][x] += on_a ? a[x] : 0.0;
        }
        double q = prev > 0 ? flux / prev : 0.0;
        double tail = q < 1.0 ? flux * q / (1.0 - q) : INFINITY;
        if (flux < c->tol && tail < c->tol) {
            rc = 0;
            break;
        }
        growing = q >= 1.0 ? growing + 1 : 0;
        if (growing >= GROWING_ORDERS || !isfinite(flux))
            break;
        prev = flux;
        for (int m = 0; m < M1; m++) {
            const double *Rm = c->R + (size_t)m * N * N;
            for (int i = 0; i < N; i++) {
                double s = 0.0;
                for (int j = 0; j < N; j++)
                    s += Rm[i * N + j] * a[m * N + j];
                t[m * N + i] = s * c->pol[i];
            }
        }
        memcpy(a, t, sizeof(double) * (size_t)M1 * N);
    }
    *orders = k;
    free(a);
    return rc;
}

/* Splines of the multiply scattered radiance leaving one side in the plane
 * of incidence (azimuth 0 and pi), and the field for points out of it. */
typedef struct {
    gsl_spline *sp[2];
    const double *S;
    double *row; /* scratch for out-of-plane points */
} side_out;

static void side_out_free(side_out *so)
{
    for (int k = 0; k < 2; k++)
        gsl_spline_free(so->sp[k]);
    free(so->row);
    memset(so, 0, sizeof *so);
}

static double dot_field(const fast_ctx *c, const double *row, const double *S)
{
    size_t n = (size_t)(c->M + 1) * c->N;
    double s = 0.0;
    for (size_t x = 0; x < n; x++)
        s += row[x] * S[x];
    return s;
}

static int side_out_build(const fast_ctx *c, plate_side side, const double *S, side_out *so)
{
    int No = c->No;
    size_t rowsz = (size_t)(c->M + 1) * c->N;
    memset(so, 0, sizeof *so);
    so->S = S;
    so->row = malloc(sizeof(double) * rowsz);
    double *val = malloc(sizeof(double) * (size_t)No);
    int rc = so->row && val ? 0 : -1;
    for (int az = 0; az < 2 && rc == 0; az++) {
        for (int q = 0; q < No; q++)
            val[q] = dot_field(c, c->out[side][az] + q * rowsz, S);
        so->sp[az] = gsl_spline_alloc(gsl_interp_cspline, (size_t)No);
        if (!so->sp[az] || gsl_spline_init(so->sp[az], c->th_out, val, (size_t)No))
            rc = -1;
    }
    free(val);
    return rc;
}

static double side_out_eval(const fast_ctx *c, const side_out *so, sim_vec w, plate_side side)
{
    sim_vec d = plate_to_local(c->s, w);
    double v;
    if (fabs(d.y) <= 1e-12) {
        double th = fmin(acos(fmin(1.0, fabs(d.z))), c->th_out[c->No - 1]);
        v = gsl_spline_eval(so->sp[d.x < 0 ? 1 : 0], th, NULL);
    } else {
        output_row(c, side, d, so->row);
        v = dot_field(c, so->row, so->S);
    }
    return v > 0.0 ? v : 0.0; /* spline or Fourier ringing never makes light negative */
}


static double point_value(const fast_ctx *c, const sim_point *p, const side_out *so)
{
    const sim_scene *s = c->s;
    plate_side side = plate_side_of(s, p->side);
    sim_vec wc = sim_scatter_dir(p->theta_s, p->phi, p->side == SIM_SIDE_T);
    sim_vec beam = sim_neg(sim_incident_dir(p->theta_i));
    sim_vec bd[SIM_CAP_MAX], dd[SIM_CAP_MAX];
    sim_cap_place(&c->beam, beam, bd);
    sim_cap_place(&c->det, wc, dd);
    double sum = 0.0;
    for (int b = 0; b < c->beam.n; b++) {
        sim_vec wi;
        double e0, sb = 0.0;
        plate_first_arrival(s, bd[b], &wi, &e0);
        int two = c->exact2 && side == PLATE_SIDE_A;
        for (int k = 0; k < c->det.n; k++) {
            double v = first_order(c, wi, e0, dd[k], side) + (two ? second_order(c, wi, e0, dd[k]) : 0.0);
            sb += c->det.w[k] * v * fabs(dd[k].z);
        }
        sum += c->beam.w[b] * sb;
    }
    double v = sum / fabs(wc.z) + side_out_eval(c, so, wc, side);
    return v + plate_delta(s, p->theta_i, wc, side);
}

static int prepare(fast_ctx *c, const sim_scene *s, const sim_fast_opts *o, const sim_ndf *ndf,
                   const sim_point *pts, size_t n)
{
    memset(c, 0, sizeof *c);
    c->s = s;
    c->rough.ndf = ndf;
    c->rough.n = s->n;
    c->tol = o->tol > 0 ? o->tol : 1e-6;
    c->Np = o->n_phi < 3 ? 3 : (o->n_phi > 4 * SIM_GL_MAX ? 4 * SIM_GL_MAX : o->n_phi);
    c->M = c->Np - 1;
    sim_cap_build(&c->det, o->det_rule, s->detector);
    sim_cap_build(&c->beam, o->beam_rule, s->divergence);
    c->narrow = o->splat != SIM_SPLAT_AUTO ? o->splat == SIM_SPLAT_ON : ndf->tilt_scale < NARROW_LOBE;
    c->exact2 = s->rough == SIM_ROUGH_FRONT;
    int n_mu = o->n_mu < 2 ? 2 : (o->n_mu > SIM_GL_MAX ? SIM_GL_MAX : o->n_mu);
    build_grid(c, n_mu);
    double thmax = 0.0;
    int need[2] = {0, 0};
    for (size_t i = 0; i < n; i++) {
        thmax = fmax(thmax, fabs(pts[i].theta_s));
        need[plate_side_of(s, pts[i].side)] = 1;
    }
    thmax = fmin(0.5 * M_PI - 1e-6, thmax + s->detector + s->divergence + 1e-3);
    c->No = o->n_out < 4 ? 4 : o->n_out;
    c->th_out = malloc(sizeof(double) * (size_t)c->No);
    if (!c->th_out || build_fourier(c) || build_hquad(c, (o->n_phi + 1) / 2, o->n_tilt > 0 ? o->n_tilt : 4))
        return -1;
    if (c->narrow ? build_reflection_splat(c) : build_reflection(c))
        return -1;
    if (!c->narrow)
        conserve_reflection(c);
    for (int q = 0; q < c->No; q++)
        c->th_out[q] = thmax * q / (c->No - 1);
    for (int side = 0; side < 2; side++)
        if (need[side] && build_output(c, (plate_side)side))
            return -1;
    return 0;
}

static void diverged_message(const sim_scene *s, double ti, int orders, double tol, char *err, size_t errlen)
{
    double deg = ti * 180.0 / M_PI;
    if (!s->shadowing)
        snprintf(err, errlen, "shadowing off: at incidence %g deg the light trapped in the plate grows from "
                 "bounce to bounce (without masking the rough face returns more light than it receives at "
                 "oblique directions), so the path series diverges; turn shadowing on", deg);
    else
        snprintf(err, errlen, "the path series did not converge at incidence %g deg after %d orders "
                 "(tolerance %g)", deg, orders, tol);
}

int sim_fast_run(const sim_scene *s, const sim_fast_opts *o, const sim_ndf *ndf, const sim_point *pts,
                 size_t n, sim_result *res, char *err, size_t errlen)
{
    fast_ctx c;
    int rc = -1, M1;
    double *S = NULL;
    side_out so[2];
    memset(so, 0, sizeof so);
    if (prepare(&c, s, o, ndf, pts, n))
        goto oom;
    M1 = c.M + 1;
    S = malloc(sizeof(double) * (size_t)M1 * c.N * 2);
    if (!S)
        goto oom;
    for (size_t i = 0; i < n; i++) {
        if (i > 0 && pts[i].theta_i == pts[i - 1].theta_i)
            continue; /* points of one incidence were done together */
        int orders, need[2] = {0, 0};
        size_t end = i;
        while (end < n && pts[end].theta_i == pts[i].theta_i) {
            need[plate_side_of(s, pts[end].side)] = 1;
            end++;
        }
        double *Ss[2] = {S, S + (size_t)M1 * c.N};
        int ms = multiple_scattering(&c, sim_neg(sim_incident_dir(pts[i].theta_i)), Ss, &orders);
        if (ms == DIVERGED) {
            diverged_message(s, pts[i].theta_i, orders, c.tol, err, errlen);
            goto done;
        }
        if (ms)
            goto oom;
        for (int side = 0; side < 2; side++)
            if (need[side] && side_out_build(&c, (plate_side)side, Ss[side], &so[side]))
                goto oom;
        for (size_t k = i; k < end; k++)
            res->bsdf[k] = point_value(&c, &pts[k], &so[plate_side_of(s, pts[k].side)]);
        for (int side = 0; side < 2; side++)
            side_out_free(&so[side]);
        if (res->energy && res->n_energy < n) {
            sim_energy *e = &res->energy[res->n_energy++];
            memset(e, 0, sizeof *e);
            e->theta_i = pts[i].theta_i;
            e->orders = orders;
            e->r = e->t = e->absorbed = e->lost = -1.0; /* not tracked by this engine */
        }
    }
    rc = 0;
    goto done;
oom:
    snprintf(err, errlen, "out of memory in the fast engine");
done:
    for (int side = 0; side < 2; side++)
        side_out_free(&so[side]);
    free(S);
    ctx_free(&c);
    return rc;
}
