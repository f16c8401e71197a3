/* plate_ref.c - the reference solver of plate_ref.h.
 *
 * Frame: the rough face's own, +z into its air side, the glass below (for a
 * rough-front plate the sample frame; for a rough-back plate z is flipped,
 * which an isotropic density does not see). A glass direction omega (z < 0)
 * has polar angle th from -z and azimuth ph.
 *
 * Unknown: g(omega), the radiance leaving the rough face into the glass, per
 * unit irradiance of the plate. Light leaving at omega comes back after the
 * polished face as incident from R_pi(omega) (azimuth + pi), scaled by the
 * round trip P(th) = F(cos th) exp(-2 a t / cos th). So
 *     g(o) = S(o) + int k(o, w) P(th_w) g(w) dw,
 *     k(o, w) = f_gg(R_pi w -> o) cos th_w,
 * with S the beam's first scattering into the glass (rough back: the
 * refracted beam reflected by the rough face; rough front: the beam
 * transmitted by it). S is narrow (a transmission lobe is (n-1)/n times the
 * facet tilt wide), so it stays in closed form and only h = g - S is put on
 * a grid: h = K P S + K P h.
 *
 * Grid: Gauss-Legendre panels in th (the critical angle is a breakpoint,
 * where P has its square-root kink), Lagrange interpolation inside a panel;
 * in azimuth 2M equispaced nodes with trigonometric interpolation, of which
 * the M + 1 in [0, pi] are unknowns (h is even in ph). Collocation at the
 * nodes, with every kernel integral done against the interpolant (product
 * integration) by adaptive cubature, gives the linear system of all path
 * orders. Because the grid and the kernel are invariant under rotation about
 * the normal, the 2D collocation matrix is exactly block-diagonal in the
 * discrete cosine transform of the azimuth nodes: it is solved as M + 1
 * dense n_theta x n_theta LU systems (the same solution as a dense solve of
 * the full nodal system, at a fraction of the cost).
 *
 * Integrals: tensor 7-point Kronrod cells in (th, ph) with sin th, refined
 * where a cell and its two halves disagree (largest first), after cells near
 * each lobe centre are cut to the lobe's width so that no narrow lobe is
 * missed. Output points: the first scattering in closed form; through the
 * polished face g = S + (K P (S + h)) at the point's own glass direction;
 * through the rough face the integral of its glass-to-air BSDF against
 * P (S + h). */
#include "plate_ref.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fresnel.h"
#include "geom.h"
#include "ndf.h"
#include "quad.h"
#include "rough.h"

#define HALF_PI (0.5 * M_PI)
#define KN 7
#define KN2 49
#define MAX_P 16
#define MAX_NT 800
#define MAX_M 600
#define MAX_UNKNOWNS 60000

/* The 7-point Kronrod rule on [-1, 1] (of the Gauss 3 / Kronrod 7 pair), exact to degree 11. */
static const double kx[KN] = {-0.960491268708020283423507092629080, -0.774596669241483377035853079956480,
                              -0.434243749346802558002071502844628, 0.0,
                              0.434243749346802558002071502844628,  0.774596669241483377035853079956480,
                              0.960491268708020283423507092629080};
static const double kw[KN] = {0.104656226026467265193823857192073, 0.268488089868333440728569280920630,
                              0.401397414775962222905051818618432, 0.450916538658474142345110087045571,
                              0.401397414775962222905051818618432, 0.268488089868333440728569280920630,
                              0.104656226026467265193823857192073};

/* A kink of an integrand: the circle angle(w, c) = acos(cosr) on the sphere
 * of glass directions (c at polar angle tc, azimuth pc). Fresnel's
 * square root at a facet's critical angle lies on such circles. */
typedef struct { sim_vec c; double cosr, tc, pc; } kink;
#define MAX_KINKS 4

/* A cell: azimuth [p0, p1]; in polar angle the part s in [s0, s1] of the
 * way from a lower bound L(ph) to an upper one U(ph), each either the
 * constant t0 / t1 (lo, hi = -1) or the root of kink lo / hi (branch
 * lob / hib) inside [t0, t1]: cells are cut along kinks, so each side is
 * smooth and the rule converges fast there. Transposed (tr = 1) where a
 * kink runs steeply: polar angle [t0, t1] outside, and s the way from
 * L(th) to U(th) in azimuth, bounded by p0 / p1 or a kink. */
typedef struct {
    double t0, t1, p0, p1, s0, s1;
    signed char lo, hi, lob, hib, tr;
} box;
typedef struct { box b[4]; double v[4], err; int nb; } region;
typedef struct { sim_vec d; double w; } center;

/* Integrand of one cell: f[q] at direction w[q], polar angle th[q],
 * azimuth ph[q], q = i * KN + j for 7 x 7 nodes (without the area
 * element, which the cubature adds). */
typedef void (*cell_fn)(void *ctx, const sim_vec *w, const double *th, const double *ph, double *f);

typedef struct {
    int cap;        /* regions */
    region *r;
    double *wf;     /* 4 * KN2 weighted values per region */
    int *heap, *freel;
    int n, nfree;
    struct pending { box b; int kink_from, centred; } *stack; /* starting cells still to prepare */
    int nstack, capstack;
    kink k[MAX_KINKS]; /* of the integral being done */
    int nk;
} cubature;

typedef struct {
    /* scene */
    double n, thick, absorb;
    int front;
    sim_ndf ndf;
    int ndf_ok;
    int fast_d;           /* beckmann or ggx: D from the cosine alone */
    double cos_tmax, a2;
    sim_rough rough;
    double thc;           /* critical angle in the glass */
    double wr, wt;        /* lobe widths: glass reflection, transmission seen from the glass */
    /* resolution */
    double eps;           /* relative tolerance of each integral */
    int np1, np2, np, p, nt, M;
    double *pb;           /* np + 1 panel breakpoints */
    double *th;           /* nt polar nodes */
    double *bw;           /* barycentric weights of the nodes inside their panel */
    double *lu;           /* (M + 1) LU factors of I - C[k] */
    int *piv;
    /* one incidence */
    double ti, th_r;      /* incidence; the beam's polar angle in the glass */
    sim_vec wib;          /* where the beam comes from at the rough face (glass or air) */
    double gib;           /* its Smith G1 */
    double seedscale;
    sim_vec sc;           /* seed lobe centre (glass) */
    double sw;
    double *H;            /* nt x (M + 1): eps_k hhat_c[k], the cosine series of h at node c */
    double *work;         /* scratch */
    void *alb;            /* albedo_tables, for the energy bookkeeping */
    cubature cub;
    long evals, integrals, capped, evals_rows, evals_source;
} ref;

/* ---------- small helpers ---------- */

static inline sim_vec rot_pi(sim_vec w) { return sim_v(-w.x, -w.y, w.z); }

static inline sim_vec glass_dir(double th, double ph)
{
    double s = sin(th);
    return sim_v(s * cos(ph), s * sin(ph), -cos(th));
}

static double theta_of(sim_vec w) { return atan2(sqrt(w.x * w.x + w.y * w.y), -w.z); }

/* The polished face's round trip for glass light at cos ct. */
static double round_trip(const ref *x, double ct)
{
    if (ct <= 1e-300)
        return 0.0;
    double F = sim_fresnel(ct, x->n, 1.0);
    return x->absorb > 0.0 ? F * exp(-2.0 * x->absorb * x->thick / ct) : F;
}

/* sim_ndf_D without its acos for the slope-space families (their shape needs
 * only the cosine; acos was a third of the time); check_bsdf holds bsdf_g,
 * and so this, to sim_rough_bsdf. */
static inline double ndf_D(const ref *x, double c)
{
    if (!x->fast_d)
        return sim_ndf_D(&x->ndf, c);
    if (c <= 0.0)
        return 0.0;
    if (c > 1.0)
        c = 1.0;
    if (c < x->cos_tmax)
        return 0.0;
    double c2 = c * c, s2 = 1.0 - c2, a2 = x->a2;
    if (x->ndf.spec.family == SIM_NDF_BECKMANN) {
        if (c2 * a2 * 700.0 < s2)
            return 0.0;
        return x->ndf.norm * exp(-s2 / (c2 * a2)) / (M_PI * a2 * c2 * c2);
    }
    double u = a2 * c2 + s2;
    return x->ndf.norm * a2 / (M_PI * u * u);
}

/* chi+ of Smith masking: the facet m (m.z > 0) must face v on v's side. */
static inline double chi(sim_vec v, sim_vec m) { return sim_dot(v, m) * v.z > 0.0 ? 1.0 : 0.0; }

/* sim_rough_bsdf with the Smith G1 of each direction given: they depend on
 * |cos| alone, so a cell needs 7 instead of 98 (erf dominated the cost).
 * The same formulas as sim/rough.c; setup holds them equal to it. */
static double bsdf_g(const ref *x, sim_vec wi, sim_vec wo, double gi, double go)
{
    double ci = wi.z, co = wo.z;
    if (ci == 0.0 || co == 0.0)
        return 0.0;
    double n = x->n, eta_i = ci > 0 ? 1.0 : n, eta_o = co > 0 ? 1.0 : n;
    if (ci * co > 0.0) {
        sim_vec h = sim_unit(sim_add(wi, wo));
        if (h.z < 0)
            h = sim_neg(h);
        double D = ndf_D(x, h.z);
        if (D <= 0.0)
            return 0.0;
        double G = chi(wi, h) * gi * chi(wo, h) * go;
        if (G <= 0.0)
            return 0.0;
        double F = sim_fresnel(fabs(sim_dot(wi, h)), eta_i, eta_i == 1.0 ? n : 1.0);
        return F * D * G / (4.0 * fabs(ci) * fabs(co));
    }
    sim_vec h = sim_add(sim_scale(wi, eta_i), sim_scale(wo, eta_o));
    double hl = sim_norm(h);
    if (hl < 1e-12)
        return 0.0;
    h = sim_scale(h, -1.0 / hl);
    if (h.z < 0)
        h = sim_neg(h);
    double ih = sim_dot(wi, h), oh = sim_dot(wo, h);
    if (ih * oh >= 0.0)
        return 0.0;
    double D = ndf_D(x, h.z);
    if (D <= 0.0)
        return 0.0;
    double G = chi(wi, h) * gi * chi(wo, h) * go;
    if (G <= 0.0)
        return 0.0;
    double F = sim_fresnel(fabs(ih), eta_i, eta_o);
    if (F >= 1.0)
        return 0.0;
    double den = eta_i * ih + eta_o * oh;
    return fabs(ih) * fabs(oh) / (fabs(ci) * fabs(co)) * eta_o * eta_o * (1.0 - F) * D * G / (den * den);
}

static inline double g1(const ref *x, double c) { return sim_ndf_g1(&x->ndf, c); }

/* bsdf_g must be sim_rough_bsdf: compared on pseudo-random pairs of every
 * kind (air/glass, reflection/transmission). 0, or -1 if they differ. */
static int check_bsdf(const ref *x)
{
    unsigned long long s = 88172645463325252ULL;
    for (int i = 0; i < 4000; i++) {
        double u[4];
        for (int k = 0; k < 4; k++) {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            u[k] = (s >> 11) * (1.0 / 9007199254740992.0);
        }
        /* directions concentrated near mirror and refraction pairs, where the lobes are */
        sim_vec wi = sim_dir(u[0], 2.0 * M_PI * u[1], i & 1);
        sim_vec wo = sim_dir(fmin(1.0, u[2] * 1.02), 2.0 * M_PI * u[3], (i >> 1) & 1);
        if (i % 3 == 0)
            wo = sim_unit(sim_v(-wi.x + 0.05 * (u[2] - 0.5), -wi.y + 0.05 * (u[3] - 0.5), (i >> 1) & 1 ? -fabs(wi.z) : fabs(wi.z)));
        double a = sim_rough_bsdf(&x->rough, wi, wo), b = bsdf_g(x, wi, wo, g1(x, wi.z), g1(x, wo.z));
        if (!(fabs(a - b) <= 1e-12 * fabs(a) + 1e-300))
            return -1;
    }
    return 0;
}

static double seed(const ref *x, sim_vec w, double gw)
{
    return x->seedscale * bsdf_g(x, x->wib, w, x->gib, gw);
}

static int panel_of(const ref *x, double th)
{
    int i;
    if (th < x->thc)
        i = (int)(th / x->thc * x->np1);
    else
        i = x->np1 + (int)((th - x->thc) / (HALF_PI - x->thc) * x->np2);
    if (i < 0)
        i = 0;
    if (i >= x->np)
        i = x->np - 1;
    /* guard the rounding at breakpoints */
    while (i > 0 && th < x->pb[i])
        i--;
    while (i + 1 < x->np && th >= x->pb[i + 1])
        i++;
    return i;
}

/* Lagrange weights l[0..p-1] of panel i at th (barycentric form). */
static void lagrange(const ref *x, int i, double th, double *l)
{
    const double *t = x->th + i * x->p, *b = x->bw + i * x->p;
    double s = 0.0;
    for (int j = 0; j < x->p; j++) {
        double d = th - t[j];
        if (d == 0.0) {
            for (int k = 0; k < x->p; k++)
                l[k] = k == j;
            return;
        }
        l[j] = b[j] / d;
        s += l[j];
    }
    for (int j = 0; j < x->p; j++)
        l[j] /= s;
}

/* cos(k ph), k = 0..M, into c. */
static void cos_table(int M, double ph, double *c)
{
    double c1 = cos(ph);
    c[0] = 1.0;
    if (M >= 1)
        c[1] = c1;
    for (int k = 2; k <= M; k++)
        c[k] = 2.0 * c1 * c[k - 1] - c[k - 2];
}

/* h at the 7 x 7 nodes of a cell, from the cosine series (H). Plain and
 * polar-curved cells share the azimuth down a column, transposed ones the
 * polar angle along a row; the cosines are redone only when it changes. */
static void field_cell(ref *x, const double *th, const double *ph, double *hv)
{
    int M = x->M, p = x->p;
    double *ct = x->work; /* M + 1 */
    int col = ph[0] == ph[KN]; /* azimuth constant down columns */
    for (int a = 0; a < KN; a++) {
        int last = -1;
        double G[MAX_P], lastph = NAN;
        for (int b = 0; b < KN; b++) {
            int q = col ? b * KN + a : a * KN + b, pi = panel_of(x, th[q]);
            if (ph[q] != lastph) {
                cos_table(M, ph[q], ct);
                lastph = ph[q];
                last = -1;
            }
            if (pi != last) {
                for (int c = 0; c < p; c++) {
                    const double *Hc = x->H + (size_t)(pi * p + c) * (M + 1);
                    double s = 0.0;
                    for (int k = 0; k <= M; k++)
                        s += Hc[k] * ct[k];
                    G[c] = s;
                }
                last = pi;
            }
            double l[MAX_P], s = 0.0;
            lagrange(x, pi, th[q], l);
            for (int c = 0; c < p; c++)
                s += l[c] * G[c];
            hv[q] = s;
        }
    }
}

/* ---------- adaptive cubature ---------- */

static int cub_init(cubature *c, int cap)
{
    memset(c, 0, sizeof *c);
    c->cap = cap;
    c->r = malloc(sizeof(region) * (size_t)cap);
    c->wf = malloc(sizeof(double) * 4 * KN2 * (size_t)cap);
    c->heap = malloc(sizeof(int) * (size_t)cap);
    c->freel = malloc(sizeof(int) * (size_t)cap);
    c->capstack = 1024;
    c->stack = malloc(sizeof(*c->stack) * (size_t)c->capstack);
    return c->r && c->wf && c->heap && c->freel && c->stack ? 0 : -1;
}

static void cub_free(cubature *c)
{
    free(c->r);
    free(c->wf);
    free(c->heap);
    free(c->freel);
    free(c->stack);
    memset(c, 0, sizeof *c);
}

static int push_box(cubature *c, box b, int kink_from, int centred)
{
    if (c->nstack == c->capstack) {
        int nc = c->capstack * 2;
        struct pending *s = realloc(c->stack, sizeof(*s) * (size_t)nc);
        if (!s)
            return -1;
        c->stack = s;
        c->capstack = nc;
    }
    c->stack[c->nstack++] = (struct pending){b, kink_from, centred};
    return 0;
}

static void heap_up(cubature *c, int i)
{
    while (i > 0) {
        int p = (i - 1) / 2;
        if (c->r[c->heap[p]].err >= c->r[c->heap[i]].err)
            break;
        int t = c->heap[p];
        c->heap[p] = c->heap[i];
        c->heap[i] = t;
        i = p;
    }
}

static void heap_down(cubature *c, int i)
{
    for (;;) {
        int l = 2 * i + 1, r = l + 1, m = i;
        if (l < c->n && c->r[c->heap[l]].err > c->r[c->heap[m]].err)
            m = l;
        if (r < c->n && c->r[c->heap[r]].err > c->r[c->heap[m]].err)
            m = r;
        if (m == i)
            return;
        int t = c->heap[m];
        c->heap[m] = c->heap[i];
        c->heap[i] = t;
        i = m;
    }
}

/* Arc lengths of a plain cell: polar, and azimuthal at its widest. */
static double arc_t(const box *b) { return b->t1 - b->t0; }
static double arc_p(const box *b) { return (b->p1 - b->p0) * sin(fmin(b->t1, HALF_PI)); }

static box plain_box(double t0, double t1, double p0, double p1)
{
    box b = {t0, t1, p0, p1, 0.0, 1.0, -1, -1, 0, 0, 0};
    return b;
}

static void split(const box *b, box *c1, box *c2)
{
    *c1 = *b;
    *c2 = *b;
    if (arc_t(b) >= arc_p(b))
        c1->t1 = c2->t0 = 0.5 * (b->t0 + b->t1);
    else
        c1->p1 = c2->p0 = 0.5 * (b->p0 + b->p1);
}

/* Angle from d to the nearest point of a plain cell (near enough: d's
 * polar coordinates clamped into the cell). */
static double box_dist(const box *b, sim_vec d)
{
    double th = theta_of(d), ph = atan2(d.y, d.x);
    double t = fmin(fmax(th, b->t0), b->t1);
    double best = 1e9;
    for (int s = -1; s <= 1; s++) {
        double q = ph + 2.0 * M_PI * s, pc = fmin(fmax(q, b->p0), b->p1);
        double a = sim_angle(d, glass_dir(t, pc));
        if (a < best)
            best = a;
    }
    return best;
}

static kink make_kink(sim_vec c, double radius)
{
    kink k = {c, cos(radius), theta_of(c), atan2(c.y, c.x)};
    return k;
}

/* The two polar angles where kink k meets azimuth ph (the circle in
 * cos th A + sin th B = cos r form); 0 if it does not. */
static int kink_roots(const kink *k, double ph, double *r0, double *r1, double *half)
{
    double A = cos(k->tc), B = sin(k->tc) * cos(ph - k->pc), r = hypot(A, B);
    if (r < 1e-15 || fabs(k->cosr) > r)
        return 0;
    double d = atan2(B, A), al = acos(k->cosr / r);
    *r0 = d - al;
    *r1 = d + al;
    *half = al;
    return 1;
}

static double kink_root(const kink *k, double ph, int branch)
{
    double r0, r1, h;
    if (!kink_roots(k, ph, &r0, &r1, &h))
        return 0.0; /* cannot happen for a cell that was cut along it */
    return branch > 0 ? r1 : r0;
}

/* The two azimuths where kink k meets polar angle th, brought nearest to
 * [p0, p1] by whole turns; 0 if it does not. */
static int kink_az_roots(const kink *k, double th, double p0, double p1, double *r0, double *r1, double *half)
{
    double d = sin(th) * sin(k->tc);
    if (fabs(d) < 1e-15)
        return 0;
    double C = (k->cosr - cos(th) * cos(k->tc)) / d;
    if (fabs(C) > 1.0)
        return 0;
    double al = acos(C), mid = 0.5 * (p0 + p1), r[2] = {k->pc - al, k->pc + al};
    for (int i = 0; i < 2; i++)
        r[i] += 2.0 * M_PI * round((mid - r[i]) / (2.0 * M_PI));
    *r0 = r[0];
    *r1 = r[1];
    *half = fmin(al, M_PI - al);
    return 1;
}

static double kink_az_root(const kink *k, double th, const box *b, int branch)
{
    double r0, r1, h;
    if (!kink_az_roots(k, th, b->p0, b->p1, &r0, &r1, &h))
        return 0.0; /* cannot happen for a cell that was cut along it */
    return branch > 0 ? r1 : r0;
}

/* The inner variable's bounds at outer value u (azimuth, or polar angle
 * for a transposed cell). */
static void bounds(const cubature *c, const box *b, double u, double *L, double *U)
{
    if (b->tr) {
        *L = b->lo < 0 ? b->p0 : kink_az_root(&c->k[(int)b->lo], u, b, b->lob);
        *U = b->hi < 0 ? b->p1 : kink_az_root(&c->k[(int)b->hi], u, b, b->hib);
    } else {
        *L = b->lo < 0 ? b->t0 : kink_root(&c->k[(int)b->lo], u, b->lob);
        *U = b->hi < 0 ? b->t1 : kink_root(&c->k[(int)b->hi], u, b->hib);
    }
}

/* Nodes of a cell (7 x 7 Kronrod in the outer variable and s), their
 * directions and weights with the area element. */
static void cell_nodes(const cubature *c, const box *b, double *th, double *ph, double *wt, sim_vec *w)
{
    double sm = 0.5 * (b->s0 + b->s1), sh = 0.5 * (b->s1 - b->s0);
    if (b->tr) {
        double tm = 0.5 * (b->t0 + b->t1), th_ = 0.5 * (b->t1 - b->t0);
        for (int i = 0; i < KN; i++) {
            double t = tm + th_ * kx[i], st = sin(t), ctt = cos(t), L, U;
            bounds(c, b, t, &L, &U);
            for (int j = 0; j < KN; j++) {
                int q = i * KN + j;
                th[q] = t;
                ph[q] = L + (U - L) * (sm + sh * kx[j]);
                w[q] = sim_v(st * cos(ph[q]), st * sin(ph[q]), -ctt);
                wt[q] = kw[i] * kw[j] * th_ * sh * (U - L) * st;
            }
        }
        return;
    }
    double pm = 0.5 * (b->p0 + b->p1), ph_ = 0.5 * (b->p1 - b->p0);
    for (int j = 0; j < KN; j++) {
        double p = pm + ph_ * kx[j], L, U, cp = cos(p), sp = sin(p);
        bounds(c, b, p, &L, &U);
        for (int i = 0; i < KN; i++) {
            int q = i * KN + j;
            ph[q] = p;
            th[q] = L + (U - L) * (sm + sh * kx[i]);
            double st = sin(th[q]);
            w[q] = sim_v(st * cp, st * sp, -cos(th[q]));
            wt[q] = kw[i] * kw[j] * sh * ph_ * (U - L) * st;
        }
    }
}

static double eval_box(ref *x, cell_fn fn, void *fc, const box *b, double *wf)
{
    double th[KN2], ph[KN2], wt[KN2], f[KN2];
    sim_vec w[KN2];
    cell_nodes(&x->cub, b, th, ph, wt, w);
    fn(fc, w, th, ph, f);
    x->evals += KN2;
    double s = 0.0;
    for (int q = 0; q < KN2; q++) {
        wf[q] = f[q] * wt[q];
        s += wf[q];
    }
    return s;
}

/* Does kink k cross cell b as one smooth branch from one end of its outer
 * range to the other, strictly inside its inner bounds (tr: as a graph
 * over the polar angle)? 1 yes (the branch in *br), 0 it stays out, -1 it
 * crosses otherwise (a corner, a turn, two branches). */
static int kink_cut(const cubature *c, const box *b, int k, int tr, signed char *br)
{
    int inside = 0, outside = 0, branch = 0, bad = 0;
    double u0 = tr ? b->t0 : b->p0, u1 = tr ? b->t1 : b->p1;
    for (int j = -1; j <= KN; j++) {
        double u = j < 0 ? u0 : j == KN ? u1 : 0.5 * (u0 + u1) + 0.5 * (u1 - u0) * kx[j];
        double L, U, r0, r1, h;
        bounds(c, b, u, &L, &U);
        double m = 1e-9 * (1.0 + U - L);
        int n = 0, which = 0, got = tr ? kink_az_roots(&c->k[k], u, b->p0, b->p1, &r0, &r1, &h)
                                       : kink_roots(&c->k[k], u, &r0, &r1, &h);
        if (got) {
            if (r0 > L + m && r0 < U - m)
                n++, which = -1;
            if (r1 > L + m && r1 < U - m)
                n++, which = 1;
            if (n && h < 0.02) /* near where the two branches meet */
                bad = 1;
        }
        if (n == 0)
            outside++;
        else if (n == 1 && (branch == 0 || branch == which)) {
            inside++;
            branch = which;
        } else
            bad = 1;
    }
    if (bad || (inside && outside))
        return -1;
    if (!inside)
        return 0;
    *br = (signed char)branch;
    return 1;
}

/* A region is a cell evaluated alone (nb = 1; its error bound is its
 * absolute integral, so only negligible cells stay so) or a cell whose four
 * quadrants are evaluated (nb = 4; their disagreement with the cell's own
 * value is the error estimate, in both directions: a split along one only
 * is blind to a cliff across the other). Returns the id, or -1 when the
 * pool is full. */
static int region_id(cubature *c)
{
    if (c->nfree == 0 && c->n >= c->cap)
        return -1;
    return c->nfree ? c->freel[--c->nfree] : c->n;
}

static void region_push(cubature *c, int id)
{
    c->heap[c->n++] = id;
    heap_up(c, c->n - 1);
}

static int single_region(ref *x, cell_fn fn, void *fc, const box *b)
{
    cubature *c = &x->cub;
    int id = region_id(c);
    if (id < 0)
        return -1;
    region *r = &c->r[id];
    double *wf = c->wf + (size_t)id * 4 * KN2, a = 0.0;
    r->nb = 1;
    r->b[0] = *b;
    r->v[0] = eval_box(x, fn, fc, b, wf);
    for (int k = 0; k < KN2; k++)
        a += fabs(wf[k]);
    r->err = a;
    region_push(c, id);
    return id;
}

static int quad_region(ref *x, cell_fn fn, void *fc, const box *b, double parent)
{
    cubature *c = &x->cub;
    int id = region_id(c);
    if (id < 0)
        return -1;
    region *r = &c->r[id];
    double sm = 0.5 * (b->s0 + b->s1), pm = 0.5 * (b->p0 + b->p1), tm = 0.5 * (b->t0 + b->t1);
    r->nb = 4;
    for (int k = 0; k < 4; k++) {
        if (b->lo < 0 && b->hi < 0) { /* plain cells stay plain: s spans [t0, t1] */
            r->b[k] = plain_box(k & 2 ? tm : b->t0, k & 2 ? b->t1 : tm, k & 1 ? pm : b->p0, k & 1 ? b->p1 : pm);
            continue;
        }
        r->b[k] = *b;
        if (k & 2)
            r->b[k].s0 = sm;
        else
            r->b[k].s1 = sm;
        if (b->tr) { /* the outer variable is the polar angle */
            if (k & 1)
                r->b[k].t0 = tm;
            else
                r->b[k].t1 = tm;
        } else if (k & 1)
            r->b[k].p0 = pm;
        else
            r->b[k].p1 = pm;
    }
    double *wf = c->wf + (size_t)id * 4 * KN2, sum = 0.0;
    for (int k = 0; k < 4; k++) {
        r->v[k] = eval_box(x, fn, fc, &r->b[k], wf + k * KN2);
        sum += r->v[k];
    }
    r->err = fabs(parent - sum);
    region_push(c, id);
    return id;
}

/* Cut cell b along the kinks (from k0 on) that cross it as one smooth
 * branch, into at most 4 pieces. Returns their number (1: none crosses). */
static int cut_along_kinks(const cubature *c, const box *b, int k0, box *out, int room)
{
    int plain = b->lo < 0 && b->hi < 0;
    for (int k = k0; k < c->nk && room >= 2 && b->s0 == 0.0 && b->s1 == 1.0; k++) {
        if (b->lo == k || b->hi == k)
            continue;
        signed char br;
        int tr = b->tr, cut = kink_cut(c, b, k, tr, &br);
        if (cut < 0 && plain && kink_cut(c, b, k, !tr, &br) == 1)
            cut = 1, tr = !tr; /* steep there: a graph over the other variable */
        if (cut != 1)
            continue;
        box lo = *b, hi = *b;
        lo.tr = hi.tr = (signed char)tr;
        lo.hi = (signed char)k, lo.hib = br;
        hi.lo = (signed char)k, hi.lob = br;
        int n = cut_along_kinks(c, &lo, k + 1, out, room - 1);
        return n + cut_along_kinks(c, &hi, k + 1, out + n, room - n);
    }
    out[0] = *b;
    return 1;
}

/* Refine one cell whose integral is known: cut it along the kinks that
 * cross it, or else into quadrants. A cut is not trusted by its agreement
 * with the uncut cell (both can miss the same cusp): its error is at least
 * a hundredth of its size, so a cut that matters is refined once more. */
static int refine(ref *x, cell_fn fn, void *fc, const box *b, double parent)
{
    cubature *c = &x->cub;
    box piece[4];
    int np = cut_along_kinks(c, b, 0, piece, 4);
    if (np == 1)
        return quad_region(x, fn, fc, b, parent);
    int id = region_id(c);
    if (id < 0)
        return -1;
    region *r = &c->r[id];
    r->nb = np;
    double *wf = c->wf + (size_t)id * 4 * KN2, sum = 0.0, mag = 0.0;
    for (int k = 0; k < np; k++) {
        r->b[k] = piece[k];
        r->v[k] = eval_box(x, fn, fc, &r->b[k], wf + k * KN2);
        sum += r->v[k];
        mag += fabs(r->v[k]);
    }
    r->err = fmax(fabs(parent - sum), 0.01 * mag);
    region_push(c, id);
    return id;
}

static double region_value(const region *r)
{
    double s = 0.0;
    for (int k = 0; k < r->nb; k++)
        s += r->v[k];
    return s;
}

/* Integrate over th breakpoints tb[0..ntb] x ph in [p0, p1] (nph0 cells).
 * Leaves stay in x->cub for callers that accumulate moments. Returns 0, -1
 * out of memory, -2 more starting cells than the pool holds. */
static int cubature_run(ref *x, cell_fn fn, void *fc, const double *tb, int ntb, double p0, double p1, int nph0,
                        const center *cen, int ncen, const kink *kinks, int nk, double floor_abs, double *res)
{
    cubature *c = &x->cub;
    c->n = c->nfree = c->nstack = 0;
    c->nk = nk;
    for (int k = 0; k < nk; k++)
        c->k[k] = kinks[k];
    x->integrals++;
    for (int i = 0; i < ntb; i++)
        for (int j = 0; j < nph0; j++)
            if (push_box(c, plain_box(tb[i], tb[i + 1], p0 + (p1 - p0) * j / nph0, p0 + (p1 - p0) * (j + 1) / nph0),
                         0, 0))
                return -1;
    int full = 0;
    /* Prepare the starting cells: plain cells near lobe centres are cut
     * down to the lobe width. */
    while (c->nstack > 0) {
        struct pending pd = c->stack[--c->nstack];
        box b = pd.b;
        if (!pd.centred) {
            int cut = 0;
            double size = fmax(arc_t(&b), arc_p(&b));
            for (int k = 0; k < ncen && !cut; k++)
                if (size > 2.0 * cen[k].w && box_dist(&b, cen[k].d) < 2.0 * cen[k].w)
                    cut = 1;
            if (cut && size > 1e-7) {
                box b1, b2;
                split(&b, &b1, &b2);
                if (push_box(c, b1, 0, 0) || push_box(c, b2, 0, 0))
                    return -1;
                continue;
            }
        }
        if (single_region(x, fn, fc, &b) < 0)
            return -2; /* the starting cells alone exceed the pool */
    }
    double sv = 0.0, se = 0.0;
    for (int i = 0; i < c->n; i++) {
        region *r = &c->r[c->heap[i]];
        sv += region_value(r);
        se += r->err;
    }
    while (se > fmax(x->eps * fabs(sv), floor_abs) && c->n > 0) {
        if (c->n + 4 > c->cap) {
            full = 1;
            break;
        }
        int id = c->heap[0];
        c->heap[0] = c->heap[--c->n];
        heap_down(c, 0);
        region r = c->r[id];
        c->freel[c->nfree++] = id;
        sv -= region_value(&r);
        se -= r.err;
        for (int k = 0; k < r.nb; k++) {
            int q = refine(x, fn, fc, &r.b[k], r.v[k]);
            if (q < 0)
                return -1; /* cannot happen: room was checked */
            sv += region_value(&c->r[q]);
            se += c->r[q].err;
        }
    }
    if (full)
        x->capped++;
    sv = 0.0;
    for (int i = 0; i < c->n; i++)
        sv += region_value(&c->r[c->heap[i]]);
    *res = sv;
    return 0;
}

/* ---------- integrands ---------- */

enum { I_ROW, I_B, I_POINT, I_GATHER, I_FLUX };

typedef struct {
    ref *x;
    int kind;
    sim_vec o;                           /* output direction (glass, or air for I_GATHER) */
    double go;                           /* its Smith G1 */
    double (*wfun)(const ref *, double); /* I_FLUX: weight of g cos th, by th */
} icx;

static icx make_icx(ref *x, int kind, sim_vec o)
{
    icx c = {x, kind, o, g1(x, o.z), NULL};
    return c;
}

static void cell_integrand(void *vc, const sim_vec *w, const double *th, const double *ph, double *f)
{
    (void)ph;
    icx *c = vc;
    ref *x = c->x;
    double hv[KN2], ct = 0.0, gw = 0.0, P = 0.0, last = -1.0;
    int need_h = c->kind == I_POINT || c->kind == I_GATHER || c->kind == I_FLUX;
    if (need_h)
        field_cell(x, th, ph, hv);
    for (int q = 0; q < KN2; q++) {
        if (th[q] != last) { /* plain cells share the polar angle along a row */
            last = th[q];
            ct = cos(th[q]);
            gw = g1(x, ct);
            P = c->kind == I_FLUX ? c->wfun(x, th[q]) : round_trip(x, ct) * ct;
        }
        sim_vec v = w[q];
        double k, s;
        if (P == 0.0) {
            f[q] = 0.0;
            continue;
        }
        switch (c->kind) {
        case I_ROW: /* k(o, w) P: the rough face's glass reflection after the round trip */
            f[q] = bsdf_g(x, rot_pi(v), c->o, gw, c->go) * P;
            break;
        case I_B:
            s = seed(x, v, gw);
            f[q] = s > 0.0 ? bsdf_g(x, rot_pi(v), c->o, gw, c->go) * P * s : 0.0;
            break;
        case I_POINT:
        case I_GATHER: /* the glass reflection, or the glass-to-air transmission */
            k = bsdf_g(x, rot_pi(v), c->o, gw, c->go);
            f[q] = k > 0.0 ? k * P * (seed(x, v, gw) + hv[q]) : 0.0;
            break;
        default: /* I_FLUX: P already holds the weight times cos */
            f[q] = P * (seed(x, v, gw) + hv[q]);
            break;
        }
    }
}

/* The kinks of the integrands: the rough face's glass reflection k(o, .)
 * reaches total internal reflection at the facet where the angle between
 * R_pi w and o is 2 thc; the seed of a rough back (the beam's glass
 * reflection) where the angle between w and the beam's wi is 2 thc; the
 * glass-to-air transmission toward air direction o stops where the angle
 * between R_pi w and -o is acos(1/n). */
static kink kink_reflect(const ref *x, sim_vec o) { return make_kink(rot_pi(o), 2.0 * x->thc); }
static kink kink_seed(const ref *x) { return make_kink(x->wib, 2.0 * x->thc); }
static kink kink_exit(const ref *x, sim_vec o) { return make_kink(rot_pi(sim_neg(o)), acos(1.0 / x->n)); }

/* ---------- resolution and grid ---------- */

static void free_ref(ref *x)
{
    if (x->ndf_ok)
        sim_ndf_free(&x->ndf);
    free(x->pb);
    free(x->th);
    free(x->bw);
    free(x->lu);
    free(x->piv);
    free(x->H);
    free(x->work);
    free(x->alb);
    cub_free(&x->cub);
    memset(x, 0, sizeof *x);
}

/* The ladder: each level refines the polar panels and the azimuth grid by
 * 1.25 and tightens the cubature by 2.5. The grid follows the glass
 * reflection lobe (2 tilts wide), but never coarser than 12 deg panels of
 * 6 nodes and 0.3 rad in azimuth: a wide lobe still meets the kink of the
 * polished face at the critical angle and the falling albedo near grazing. */
static void level_params(ref *x, int level, const ref_opts *o)
{
    double r = pow(1.25, level - 1) * (o && o->grid > 0.0 ? o->grid : 1.0);
    double ht = fmin(1.5 * x->wr, 12.0 * M_PI / 180.0) / r;
    x->p = o && o->p >= 2 && o->p <= MAX_P ? o->p : 6;
    x->np1 = (int)ceil(x->thc / ht);
    x->np2 = (int)ceil((HALF_PI - x->thc) / ht);
    x->np = x->np1 + x->np2;
    x->nt = x->np * x->p;
    x->M = (int)ceil(M_PI * r / fmin(x->wr, 0.3));
    x->eps = o && o->eps > 0.0 ? o->eps : 1e-3 * pow(0.4, level - 1);
}

static int build_grid(ref *x)
{
    x->pb = malloc(sizeof(double) * (size_t)(x->np + 1));
    x->th = malloc(sizeof(double) * (size_t)x->nt);
    x->bw = malloc(sizeof(double) * (size_t)x->nt);
    if (!x->pb || !x->th || !x->bw)
        return -1;
    for (int i = 0; i <= x->np1; i++)
        x->pb[i] = x->thc * i / x->np1;
    for (int i = 1; i <= x->np2; i++)
        x->pb[x->np1 + i] = x->thc + (HALF_PI - x->thc) * i / x->np2;
    x->pb[x->np1] = x->thc;
    x->pb[x->np] = HALF_PI;
    for (int i = 0; i < x->np; i++) {
        double t[MAX_P], w[MAX_P];
        sim_gl(x->p, x->pb[i], x->pb[i + 1], t, w);
        double h = 0.5 * (x->pb[i + 1] - x->pb[i]);
        for (int j = 0; j < x->p; j++) {
            double b = 1.0;
            for (int k = 0; k < x->p; k++)
                if (k != j)
                    b *= (t[j] - t[k]) / h;
            x->th[i * x->p + j] = t[j];
            x->bw[i * x->p + j] = 1.0 / b;
        }
    }
    return 0;
}

/* In-place LU with partial pivoting of an n x n row-major matrix. 0, or -1
 * when singular. */
static int lu_factor(double *a, int n, int *piv)
{
    for (int k = 0; k < n; k++) {
        int p = k;
        for (int i = k + 1; i < n; i++)
            if (fabs(a[(size_t)i * n + k]) > fabs(a[(size_t)p * n + k]))
                p = i;
        piv[k] = p;
        if (a[(size_t)p * n + k] == 0.0)
            return -1;
        if (p != k)
            for (int j = 0; j < n; j++) {
                double t = a[(size_t)k * n + j];
                a[(size_t)k * n + j] = a[(size_t)p * n + j];
                a[(size_t)p * n + j] = t;
            }
        double d = a[(size_t)k * n + k];
        for (int i = k + 1; i < n; i++) {
            double *ri = a + (size_t)i * n, *rk = a + (size_t)k * n;
            double m = ri[k] / d;
            ri[k] = m;
            if (m != 0.0)
                for (int j = k + 1; j < n; j++)
                    ri[j] -= m * rk[j];
        }
    }
    return 0;
}

static void lu_solve(const double *a, int n, const int *piv, double *b)
{
    for (int k = 0; k < n; k++) {
        double t = b[piv[k]];
        b[piv[k]] = b[k];
        b[k] = t;
    }
    for (int i = 0; i < n; i++) {
        double s = b[i];
        for (int j = 0; j < i; j++)
            s -= a[(size_t)i * n + j] * b[j];
        b[i] = s;
    }
    for (int i = n - 1; i >= 0; i--) {
        double s = b[i];
        for (int j = i + 1; j < n; j++)
            s -= a[(size_t)i * n + j] * b[j];
        b[i] = s / a[(size_t)i * n + i];
    }
}

/* Add the leaves of the last cubature to row a of the moments
 * C[k][a][c] = int k(o_a, w) P(th) l_c(th) cos(k ph) dw (x2: half range). */
static void accumulate_row(ref *x, int a, double *C)
{
    cubature *cb = &x->cub;
    int M = x->M, p = x->p, nt = x->nt;
    double *ct = x->work;
    for (int h = 0; h < cb->n; h++) {
        int id = cb->heap[h];
        for (int s = 0; s < cb->r[id].nb; s++) {
            const double *wf = cb->wf + (size_t)id * 4 * KN2 + s * KN2;
            double th[KN2], ph[KN2], wt[KN2];
            sim_vec w[KN2];
            cell_nodes(cb, &cb->r[id].b[s], th, ph, wt, w);
            for (int j = 0; j < KN; j++) {
                for (int i = 0; i < KN; i++) {
                    int q = i * KN + j, pi = panel_of(x, th[q]);
                    if (i == 0 || ph[q] != ph[q - KN])
                        cos_table(M, ph[q], ct);
                    double l[MAX_P], v = 2.0 * wf[q];
                    if (v == 0.0)
                        continue;
                    lagrange(x, pi, th[q], l);
                    for (int c = 0; c < p; c++) {
                        double *row = C + (size_t)a * nt + (size_t)pi * p + c, lv = l[c] * v;
                        for (int k = 0; k <= M; k++)
                            row[(size_t)k * nt * nt] += lv * ct[k];
                    }
                }
            }
        }
    }
}

/* Largest eigenvalue of the mode-0 operator (it bounds all modes: the
 * kernel is positive), by power iteration. */
static double spectral_radius(const double *C0, int n, double *v, double *u)
{
    for (int i = 0; i < n; i++)
        v[i] = 1.0;
    double lam = 0.0;
    for (int it = 0; it < 400; it++) {
        double nu = 0.0, nv = 0.0;
        for (int i = 0; i < n; i++) {
            double s = 0.0;
            for (int j = 0; j < n; j++)
                s += C0[(size_t)i * n + j] * v[j];
            u[i] = s;
            nu += s * s;
            nv += v[i] * v[i];
        }
        if (nu == 0.0)
            return 0.0;
        lam = sqrt(nu / nv);
        double sc = 1.0 / sqrt(nu);
        for (int i = 0; i < n; i++)
            v[i] = u[i] * sc;
    }
    return lam;
}

/* The kernel moments row by row and the LU factors of every mode. */
static int build_modes(ref *x, char *err, size_t errlen)
{
    int nt = x->nt, M = x->M;
    size_t sz = (size_t)(M + 1) * nt * nt;
    x->lu = calloc(sz, sizeof(double));
    x->piv = malloc(sizeof(int) * (size_t)(M + 1) * nt);
    if (!x->lu || !x->piv) {
        snprintf(err, errlen, "out of memory for the mode matrices");
        return -1;
    }
    for (int a = 0; a < nt; a++) {
        icx c = make_icx(x, I_ROW, glass_dir(x->th[a], 0.0));
        center cen = {c.o, x->wr};
        double v;
        int nph0 = M / 2 > 4 ? M / 2 : 4;
        kink kk = kink_reflect(x, c.o);
        int rc = cubature_run(x, cell_integrand, &c, x->pb, x->np, 0.0, M_PI, nph0, &cen, 1, &kk, 1, 1e-3 * x->eps, &v);
        if (rc) {
            snprintf(err, errlen, rc == -2 ? "kernel row needs more cells than the pool holds" : "out of memory");
            return -1;
        }
        accumulate_row(x, a, x->lu);
    }
    double *v = malloc(sizeof(double) * 2 * (size_t)nt);
    if (!v) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    double rho = spectral_radius(x->lu, nt, v, v + nt);
    free(v);
    if (!(rho < 1.0 - 1e-9)) {
        snprintf(err, errlen,
                 "energy grows bounce after bounce (spectral radius %.6f >= 1): the face's albedo exceeds 1 "
                 "(shadowing off on a rough face?)",
                 rho);
        return -1;
    }
    for (int k = 0; k <= M; k++) {
        double *A = x->lu + (size_t)k * nt * nt;
        for (size_t i = 0; i < (size_t)nt * nt; i++)
            A[i] = -A[i];
        for (int i = 0; i < nt; i++)
            A[(size_t)i * nt + i] += 1.0;
        if (lu_factor(A, nt, x->piv + (size_t)k * nt)) {
            snprintf(err, errlen, "singular mode matrix %d", k);
            return -1;
        }
    }
    return 0;
}

static int setup(ref *x, const sim_scene *s, int level, const ref_opts *o, char *err, size_t errlen)
{
    memset(x, 0, sizeof *x);
    x->n = s->n;
    x->thick = s->thickness;
    x->absorb = s->absorption;
    x->front = s->rough == SIM_ROUGH_FRONT;
    if (sim_ndf_init(&x->ndf, &s->ndf, s->shadowing, err, errlen))
        return -1;
    x->ndf_ok = 1;
    x->rough.ndf = &x->ndf;
    x->rough.n = s->n;
    x->fast_d = (s->ndf.family == SIM_NDF_BECKMANN || s->ndf.family == SIM_NDF_GGX) && s->ndf.n_nodes == 0;
    x->cos_tmax = cos(x->ndf.tilt_max);
    x->a2 = s->ndf.width * s->ndf.width;
    if (check_bsdf(x)) {
        snprintf(err, errlen, "internal: the reference's BSDF departs from sim_rough_bsdf");
        return -1;
    }
    x->thc = asin(1.0 / s->n);
    double tau = sim_ndf_tilt_scale(&s->ndf);
    x->wr = fmin(fmax(2.0 * tau, 0.2 * M_PI / 180.0), 0.6);
    x->wt = fmin(fmax(tau * (1.0 - 1.0 / s->n), 0.02 * M_PI / 180.0), 0.6);
    level_params(x, level, o);
    if (x->nt > MAX_NT || x->M > MAX_M || (double)x->nt * x->nt * (x->M + 1) > 2.0e7 ||
        (size_t)x->nt * (x->M + 1) > MAX_UNKNOWNS) {
        snprintf(err, errlen,
                 "the density is too narrow for the reference at level %d (%d x %d glass nodes); use a lower level",
                 level, x->nt, x->M + 1);
        return -1;
    }
    x->work = malloc(sizeof(double) * (size_t)(x->M + 1));
    x->H = calloc((size_t)x->nt * (x->M + 1), sizeof(double));
    if (!x->work || !x->H || build_grid(x) || cub_init(&x->cub, 30000)) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    int rc = build_modes(x, err, errlen);
    x->evals_rows = x->evals;
    return rc;
}

/* ---------- one incidence ---------- */

/* Polar breakpoints {0, thc, extras, pi/2}, sorted (n_extra <= 2).
 * Returns the number of cells. */
static int polar_breaks(const ref *x, const double *extra, int n_extra, double *tb)
{
    int n = 0;
    tb[n++] = 0.0;
    tb[n++] = x->thc;
    for (int k = 0; k < n_extra; k++)
        if (extra[k] > 1e-6 && extra[k] < HALF_PI - 1e-6 && fabs(extra[k] - x->thc) > 1e-6)
            tb[n++] = extra[k];
    tb[n++] = HALF_PI;
    for (int i = 1; i < n; i++)
        for (int j = i; j > 0 && tb[j] < tb[j - 1]; j--) {
            double t = tb[j];
            tb[j] = tb[j - 1];
            tb[j - 1] = t;
        }
    return n - 1;
}

/* Where a transmission between air direction a and the glass needs facets
 * tilted 90 deg (the half vector in the surface): the polar angle acos(a.z
 * / n) of the glass direction. A density that does not vanish there (ggx)
 * makes the kernel jump; the breakpoint puts the jump on a cell edge. */
static double upright(const ref *x, sim_vec a) { return acos(fabs(a.z) / x->n); }

/* The largest of f over d and four points a width w around it. */
static double around_max(ref *x, sim_vec d, double w, double (*f)(ref *, const icx *, sim_vec), const icx *c)
{
    double th = theta_of(d), ph = atan2(d.y, d.x), m = f(x, c, d);
    double dp = w / fmax(sin(th), w);
    sim_vec q[4] = {glass_dir(fmax(th - w, 0.0), ph), glass_dir(fmin(th + w, HALF_PI - 1e-9), ph),
                    glass_dir(th, ph - dp), glass_dir(th, ph + dp)};
    for (int k = 0; k < 4; k++)
        m = fmax(m, f(x, c, q[k]));
    return m;
}

/* What multiplies the kernel lobe of a source integral: P cos S. */
static double ps_at(ref *x, const icx *c, sim_vec w)
{
    (void)c;
    double ct = -w.z;
    return round_trip(x, ct) * ct * seed(x, w, g1(x, ct));
}

/* What multiplies the seed lobe: k(o, w) P cos. */
static double kp_at(ref *x, const icx *c, sim_vec w)
{
    double ct = -w.z;
    return bsdf_g(x, rot_pi(w), c->o, g1(x, ct), c->go) * round_trip(x, ct) * ct;
}

/* b = K P S at every node. The in-plane column phi = pi first, at full
 * accuracy: it holds b's largest values, which set the absolute floor of
 * the others (a tenth of eps of the largest: a source is spread over the
 * whole field by the solve, and its errors with it; measured, a floor 100
 * times lower changes no output by 1e-5 of its curve's peak). A lobe
 * centre forces refinement only where the other factors can make it count. */
static int seed_source(ref *x, double *b)
{
    int nt = x->nt, M = x->M;
    double tb[5], bmax = 0.0, ex = upright(x, x->wib);
    int nb = polar_breaks(x, &ex, x->front, tb);
    for (int pass = 0; pass < 2; pass++)
        for (int a = 0; a < nt; a++)
            for (int j = 0; j <= M; j++) {
                if ((pass == 0) != (j == M))
                    continue;
                icx c = make_icx(x, I_B, glass_dir(x->th[a], j * M_PI / M));
                double floor_abs = pass == 0 ? 1e-5 * x->eps : 0.1 * x->eps * bmax;
                center cen[2];
                int nc = 0;
                if (pass == 0 || around_max(x, c.o, x->wr, ps_at, &c) > floor_abs)
                    cen[nc++] = (center){c.o, x->wr};
                if (pass == 0 || around_max(x, x->sc, x->sw, kp_at, &c) > floor_abs)
                    cen[nc++] = (center){x->sc, x->sw};
                double *v = &b[(size_t)a * (M + 1) + j];
                kink kk[2] = {kink_reflect(x, c.o), kink_seed(x)};
                int rc = cubature_run(x, cell_integrand, &c, tb, nb, -M_PI, M_PI, 8, cen, nc, kk, x->front ? 1 : 2,
                                      floor_abs, v);
                if (rc)
                    return rc;
                if (pass == 0)
                    bmax = fmax(bmax, fabs(*v));
            }
    return 0;
}

static int set_incidence(ref *x, double ti, char *err, size_t errlen)
{
    int nt = x->nt, M = x->M;
    double sr = sin(ti) / x->n, cr = sqrt(1.0 - sr * sr);
    x->ti = ti;
    x->th_r = asin(sr);
    if (x->front) {
        x->wib = sim_incident_dir(ti);
        x->seedscale = 1.0;
        x->sw = x->wt;
    } else {
        x->wib = sim_v(sr, 0.0, -cr);
        x->seedscale = (1.0 - sim_fresnel(cos(ti), 1.0, x->n)) * exp(-x->absorb * x->thick / cr);
        x->sw = x->wr;
    }
    x->gib = g1(x, x->wib.z);
    x->sc = sim_v(-sr, 0.0, -cr);
    size_t N = (size_t)nt * (M + 1);
    double *b = malloc(sizeof(double) * N), *bh = malloc(sizeof(double) * (size_t)(M + 1) * nt);
    double *cs = malloc(sizeof(double) * (size_t)(M + 1) * (M + 1));
    if (!b || !bh || !cs) {
        free(b);
        free(bh);
        free(cs);
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    long e0 = x->evals;
    int rc = seed_source(x, b);
    x->evals_source += x->evals - e0;
    if (rc) {
        free(b);
        free(bh);
        free(cs);
        snprintf(err, errlen, rc == -2 ? "seed integral needs more cells than the pool holds" : "out of memory");
        return -1;
    }
    /* discrete cosine transform of the azimuth nodes: bhat[k][a] */
    for (int k = 0; k <= M; k++)
        for (int j = 0; j <= M; j++)
            cs[k * (M + 1) + j] = cos(M_PI * (double)k * j / M) * ((j == 0 || j == M) ? 0.5 : 1.0) / M;
    for (int k = 0; k <= M; k++)
        for (int a = 0; a < nt; a++) {
            double s = 0.0;
            for (int j = 0; j <= M; j++)
                s += cs[k * (M + 1) + j] * b[(size_t)a * (M + 1) + j];
            bh[(size_t)k * nt + a] = s;
        }
    for (int k = 0; k <= M; k++) {
        double *v = bh + (size_t)k * nt;
        lu_solve(x->lu + (size_t)k * nt * nt, nt, x->piv + (size_t)k * nt, v);
        double e = (k == 0 || k == M) ? 1.0 : 2.0;
        for (int a = 0; a < nt; a++)
            x->H[(size_t)a * (M + 1) + k] = e * v[a];
    }
    free(b);
    free(bh);
    free(cs);
    return 0;
}

/* Glass direction that leaves through the polished face toward air
 * direction o (sample frame), in the rough face's frame: tangential part
 * o_t / n, heading away from the rough face. */
static sim_vec exit_dir(const ref *x, sim_vec o)
{
    double tx = o.x / x->n, ty = o.y / x->n;
    return sim_v(tx, ty, -sqrt(fmax(0.0, 1.0 - tx * tx - ty * ty)));
}

static int point_value_eps(ref *x, const sim_point *pt, double floor_abs, double *val, char *err, size_t errlen)
{
    int T = pt->side == SIM_SIDE_T;
    sim_vec os = sim_scatter_dir(pt->theta_s, pt->phi, T);
    int inplane = sin(pt->phi) == 0.0;
    double p0 = inplane ? 0.0 : -M_PI, fold = inplane ? 2.0 : 1.0;
    int nph = inplane ? 4 : 8;
    double tb[5], I, ex[2] = {upright(x, x->wib), 0.0};
    int nks = x->front ? 0 : 1;
    int rc;
    if (T == x->front) { /* through the polished face */
        sim_vec og = exit_dir(x, os);
        double cg = -og.z;
        icx c = make_icx(x, I_POINT, og);
        center cen[2] = {{og, x->wr}, {x->sc, x->sw}};
        kink kk[2] = {kink_reflect(x, og), kink_seed(x)};
        int nb = polar_breaks(x, ex, x->front, tb);
        double tr = (1.0 - sim_fresnel(cg, x->n, 1.0)) / (x->n * x->n);
        if (x->absorb > 0.0)
            tr *= exp(-x->absorb * x->thick / cg);
        /* the floor is on the output: on the integral it is floor / (fold tr) */
        double fl = tr > 0.0 ? floor_abs / (fold * tr) : 0.0;
        rc = cubature_run(x, cell_integrand, &c, tb, nb, p0, M_PI, nph, cen, 2, kk, 1 + nks, fl, &I);
        double g = seed(x, og, g1(x, og.z)) + fold * I;
        *val = tr * g;
    } else { /* through the rough face */
        sim_vec ol = x->front ? os : sim_v(os.x, os.y, -os.z);
        double first = x->seedscale * sim_rough_bsdf(&x->rough, x->wib, ol); /* the closed-form first order */
        icx c = make_icx(x, I_GATHER, ol);
        center cen[2] = {{exit_dir(x, ol), x->wt}, {x->sc, x->sw}};
        kink kk[2] = {kink_exit(x, ol), kink_seed(x)};
        ex[x->front] = upright(x, ol);
        int nb = polar_breaks(x, ex, 1 + x->front, tb);
        rc = cubature_run(x, cell_integrand, &c, tb, nb, p0, M_PI, nph, cen, 2, kk, 1 + nks, floor_abs / fold, &I);
        *val = first + fold * I;
    }
    if (rc) {
        snprintf(err, errlen, rc == -2 ? "output integral needs more cells than the pool holds" : "out of memory");
        return -1;
    }
    if (!(*val > 0.0)) /* ringing of the interpolated remainder in a far tail */
        *val = 0.0;
    return 0;
}

/* The points of one incidence. Outputs are few and their cubature error
 * goes straight into the answer: they get a tenth of the tolerance,
 * relative to their own value, but no finer than 1e-3 of that in units of
 * their curve's peak (side and incidence; from a first pass at 30 times
 * the tolerance): the tails of a curve would cost most and matter least. */
static int incidence_points(ref *x, const sim_point *pts, const size_t *idx, size_t m, double *bsdf, char *err,
                            size_t errlen)
{
    double eps = x->eps, peak[2] = {0.0, 0.0};
    int rc = 0;
    x->eps = 3.0 * eps;
    for (size_t k = 0; k < m && !rc; k++) {
        const sim_point *p = &pts[idx[k]];
        rc = point_value_eps(x, p, 0.0, &bsdf[idx[k]], err, errlen);
        peak[p->side == SIM_SIDE_R] = fmax(peak[p->side == SIM_SIDE_R], bsdf[idx[k]]);
    }
    x->eps = 0.1 * eps;
    for (size_t k = 0; k < m && !rc; k++) {
        const sim_point *p = &pts[idx[k]];
        rc = point_value_eps(x, p, 1e-3 * x->eps * peak[p->side == SIM_SIDE_R], &bsdf[idx[k]], err, errlen);
    }
    x->eps = eps;
    return rc;
}

/* ---------- energy bookkeeping ---------- */

#define ALB_N 360

/* The rough face's albedo for light from wi, in facet space (the normal m
 * of the facet that reflects or refracts it, like sim_rough_sample but
 * integrated): what = 0 the reflected fraction, 1 the transmitted one,
 * 2 the part of the visible facets' measure neither keeps (positive, so
 * the loss, a small difference of the first two, comes out to its own
 * relative accuracy), 3 that measure itself (the projected area over
 * cos, 1 + Lambda). */
typedef struct { ref *x; sim_vec wi; double gi; int what; sim_vec e1, e2, a; } acx;

static void albedo_cell(void *vc, const sim_vec *w, const double *th, const double *ph, double *f)
{
    (void)ph;
    acx *c = vc;
    ref *x = c->x;
    sim_vec wi = c->wi;
    double eta_i = wi.z > 0 ? 1.0 : x->n, eta_t = wi.z > 0 ? x->n : 1.0;
    (void)th;
    for (int i = 0; i < KN; i++) {
        for (int j = 0; j < KN; j++) {
            int q = i * KN + j;
            /* polar coordinates about a = the visible side's axis: F and
             * visibility depend on the polar angle alone */
            sim_vec m = sim_add(sim_add(sim_scale(c->e1, w[q].x), sim_scale(c->e2, w[q].y)), sim_scale(c->a, -w[q].z));
            double im = sim_dot(wi, m), D = ndf_D(x, m.z);
            f[q] = 0.0;
            if (D <= 0.0 || im * wi.z <= 0.0)
                continue;
            double cc = fabs(im), base = D * cc / fabs(wi.z);
            if (c->what == 3) {
                f[q] = base;
                continue;
            }
            double F = sim_fresnel(cc, eta_i, eta_t), kr = 0.0, kt = 0.0;
            sim_vec mf = im > 0 ? m : sim_neg(m);
            sim_vec o = sim_add(sim_scale(mf, 2.0 * cc), sim_neg(wi));
            if (o.z * wi.z > 0.0 && chi(o, m) > 0.0)
                kr = F * g1(x, o.z);
            double e = eta_i / eta_t, k = 1.0 - e * e * (1.0 - cc * cc);
            if (k >= 0.0) {
                o = sim_unit(sim_add(sim_scale(wi, -e), sim_scale(mf, e * cc - sqrt(k))));
                if (o.z * wi.z < 0.0 && chi(o, m) > 0.0)
                    kt = (1.0 - F) * g1(x, o.z);
            }
            f[q] = base * c->gi * (c->what == 0 ? kr : c->what == 1 ? kt : 1.0 - kr - kt);
        }
    }
}

static int albedo(ref *x, sim_vec wi, double *rho, double *tr, double *lost)
{
    /* wi in the xz-plane; a = wi on the air side, -wi on the glass side */
    sim_vec a = wi.z > 0 ? wi : sim_neg(wi), e1 = sim_v(a.z, 0.0, -a.x), e2 = sim_v(0.0, 1.0, 0.0);
    double bn = acos(fmin(1.0, a.z)); /* where m = n lies: polar angle bn, azimuth pi */
    double tb[4] = {0.0, x->thc, HALF_PI}, eps = x->eps, v[4];
    int nb = wi.z < 0 ? 2 : 1;
    if (nb == 1)
        tb[1] = HALF_PI;
    center cen = {glass_dir(bn, M_PI), fmax(0.5 * x->wr, 1e-3)};
    for (int what = 0; what < 4; what++) {
        acx c = {x, wi, g1(x, wi.z), what, e1, e2, a};
        x->eps = 1e-5;
        int rc = cubature_run(x, albedo_cell, &c, tb, nb, 0.0, M_PI, 4, &cen, 1, NULL, 0, 1e-7, &v[what]);
        x->eps = eps;
        if (rc)
            return rc;
    }
    /* the half range in facet azimuth: wi lies in the xz-plane */
    *rho = 2.0 * v[0];
    *tr = 2.0 * v[1];
    *lost = 2.0 * v[2] + (1.0 - g1(x, wi.z) * 2.0 * v[3]);
    return 0;
}

static double table_at(const double *t, double th)
{
    double u = th / HALF_PI * ALB_N;
    int i = (int)u;
    if (i < 0)
        i = 0;
    if (i >= ALB_N)
        i = ALB_N - 1;
    double s = u - i, p0 = t[i > 0 ? i - 1 : 0], p1 = t[i], p2 = t[i + 1], p3 = t[i + 2 <= ALB_N ? i + 2 : ALB_N];
    return p1 + 0.5 * s * (p2 - p0 + s * (2 * p0 - 5 * p1 + 4 * p2 - p3 + s * (3 * (p1 - p2) + p3 - p0)));
}

typedef struct { double rho[ALB_N + 1], tr[ALB_N + 1], lost[ALB_N + 1]; } albedo_tables;

/* Weights of g cos over the glass field for the energy terms. */
static const albedo_tables *tables_of(const ref *x) { return (const albedo_tables *)x->alb; }

static double w_exit_polished(const ref *x, double th)
{
    double c = cos(th);
    if (c <= 1e-300)
        return 0.0;
    double T = 1.0 - sim_fresnel(c, x->n, 1.0);
    return c * T * (x->absorb > 0.0 ? exp(-x->absorb * x->thick / c) : 1.0);
}

static double w_absorbed(const ref *x, double th)
{
    double c = cos(th);
    if (c <= 1e-300 || x->absorb == 0.0)
        return 0.0;
    double a = exp(-x->absorb * x->thick / c);
    return c * (1.0 - a) * (1.0 + sim_fresnel(c, x->n, 1.0) * a);
}

static double w_exit_rough(const ref *x, double th)
{
    double c = cos(th);
    return c * round_trip(x, c) * table_at(tables_of(x)->tr, th);
}

static double w_lost(const ref *x, double th)
{
    double c = cos(th);
    const albedo_tables *t = tables_of(x);
    return c * round_trip(x, c) * table_at(t->lost, th);
}

static int flux(ref *x, double (*wfun)(const ref *, double), double *v)
{
    double tb[5], ex = upright(x, x->wib);
    int nb = polar_breaks(x, &ex, x->front, tb);
    icx c = make_icx(x, I_FLUX, x->sc);
    c.wfun = wfun;
    center cen = {x->sc, x->sw};
    kink ks = kink_seed(x);
    int rc = cubature_run(x, cell_integrand, &c, tb, nb, 0.0, M_PI, 4, &cen, 1, &ks, x->front ? 0 : 1, 1e-12, v);
    *v *= 2.0;
    return rc;
}

static int energy_terms(ref *x, ref_energy *e)
{
    albedo_tables *t = x->alb;
    for (int i = 0; i <= ALB_N; i++) {
        double th = fmin(HALF_PI * i / ALB_N, HALF_PI - 1e-9);
        int rc = albedo(x, glass_dir(th, 0.0), &t->rho[i], &t->tr[i], &t->lost[i]);
        if (rc)
            return rc;
    }
    double rho, tr, ls, T0 = 1.0 - sim_fresnel(cos(x->ti), 1.0, x->n);
    int rc = albedo(x, x->wib, &rho, &tr, &ls);
    if (rc)
        return rc;
    memset(e, 0, sizeof *e);
    double first_r = 0.0, first_t = 0.0;
    if (x->front) {
        first_r = rho;
        e->lost = ls;
    } else {
        e->delta = 1.0 - T0;
        e->absorbed = T0 - x->seedscale;
        first_t = x->seedscale * tr;
        e->lost = x->seedscale * ls;
    }
    double pol, rough, ab, lost;
    if ((rc = flux(x, w_exit_polished, &pol)) || (rc = flux(x, w_exit_rough, &rough)) ||
        (rc = flux(x, w_absorbed, &ab)) || (rc = flux(x, w_lost, &lost)))
        return rc;
    e->absorbed += ab;
    e->lost += lost;
    e->r = first_r + (x->front ? rough : pol);
    e->t = first_t + (x->front ? pol : rough);
    e->balance = 1.0 - (e->r + e->t + e->delta + e->absorbed + e->lost);
    return 0;
}

/* ---------- the public functions ---------- */

static int check_input(const sim_scene *s, const ref_opts *o, int *level, char *err, size_t errlen)
{
    if (sim_scene_check(s, err, errlen))
        return -1;
    if (!s->shadowing) {
        /* without masking the face's BSDF grows like 1/cos toward grazing,
         * so does the glass field, and no grid holds it */
        snprintf(err, errlen, "the reference needs shadowing on (without masking the glass radiance diverges at grazing)");
        return -1;
    }
    if (s->detector != 0.0 || s->divergence != 0.0) {
        snprintf(err, errlen, "the reference models a point detector and a collimated beam (detector and divergence 0)");
        return -1;
    }
    *level = o && o->level ? o->level : 2;
    if (*level < 1 || *level > REF_LEVEL_MAX) {
        snprintf(err, errlen, "level %d out of range 1..%d", *level, REF_LEVEL_MAX);
        return -1;
    }
    return 0;
}

static void fill_stats(const ref *x, const ref_opts *o)
{
    if (!o || !o->stats)
        return;
    ref_stats *st = o->stats;
    st->n_theta = x->nt;
    st->n_modes = x->M;
    st->unknowns = (size_t)x->nt * (x->M + 1);
    st->evals = x->evals;
    st->evals_rows = x->evals_rows;
    st->evals_source = x->evals_source;
    st->integrals = x->integrals;
    st->capped = x->capped;
}

int ref_plate_run(const sim_scene *s, const sim_point *pts, size_t n, const ref_opts *o, double *bsdf, char *err,
                  size_t errlen)
{
    int level;
    if (check_input(s, o, &level, err, errlen))
        return -1;
    for (size_t i = 0; i < n; i++) {
        const sim_point *p = &pts[i];
        if (!(p->theta_i >= 0.0 && p->theta_i < HALF_PI) || !(fabs(p->theta_s) < HALF_PI) || !isfinite(p->phi) ||
            (p->side != SIM_SIDE_T && p->side != SIM_SIDE_R)) {
            snprintf(err, errlen, "point %zu: incidence in [0, 90), scattering angle in (-90, 90) deg, side T or R",
                     i + 1);
            return -1;
        }
    }
    ref x;
    if (setup(&x, s, level, o, err, errlen)) {
        free_ref(&x);
        return -1;
    }
    char *done = calloc(n ? n : 1, 1);
    size_t *idx = malloc(sizeof(size_t) * (n ? n : 1));
    if (!done || !idx) {
        free(done);
        free(idx);
        free_ref(&x);
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    int rc = 0;
    for (size_t i = 0; i < n && !rc; i++) {
        if (done[i])
            continue;
        size_t m = 0;
        for (size_t j = i; j < n; j++)
            if (!done[j] && pts[j].theta_i == pts[i].theta_i) {
                idx[m++] = j;
                done[j] = 1;
            }
        rc = set_incidence(&x, pts[i].theta_i, err, errlen);
        if (!rc)
            rc = incidence_points(&x, pts, idx, m, bsdf, err, errlen);
    }
    if (!rc)
        fill_stats(&x, o);
    free(done);
    free(idx);
    free_ref(&x);
    return rc ? -1 : 0;
}

int ref_plate_energy(const sim_scene *s, double theta_i, const ref_opts *o, ref_energy *e, char *err, size_t errlen)
{
    int level;
    if (check_input(s, o, &level, err, errlen))
        return -1;
    if (!(theta_i >= 0.0 && theta_i < HALF_PI)) {
        snprintf(err, errlen, "incidence %g deg out of range [0, 90)", theta_i * 180.0 / M_PI);
        return -1;
    }
    ref x;
    int rc = setup(&x, s, level, o, err, errlen);
    if (!rc)
        rc = set_incidence(&x, theta_i, err, errlen);
    if (!rc) {
        x.alb = malloc(sizeof(albedo_tables));
        int r2 = x.alb ? energy_terms(&x, e) : -1;
        if (r2) {
            snprintf(err, errlen, r2 == -2 ? "energy integral needs more cells than the pool holds" : "out of memory");
            rc = -1;
        }
    }
    if (!rc)
        fill_stats(&x, o);
    free_ref(&x);
    return rc ? -1 : 0;
}
