/* plan.c - building a plan (see sim_plan.h): grids, kernel and exit rows in
 * facet space, the points in incidence order. Nothing here depends on
 * the density's values, only on the tilt range the plan's density needs. */
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "family.h"
#include "fresnel.h"
#include "sim_plan.h"

#define FNODES_MAX 400000

/* How narrow the glass field is, as a tilt: the lobe's (plan_lobe_scale),
 * resolving how fast D changes (measured on the fitted 8-node table of a
 * gauss 10 with a near-specular bump: 1.2 deg by the node spacing, 3.8 by
 * the slope; 0.042 and 0.038 % of peak against x3, 124 and 44 ms per
 * evaluation). */
static double field_scale(const sim_scene *s)
{
    return plan_lobe_scale(s) * sim_ndf_slope_scale(&s->ndf) / sim_ndf_tilt_scale(&s->ndf);
}

sim_fast_opts sim_fast_defaults(const sim_scene *s)
{
    if (plan_needs_v1(s))
        return sim_fast_defaults_v1(s);
    sim_fast_opts o;
    memset(&o, 0, sizeof o);
    double w = field_scale(s), wd = w * 180.0 / M_PI;
    /* glass directions: 24; a rough back's narrower lobe gets its nodes
     * where its field needs them, in a band at the critical angle
     * (glass_grid); a rough front's more everywhere (below) */
    o.n_mu = w >= PLAN_BAND_FROM || s->rough == SIM_ROUGH_BACK ? 24 : (int)ceil(24.0 * pow(3.0 / wd, 0.63));
    /* azimuthal modes: a narrow lobe needs more (measured: 24 for a 5.7 deg
     * tilt scale, 12 to 16 from 10 deg on, for 0.3 % of peak) */
    o.n_phi = (int)ceil(140.0 / wd);
    if (s->rough == SIM_ROUGH_FRONT) {
        /* measured on alpha 0.3 against the reference solver: the field is
         * narrow in the polar angle (near the critical angle above all)
         * but half the modes do (24: 0.13 % of peak, 51: the same) */
        o.n_mu = (int)ceil(1.4 * o.n_mu);
        o.n_phi = (int)ceil(70.0 / wd);
    }
    if (o.n_phi < 12)
        o.n_phi = 12;
    if (o.n_phi > 128) /* gauss sigma 1 (140): 64 left 0.42 % of peak, 96 0.32 %, 128 0.13 % */
        o.n_phi = 128;
    /* the light a rough front sends back out through itself is as narrow
     * as its transmission lobe (alpha 0.2: 0.59 % of peak at 46, 0.10 % at 92) */
    o.n_out = s->rough == SIM_ROUGH_FRONT ? 92 : 46;
    o.n_tilt = 10; /* 8 leaves 0.35 % of peak on GGX alpha 0.3 (odd-even ringing up to 8) */
    o.n_psi = 48;  /* costs only the plan: 24 left 0.5 % on alpha 0.3 */
    if (s->rough == SIM_ROUGH_BACK && w < PLAN_BAND_FROM && s->ndf.n_nodes == 0) {
        /* a narrow family lobe on a rough back: its rings lie close, and
         * the light it sends out through itself has scattered more than
         * once, broadly. Measured against x3 on gauss 1, 1.5, 2 and cauchy
         * 1.77, 2.5 deg: 8 rings a panel and 30 air directions at most
         * 0.03 % of peak more than 10 and 46 (gauss 1 deg 0.096 -> 0.103 %),
         * the evaluation 21.3 -> 18.4 ms */
        o.n_tilt = 8;
        o.n_out = 30;
    }
    plate_cap_rules(s, sim_ndf_tilt_scale(&s->ndf), &o.det_rule, &o.beam_rule);
    o.tol = 1e-6;
    o.splat = SIM_SPLAT_OFF;
    return o;
}

static int grow(void **buf, size_t *cap, size_t need, size_t size)
{
    if (need <= *cap)
        return 0;
    size_t c = *cap ? *cap : 1024;
    while (c < need)
        c *= 2;
    void *q = realloc(*buf, c * size);
    if (!q)
        return -1;
    *buf = q;
    *cap = c;
    return 0;
}

void sim_plan_free(sim_plan *p)
{
    if (!p)
        return;
    free(p->pts);
    free(p->order);
    free(p->seed_at);
    free(p->seed);
    free(p->seed_c1);
    free(p->pt);
    free(p->term);
    if (p->base) { /* the rest is its base's */
        free(p);
        return;
    }
    if (p->rows)
        for (int i = 0; i < p->g.n + p->a.n; i++)
            free(p->rows[i].b);
    free(p->rows);
    for (int t = 0; t < PLAN_THREADS; t++)
        free(p->store[t]);
    free(p->Ad);
    free(p->Td);
    free(p->G2);
    free(p->gl);
    sim_ndf_free(&p->shape);
    free(p);
}

struct key {
    double ti;
    size_t i;
};

static int by_incidence(const void *a, const void *b)
{
    const struct key *x = a, *y = b;
    if (x->ti != y->ti)
        return x->ti < y->ti ? -1 : 1;
    return (x->i > y->i) - (x->i < y->i);
}

/* The points in plan order (by incidence, stable) and the incidences. 0,
 * or -1 with the message: out of memory, more than 64 incidences. */
static int sort_points(sim_plan *p, const sim_point *pts, size_t n, char *err, size_t errlen)
{
    struct key *k = malloc(sizeof *k * (n ? n : 1));
    p->pts = malloc(sizeof(sim_point) * (n ? n : 1));
    p->order = malloc(sizeof(size_t) * (n ? n : 1));
    if (!k || !p->pts || !p->order) {
        free(k);
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    for (size_t i = 0; i < n; i++)
        k[i] = (struct key){pts[i].theta_i, i};
    qsort(k, n, sizeof *k, by_incidence);
    p->n_inc = 0;
    for (size_t i = 0; i < n; i++) {
        p->order[i] = k[i].i;
        p->pts[i] = pts[k[i].i];
        if (i == 0 || p->pts[i].theta_i != p->pts[i - 1].theta_i) {
            if (p->n_inc == 64) {
                free(k);
                snprintf(err, errlen, "at most 64 incidences in one evaluation");
                return -1;
            }
            p->inc[p->n_inc++] = (plan_inc){p->pts[i].theta_i, 0, sim_v(0, 0, 1), 0.0, 0};
        }
        p->inc[p->n_inc - 1].n_pts++;
    }
    p->n_pts = n;
    free(k);
    return 0;
}

/* Does a rough front's seed end in a jump? Light refracted into the glass
 * by facets of tilt up to 90 deg reaches exactly mu >= cos(theta_i) / n
 * (the half-vector of the steeper directions points down), so where D is
 * not zero at 90 deg (GGX, Cauchy, a wide gauss) the seed drops to zero
 * there: 3 % of its peak for GGX alpha 0.3 at 45 deg. */
static int seed_jumps(const sim_scene *s)
{
    if (s->rough != SIM_ROUGH_FRONT)
        return 0;
    const sim_family *f = sim_family_of(s->ndf.family);
    return f && (!f->support || f->support(s->ndf.width, s->ndf.theta0) >= 0.5 * M_PI);
}

/* The glass grid: panels split at the critical angle and, for a rough
 * back, at each incidence's seed total reflection (the first scattering's
 * facets turn totally reflecting at theta = 2 theta_c - theta_0); for a
 * rough front whose seed jumps, at each incidence's jump (measured on GGX
 * alpha 0.3: 0.48 % of peak without, swinging from -0.8 to +0.6 % as n_mu
 * moved a node across the jump; 0.075 % with, converging; a kink's
 * clustering there instead cost the critical angle's nodes: 0.65 %).
 * A rough back's lobe under PLAN_BAND_FROM gets a band of 3 nodes per
 * field scale w (times n_mu / 24) from theta_c - 6 w to theta_c + 3 w,
 * where R near grazing reads light the polished face's critical angle has
 * shaped at every bounce: gauss 1 deg 0.27 % of peak at 103 nodes (n_mu
 * 48; the same anywhere from 24 to 48, 0.50 % at 28: luck, not
 * convergence), 0.10 % at 78 nodes with the band; 6 w and 3 w, not 5 and
 * 2: 0.31 %. From 3 deg on the plain grid does (gauss 3 deg 0.135 %,
 * 0.102 % with a band at 35 % more time). */
static int glass_grid(sim_plan *p)
{
    plan_break br[72];
    int nb = 0;
    double thc = acos(p->muc);
    br[nb++] = (plan_break){thc, PLAN_BREAK_KINK};
    int jumps = seed_jumps(&p->scene);
    for (int k = 0; k < p->n_inc; k++) {
        if (p->scene.rough == SIM_ROUGH_BACK)
            br[nb++] = (plan_break){2.0 * thc - asin(sin(p->inc[k].ti) / p->n), PLAN_BREAK_KINK};
        else if (jumps)
            br[nb++] = (plan_break){acos(cos(p->inc[k].ti) / p->n), PLAN_BREAK_JUMP};
    }
    int total = 2 * p->res.n_mu;
    double w = field_scale(&p->scene);
    plan_band band = {thc - 6.0 * w, thc + 3.0 * w, 0.5 * M_PI * 3.0 / w * p->res.n_mu / 24.0};
    int banded = p->scene.rough == SIM_ROUGH_BACK && w < PLAN_BAND_FROM && band.total > total;
    if (plan_grid_build(&p->g, 0.0, 0.5 * M_PI, br, nb, total, banded ? &band : NULL))
        return -1;
    p->nkmu = 0;
    for (int k = 1; k < p->g.np; k++)
        if (!p->g.joined[k - 1])
            p->kmu[p->nkmu++] = cos(p->g.pa[k]);
    return 0;
}

/* How far the air grid must reach for point q: its exit angle and the
 * detector's radius when it leaves through the rough face, else 0. */
static double air_reach(const sim_scene *s, const sim_point *q)
{
    if (plate_side_of(s, q->side) != PLATE_SIDE_A)
        return 0.0;
    return fmin(0.5 * M_PI - 1e-6, fabs(q->theta_s) + s->detector + 1e-3);
}

/* The air grid for light leaving through the rough face, up to the
 * largest exit angle a point needs there. */
static int air_grid(sim_plan *p)
{
    double top = 10.0 * M_PI / 180.0;
    for (size_t i = 0; i < p->n_pts; i++)
        top = fmax(top, air_reach(&p->scene, &p->pts[i]));
    return plan_grid_build(&p->a, 0.0, top, NULL, 0, p->res.n_out, NULL);
}

/* One facet node's contribution to a row, worked out once. */
typedef struct {
    double coef, c1, pole, lw[4];
    int j0, ring;
} row_node;

/* One thread's rows while they are built: their blocks' values (each
 * block's modes together until sink_modes turns them mode after mode)
 * and the work space. */
typedef struct {
    float *store;
    size_t len, cap, stride;
    double *scratch;
    size_t scratch_cap;
    plan_fnode *fn;
    row_node *rn;
    int *jlo;
} row_sink;

/* cos(m phi) of nq facet nodes, m < M1, by the Chebyshev recurrence: the
 * nodes side by side, since each node's recurrence is a chain of
 * dependent multiplies (one node at a time it was a third of building a
 * plan). */
enum { NODE_BATCH = 4 };
static void mode_cosines(const row_node *x, int nq, int M1, double cs[][PLAN_MODES])
{
    for (int u = 0; u < nq; u++) {
        cs[u][0] = 1.0;
        if (M1 > 1)
            cs[u][1] = x[u].c1;
    }
    for (int m = 2; m < M1; m++)
        for (int u = 0; u < nq; u++)
            cs[u][m] = 2.0 * x[u].c1 * cs[u][m - 1] - cs[u][m - 2];
}

/* One row: the light leaving along wo (a glass node going down, or an air
 * node going up) per unit field, as blocks per ring of
 * coef(ring, m, j) = sum over the ring's facets of weight * geometry *
 * mu' * jacobian * polished round trip(mu') * cos(m phi') * L_j(theta'),
 * so that the row is sum_r D(t_r) G1(wo) sum_j coef G1(mu_j) d_m,j.
 * Inside the first glass node modes m > 0 go like sin^m theta (the field
 * is regular at the pole): no extrapolation there. */
static int build_row(const sim_plan *p, row_sink *k, int row_index, sim_vec wo, plan_row *row, const double *tilt,
                     const double *tw, int rings)
{
    plan_fnode *fn = k->fn;
    row_node *rn = k->rn;
    int *jlo = k->jlo, *jhi = k->jlo + rings;
    int N = p->g.n, M1 = p->M + 1;
    int nf = plan_facet_nodes(p, wo, tilt, tw, rings, p->res.n_psi, fn, FNODES_MAX), nn = 0;
    for (int r = 0; r < rings; r++)
        jlo[r] = N, jhi[r] = -1;
    for (int q = 0; q < nf; q++) {
        sim_vec gen;
        double jac;
        if (!plate_facet_map(p->n, wo, fn[q].h, &gen, &jac))
            continue;
        double geo = plan_geo_factor(p->n, gen, wo, fn[q].h);
        if (geo <= 0.0)
            continue;
        row_node *x = &rn[nn++];
        double mu = -gen.z, th = acos(fmin(1.0, mu)), rho = hypot(gen.x, gen.y);
        x->coef = fn[q].w * geo * mu * jac * plate_round_trip(&p->scene, mu);
        x->c1 = rho > 0.0 ? -gen.x / rho : 1.0; /* cos of the azimuth of -gen */
        x->j0 = plan_grid_weights(&p->g, th, x->lw);
        x->pole = th < p->g.th[0] ? sin(th) / sin(p->g.th[0]) : -1.0;
        x->ring = fn[q].ring;
        int r = x->ring, lo = x->pole >= 0.0 ? 0 : x->j0;
        if (lo < jlo[r])
            jlo[r] = lo;
        if (x->j0 + 3 > jhi[r])
            jhi[r] = x->j0 + 3;
    }
    /* a block per ring that touches anything, zeroed, then the deposits
     * (summed in double in the scratch, kept as float: the evaluation
     * reads the store once per call and is bound by its size) */
    row->b = malloc(sizeof(plan_block) * (size_t)(rings ? rings : 1));
    int *blk = malloc(sizeof(int) * (size_t)(rings ? rings : 1));
    if (!row->b || !blk) {
        free(blk);
        return -1;
    }
    row->nb = 0;
    size_t row_len = 0;
    for (int r = 0; r < rings; r++) {
        blk[r] = -1;
        if (jhi[r] < jlo[r])
            continue;
        int len = jhi[r] - jlo[r] + 1;
        blk[r] = row->nb;
        row->b[row->nb++] = (plan_block){tilt[r], cos(tilt[r]), jlo[r], len, k->len + row_len};
        row_len += (size_t)M1 * len;
    }
    if (grow((void **)&k->scratch, &k->scratch_cap, row_len, sizeof(double))) {
        free(blk);
        return -1;
    }
    memset(k->scratch, 0, sizeof(double) * row_len);
    size_t base = k->len;
    double cs[NODE_BATCH][PLAN_MODES];
    for (int q0 = 0; q0 < nn; q0 += NODE_BATCH) {
        int nq = nn - q0 < NODE_BATCH ? nn - q0 : NODE_BATCH;
        mode_cosines(rn + q0, nq, M1, cs);
        for (int u = 0; u < nq; u++) {
            const row_node *x = &rn[q0 + u];
            const plan_block *b = &row->b[blk[x->ring]];
            /* d[m * len + j - j0]: a block is a run of columns of each mode's matrix */
            double *d = k->scratch + (b->off - base), pm = 1.0;
            size_t len = (size_t)b->len, at = (size_t)(x->j0 - b->j0);
            for (int m = 0; m < M1; m++) {
                double c = x->coef * cs[u][m], *dm = d + (size_t)m * len;
                if (m > 0 && x->pole >= 0.0) {
                    pm *= x->pole;
                    dm[0] += c * pm; /* the block of a ring that reaches the pole starts at node 0 */
                } else
                    for (int a = 0; a < 4; a++)
                        dm[at + a] += c * x->lw[a];
            }
        }
    }
    free(blk);
    if (p->direct) { /* the scene's density now: straight into the kernel or exit rows */
        int Na = p->a.n;
        double gi = sim_ndf_g1_theta(&p->shape, acos(fmin(1.0, fabs(wo.z))), fabs(wo.z));
        size_t NN = (size_t)N * N, AN = (size_t)Na * N;
        for (int q = 0; q < row->nb; q++) {
            const plan_block *b = &row->b[q];
            double dv = gi == 0.0 ? 0.0 : sim_ndf_D_tilt_cos(&p->shape, b->t, b->ct) * (p->G2 ? 1.0 : gi);
            const double *g = p->G2 ? p->G2 + (size_t)row_index * N : p->G;
            for (int m = 0; m < M1 && dv != 0.0; m++) {
                double *dst = row_index < N ? p->Ad + m * NN + (size_t)row_index * N
                                            : p->Td + m * AN + (size_t)(row_index - N) * N;
                const double *src = k->scratch + (b->off - base) + (size_t)m * b->len;
                for (int j = 0; j < b->len; j++)
                    dst[b->j0 + j] += dv * src[j] * g[b->j0 + j];
            }
        }
        free(row->b);
        row->b = NULL;
        row->nb = 0;
        return 0;
    }
    if (grow((void **)&k->store, &k->cap, base + row_len, sizeof(float)))
        return -1;
    for (size_t x = 0; x < row_len; x++)
        k->store[base + x] = (float)k->scratch[x];
    k->len = base + row_len;
    return 0;
}

/* Tilts where a kink curve of the row toward wo (in the xz plane) touches
 * a ring: there the ring's integral has a square-root kink in the tilt.
 * Glass rows in closed form (h.wo = K, K constant or K = c0 / (2 cos t));
 * air rows by scanning the refraction's crossing counts. */
static int tangencies(const sim_plan *p, sim_vec wo, double tmax, double *br, int nb, int cap)
{
    double al = atan2(wo.x, wo.z);
    if (wo.z < 0.0) {
        const double K[3] = {-p->muc, 0.0, 2.0}; /* facet critical angle, facing; 2: marker */
        for (int k = 0; k < 2; k++)
            for (int sgn = -1; sgn <= 1; sgn += 2) {
                double t = sgn * al + acos(K[k]);
                for (int w = -2; w <= 2; w++) {
                    double tt = t + 2.0 * M_PI * w;
                    if (tt > 0.0 && tt < tmax && nb < cap)
                        br[nb++] = tt;
                    tt = -t + 2.0 * M_PI * w;
                    if (tt > 0.0 && tt < tmax && nb < cap)
                        br[nb++] = tt;
                }
            }
        const double C[2] = {-p->muc, 0.0}; /* generated at -muc and at the horizon: cos(2t -+ al) = C */
        for (int k = 0; k < 2; k++) {
            double a = acos(C[k]);
            for (int sgn = -1; sgn <= 1; sgn += 2)
                for (int w = -2; w <= 2; w++) {
                    double tt = 0.5 * (sgn * al + a + 2.0 * M_PI * w);
                    if (tt > 0.0 && tt < tmax && nb < cap)
                        br[nb++] = tt;
                    tt = 0.5 * (sgn * al - a + 2.0 * M_PI * w);
                    if (tt > 0.0 && tt < tmax && nb < cap)
                        br[nb++] = tt;
                }
        }
        return nb;
    }
    /* air: where the number of azimuth breaks on a ring changes */
    enum { TS = 90 };
    plan_fnode tmp[3 * (PLAN_PANELS + 8)];
    double t1[1], w1[1] = {1.0};
    int prev = -1;
    for (int q = 0; q <= TS && nb < cap; q++) {
        t1[0] = tmax * (q + 0.5) / (TS + 1);
        int cnt = plan_facet_nodes(p, wo, t1, w1, 1, 1, tmp, 3 * (PLAN_PANELS + 8));
        if (prev >= 0 && cnt != prev)
            br[nb++] = tmax * q / (TS + 1);
        prev = cnt;
    }
    return nb;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* The ring tilts of one row: the density's panels, split at the row's
 * tangencies, Gauss-Legendre in each; 2 rings where D stays under
 * PLAN_TAIL of its peak (gauss 1 deg: a fifth of the store, no change in
 * the values to 0.001 % of peak, 7 % of an evaluation). */
static int row_rings(const sim_plan *p, sim_vec wo, double *tilt, double *tw)
{
    double br[PLAN_RINGS];
    int nb = 0;
    for (int k = 0; k < p->nbt && nb < 120; k++)
        br[nb++] = p->bt[k];
    double tmax = p->bt[p->nbt - 1];
    if (p->res.n_tilt > 0)
        nb = tangencies(p, wo, tmax, br, nb, 200);
    qsort(br, (size_t)nb, sizeof br[0], cmp_double);
    int per = p->res.n_tilt > SIM_GL_MAX ? SIM_GL_MAX : p->res.n_tilt, k = 0;
    const double *x = p->gl->x[per], *w = p->gl->w[per];
    for (int b = 0; b + 1 < nb; b++) {
        double lo = br[b], hi = br[b + 1];
        if (hi - lo < 1e-9)
            continue;
        int m = per;
        if (hi - lo < 0.25 * (tmax / p->nbt))
            m = per / 2 > 2 ? per / 2 : 2; /* a sliver between close breaks */
        if (fmax(sim_ndf_D_tilt(&p->shape, lo), fmax(sim_ndf_D_tilt(&p->shape, 0.5 * (lo + hi)),
                                                      sim_ndf_D_tilt(&p->shape, hi))) < PLAN_TAIL * p->dpeak)
            m = 2; /* the support's last stretch, D 1e-14 of its peak for a gauss: no light to resolve */
        const double *xx = p->gl->x[m], *ww = p->gl->w[m];
        for (int q = 0; q < m && k < PLAN_RINGS; q++) {
            double u = m == per ? x[q] : xx[q], wq = m == per ? w[q] : ww[q];
            tilt[k] = lo + (hi - lo) * u;
            tw[k++] = (hi - lo) * wq;
        }
    }
    return k;
}

/* The rows t, t + step, ... into one sink (a thread of build_rows). */
typedef struct {
    sim_plan *p;
    int t, step, rc;
    row_sink sink;
} row_job;

/* A sink's blocks mode after mode (in each mode its rows in order), by
 * the thread that built them: gathering every sink into one store
 * afterwards, on one thread, was a fifth of building a plan. */
static int sink_modes(sim_plan *p, row_job *j)
{
    row_sink *k = &j->sink;
    int rows = p->g.n + p->a.n, M1 = p->M + 1;
    float *out = malloc(sizeof(float) * (k->len ? k->len : 1));
    if (!out)
        return -1;
    size_t S = k->len / (size_t)M1, at = 0;
    for (int i = j->t; i < rows; i += j->step) {
        plan_row *row = &p->rows[i];
        for (int b = 0; b < row->nb; b++) {
            plan_block *bl = &row->b[b];
            size_t len = (size_t)bl->len;
            const float *src = k->store + bl->off; /* the block: [m][len] */
            for (int m = 0; m < M1; m++)
                memcpy(out + (size_t)m * S + at, src + (size_t)m * len, sizeof(float) * len);
            bl->off = at;
            at += len;
        }
    }
    free(k->store);
    k->store = out;
    k->stride = S;
    return 0;
}

static void *rows_worker(void *vp)
{
    row_job *j = vp;
    sim_plan *p = j->p;
    int N = p->g.n, rows = N + p->a.n;
    double tilt[PLAN_RINGS], tw[PLAN_RINGS];
    for (int i = j->t; i < rows && j->rc == 0; i += j->step) {
        sim_vec wo = i < N ? sim_dir(p->g.mu[i], 0.0, 1) : sim_dir(p->a.mu[i - N], 0.0, 0);
        int rings = row_rings(p, wo, tilt, tw);
        j->rc = build_row(p, &j->sink, i, wo, &p->rows[i], tilt, tw, rings);
    }
    if (j->rc == 0 && !p->direct)
        j->rc = sink_modes(p, j);
    return NULL;
}

/* The sinks' stores become the plan's; each row's first block's place. */
static void adopt_rows(sim_plan *p, row_job *jobs, int nt)
{
    for (int t = 0; t < nt; t++) {
        p->store[t] = jobs[t].sink.store;
        p->store_stride[t] = jobs[t].sink.stride;
        jobs[t].sink.store = NULL;
    }
    p->n_store = nt;
    p->n_blocks = 0;
    for (int i = 0; i < p->g.n + p->a.n; i++) {
        p->rows[i].q0 = p->n_blocks;
        p->n_blocks += (size_t)p->rows[i].nb;
    }
}

static int build_rows(sim_plan *p)
{
    int N = p->g.n, rows = N + p->a.n, M1 = p->M + 1;
    {   /* the density's tilt panels (one node per panel: centre and width) */
        double tt[PLAN_RINGS], ww[PLAN_RINGS];
        int nt = sim_ndf_tilt_nodes(&p->shape, 1, tt, ww, PLAN_RINGS);
        p->nbt = 0;
        p->bt[p->nbt++] = 0.0;
        for (int k = 0; k < nt && p->nbt < 63; k++)
            p->bt[p->nbt++] = tt[k] + 0.5 * ww[k];
        p->dpeak = 0.0;
        for (int k = 0; k < nt; k++) /* each panel's centre and lower end */
            p->dpeak = fmax(p->dpeak, fmax(sim_ndf_D_tilt(&p->shape, tt[k]),
                                           sim_ndf_D_tilt(&p->shape, tt[k] - 0.5 * ww[k])));
    }
    p->rows = calloc((size_t)rows, sizeof(plan_row));
    if (p->direct) {
        p->Ad = calloc((size_t)M1 * N * N, sizeof(double));
        p->Td = calloc((size_t)M1 * p->a.n * N + 1, sizeof(double));
        if (!p->Ad || !p->Td)
            return -1;
        for (int j = 0; j < N; j++)
            p->G[j] = sim_ndf_g1_theta(&p->shape, p->g.th[j], p->g.mu[j]);
        /* correlated shadowing: the rows are summed into the kernel as they are built, with their G2 */
        if (p->scene.shadowing == SIM_SHADOW_CORRELATED && !(p->G2 = plan_g2_new(p, &p->shape, p->G)))
            return -1;
    }
    int nt = p->user.threads > 1 ? p->user.threads : 1, rc = 0;
    if (nt > PLAN_THREADS)
        nt = PLAN_THREADS;
    if (nt > rows)
        nt = rows > 0 ? rows : 1;
    row_job jobs[PLAN_THREADS];
    pthread_t tid[PLAN_THREADS];
    int started[PLAN_THREADS] = {0};
    for (int t = 0; t < nt; t++) {
        jobs[t] = (row_job){p, t, nt, 0, {0}};
        row_sink *k = &jobs[t].sink;
        k->fn = malloc(sizeof(plan_fnode) * FNODES_MAX);
        k->rn = malloc(sizeof(row_node) * FNODES_MAX);
        k->jlo = malloc(sizeof(int) * 2 * (size_t)PLAN_RINGS);
        if (!k->fn || !k->rn || !k->jlo)
            rc = -1;
    }
    if (!p->rows)
        rc = -1;
    for (int t = 1; t < nt && rc == 0; t++)
        started[t] = pthread_create(&tid[t], NULL, rows_worker, &jobs[t]) == 0;
    if (rc == 0)
        rows_worker(&jobs[0]);
    for (int t = 1; t < nt; t++)
        if (started[t])
            pthread_join(tid[t], NULL);
        else if (rc == 0)
            rows_worker(&jobs[t]); /* no thread: its rows here */
    for (int t = 0; t < nt; t++)
        rc = rc || jobs[t].rc;
    if (rc == 0 && !p->direct)
        adopt_rows(p, jobs, nt);
    for (int t = 0; t < nt; t++) {
        row_sink *k = &jobs[t].sink;
        free(k->store);
        free(k->scratch);
        free(k->fn);
        free(k->rn);
        free(k->jlo);
    }
    return rc;
}

/* The closed form c D G2 of Walter's BSDF from wi to wo times scale
 * (0: nothing there). */
static int bsdf_term(double n, sim_vec wi, sim_vec wo, double scale, plan_term *t)
{
    sim_vec h;
    if (wi.z * wo.z > 0.0) {
        h = sim_unit(sim_add(wi, wo));
        if (h.z < 0)
            h = sim_neg(h);
    } else if (!sim_refraction_half(wi, wi.z > 0 ? 1.0 : n, wo, wo.z > 0 ? 1.0 : n, &h))
        return 0;
    double g = plan_geo_factor(n, wi, wo, h) * scale;
    if (!(g > 0.0))
        return 0;
    *t = (plan_term){acos(fmin(1.0, h.z)), acos(fmin(1.0, fabs(wi.z))), acos(fmin(1.0, fabs(wo.z))), g,
                     fmin(1.0, fabs(wi.z)), fmin(1.0, fabs(wo.z)), fmin(1.0, h.z), wi.z * wo.z > 0.0};
    return 1;
}

/* The seed: the first scattering into the glass at every glass node, on
 * azimuth nodes split where a rough back's facets turn totally reflecting
 * (wi.wo = 2 muc^2 - 1), through a smoothstep map, with the weights of the
 * cosine analysis (1/pi for mode 0, 2/pi above, the caller's). */
static int build_seeds(sim_plan *p)
{
    int N = p->g.n;
    size_t cap = 0, capp = 0;
    p->seed_at = malloc(sizeof(size_t) * ((size_t)p->n_inc * N + 1));
    if (!p->seed_at)
        return -1;
    for (int k = 0; k < p->n_inc; k++) {
        plan_inc *in = &p->inc[k];
        plate_first_arrival(&p->scene, sim_neg(sim_incident_dir(in->ti)), &in->wi, &in->e0);
        in->seed0 = (size_t)k * N;
        for (int j = 0; j < N; j++) {
            p->seed_at[(size_t)k * N + j] = p->n_seed;
            double br[4], sj = sin(p->g.th[j]), mj = p->g.mu[j];
            int nb = 0;
            br[nb++] = 0.0;
            br[nb++] = M_PI;
            if (in->wi.z < 0.0 && fabs(in->wi.x * sj) > 1e-14) {
                double c = (2.0 * p->muc * p->muc - 1.0 + in->wi.z * mj) / (in->wi.x * sj);
                if (c > -1.0 && c < 1.0)
                    br[nb++] = acos(c);
            }
            qsort(br, (size_t)nb, sizeof br[0], cmp_double);
            for (int s = 0; s + 1 < nb; s++) {
                double lo = br[s], hi = br[s + 1];
                if (hi - lo < 1e-13)
                    continue;
                int m = (int)ceil(p->nseed * (hi - lo) / M_PI);
                if (m < 4)
                    m = 4;
                if (m > SIM_GL_MAX)
                    m = SIM_GL_MAX;
                const double *gx = p->gl->x[m], *gw = p->gl->w[m];
                int smooth = nb == 2; /* no kink: the midpoint rule is spectral for an even periodic integrand */
                for (int q = 0; q < m; q++) {
                    double u = gx[q], phi = lo + (hi - lo) * u * u * (3.0 - 2.0 * u);
                    double wq = gw[q] * (hi - lo) * 6.0 * u * (1.0 - u) / M_PI;
                    if (smooth) {
                        phi = M_PI * (q + 0.5) / m;
                        wq = 1.0 / m;
                    }
                    plan_term t;
                    if (!bsdf_term(p->n, in->wi, sim_dir(mj, phi, 1), in->e0 * wq, &t))
                        continue;
                    if (grow((void **)&p->seed, &cap, p->n_seed + 1, sizeof *p->seed) ||
                        grow((void **)&p->seed_c1, &capp, p->n_seed + 1, sizeof *p->seed_c1))
                        return -1;
                    p->seed_c1[p->n_seed] = cos(phi);
                    p->seed[p->n_seed++] = t;
                }
            }
        }
    }
    p->seed_at[(size_t)p->n_inc * N] = p->n_seed;
    return 0;
}

/* The detector and beam rules. A hybrid table's kinks (its cone at tilt
 * 0, where its one-sided slope makes one, or its first node's kink, and
 * its last node's) need rules as fine as its node spacing
 * (sim_ndf_tilt_scale: the resolution's rules), but only where the
 * detector sees facets near them: a point whose facets all tilt between
 * the table's second and last node sees it smooth on its slope scale
 * (sim_ndf_slope_scale), and one whose facets all tilt beyond the last
 * node sees the base density alone, with the base's rules
 * (sim_fast_defaults's, for each scale). Measured on the fitted 8-node
 * table of a gauss 10 with a near-specular bump: 258 terms a point, 55 %
 * of an evaluation; with these rules 32 and 45 -> 20 ms, the values
 * within 0.03 % of peak of the fine rules everywhere. A rule the caller
 * set holds everywhere. */
static int min_rule(int a, int b)
{
    return a < b ? a : b; /* a rule code grows with its nodes */
}

/* The codes of the slope's and the base's rules (detector, beam, then
 * detector, beam) for scene s's table, never finer than res's; 0 when the
 * scene has no table or the caller set a rule. */
static int zone_rules(const sim_scene *s, const sim_fast_opts *res, const sim_fast_opts *user, int *rule)
{
    const sim_ndf_spec *spec = &s->ndf;
    const sim_family *f = sim_family_of(spec->family);
    if (spec->n_nodes < 2 || !f || user->det_rule || user->beam_rule)
        return 0;
    plate_cap_rules(s, sim_ndf_slope_scale(spec), &rule[0], &rule[1]);
    plate_cap_rules(s, f->tilt_scale(spec->width), &rule[2], &rule[3]);
    for (int k = 0; k < 4; k++) /* never finer than the resolution's */
        rule[k] = min_rule(rule[k], k % 2 ? res->beam_rule : res->det_rule);
    return 1;
}

static void build_caps(sim_plan *p)
{
    const sim_scene *s = &p->scene;
    sim_cap_build(&p->det, p->res.det_rule, s->detector);
    sim_cap_build(&p->beam, p->res.beam_rule, s->divergence);
    if (!zone_rules(s, &p->res, &p->user, p->zone_rule))
        return; /* mid_from and far_from stay INFINITY (plan_make) */
    sim_cap_build(&p->det_mid, p->zone_rule[0], s->detector);
    sim_cap_build(&p->beam_mid, p->zone_rule[1], s->divergence);
    sim_cap_build(&p->det_far, p->zone_rule[2], s->detector);
    sim_cap_build(&p->beam_far, p->zone_rule[3], s->divergence);
    p->mid_from = s->ndf.node_tilt[1];
    p->far_from = s->ndf.node_tilt[s->ndf.n_nodes - 1];
}

/* Point q's first-order terms over the beam and detector nodes of one
 * pair of rules, appended to p->term (the detector's mean of f |cos| over
 * the centre's |cos|). */
static int point_terms(sim_plan *p, const sim_point *q, const sim_cap *beam, const sim_cap *det, size_t *cap)
{
    const sim_scene *s = &p->scene;
    plate_side side = plate_side_of(s, q->side);
    sim_vec wc = sim_scatter_dir(q->theta_s, q->phi, q->side == SIM_SIDE_T);
    sim_vec bd[SIM_CAP_MAX], dd[SIM_CAP_MAX];
    sim_cap_place(beam, sim_neg(sim_incident_dir(q->theta_i)), bd);
    sim_cap_place(det, wc, dd);
    for (int b = 0; b < beam->n; b++) {
        sim_vec wib;
        double e0b;
        plate_first_arrival(s, bd[b], &wib, &e0b);
        for (int kk = 0; kk < det->n; kk++) {
            sim_vec d = plate_to_local(s, dd[kk]);
            double scale = beam->w[b] * det->w[kk] * fabs(dd[kk].z) / fabs(wc.z) * e0b;
            plan_term t;
            int ok;
            if (side == PLATE_SIDE_A)
                ok = d.z > 0 && bsdf_term(p->n, wib, d, scale, &t);
            else {
                sim_vec dg = plate_glass_from_air(d, s->n);
                ok = d.z < 0 && bsdf_term(p->n, wib, dg, scale * plate_polished_out(s, -dg.z), &t);
            }
            if (!ok)
                continue;
            if (grow((void **)&p->term, cap, p->n_term + 1, sizeof *p->term))
                return -1;
            p->term[p->n_term++] = t;
        }
    }
    return 0;
}

/* Which rules the point whose terms start at t0 needs (build_caps): 2 the
 * base's, 1 the slope's, 0 the resolution's. A cap that lost nodes (cut
 * by the horizon) keeps the fine rules: the cut is an edge of its own (a
 * rough front's table, R at 89 deg with a 2 deg detector: 0.5 % of peak
 * by the base's rule, found in review). */
static int point_zone(const sim_plan *p, size_t t0)
{
    if (!isfinite(p->far_from) || p->n_term - t0 != (size_t)p->det.n * (size_t)p->beam.n)
        return 0;
    double lo = INFINITY, hi = -INFINITY;
    for (size_t k = t0; k < p->n_term; k++) {
        lo = fmin(lo, p->term[k].th);
        hi = fmax(hi, p->term[k].th);
    }
    return lo > p->far_from ? 2 : lo > p->mid_from && hi < p->far_from ? 1 : 0;
}

/* Per point: the first order's terms, where it reads the multiply
 * scattered light, and the delta. A point that sees a hybrid table's
 * facets only away from its kinks gets coarser detector and beam rules
 * (build_caps). */
static int build_points(sim_plan *p)
{
    const sim_scene *s = &p->scene;
    size_t cap = 0;
    p->pt = calloc(p->n_pts ? p->n_pts : 1, sizeof *p->pt);
    if (!p->pt)
        return -1;
    for (size_t k = 0; k < p->n_pts; k++) {
        const sim_point *q = &p->pts[k];
        plan_pt *pt = &p->pt[k];
        plate_side side = plate_side_of(s, q->side);
        sim_vec wc = sim_scatter_dir(q->theta_s, q->phi, q->side == SIM_SIDE_T);
        pt->t0 = p->n_term;
        if (point_terms(p, q, &p->beam, &p->det, &cap))
            return -1;
        int zone = point_zone(p, pt->t0);
        if (zone) {
            p->n_term = pt->t0;
            if (point_terms(p, q, zone == 2 ? &p->beam_far : &p->beam_mid, zone == 2 ? &p->det_far : &p->det_mid,
                            &cap))
                return -1;
        }
        pt->nt = p->n_term - pt->t0;
        pt->delta = plate_delta(s, q->theta_i, wc, side);
        if (p->first)
            continue;
        sim_vec d = plate_to_local(s, wc);
        pt->glass = side == PLATE_SIDE_P;
        if (side == PLATE_SIDE_A) {
            pt->exit = d.z > 0 ? 1.0 : 0.0;
            pt->leave = d.z > 0 ? d : sim_v(0.0, 0.0, 0.0);
            pt->phi = atan2(d.y, d.x);
            double th = acos(fmin(1.0, fabs(d.z)));
            pt->j0 = plan_grid_weights(&p->a, th, pt->lw);
            pt->pole = th < p->a.th[0] ? sin(th) / sin(p->a.th[0]) : -1.0;
        } else {
            sim_vec dg = plate_glass_from_air(d, s->n);
            pt->exit = d.z < 0 ? plate_polished_out(s, -dg.z) : 0.0;
            pt->phi = atan2(dg.y, dg.x);
            double th = acos(fmin(1.0, -dg.z));
            pt->j0 = plan_grid_weights(&p->g, th, pt->lw);
            pt->pole = th < p->g.th[0] ? sin(th) / sin(p->g.th[0]) : -1.0;
        }
    }
    return 0;
}

static int plan_make(const sim_scene *s, const sim_point *pts, size_t n, const sim_fast_opts *res, int direct,
                     sim_plan **out, char *err, size_t errlen);

int sim_plan_new(const sim_scene *s, const sim_point *pts, size_t n, const sim_fast_opts *res, sim_plan **out,
                 char *err, size_t errlen)
{
    return plan_make(s, pts, n, res, 0, out, err, errlen);
}

int sim_plan_direct(const sim_scene *s, const sim_point *pts, size_t n, const sim_fast_opts *res, sim_plan **out,
                    char *err, size_t errlen)
{
    return plan_make(s, pts, n, res, 1, out, err, errlen);
}

int sim_plan_points(const sim_plan *base, const sim_point *pts, size_t n, sim_plan **out, char *err, size_t errlen)
{
    if (base->direct || base->base) {
        snprintf(err, errlen, "internal error: new points on a one-evaluation or a borrowed plan");
        return -1;
    }
    if (sim_points_check(pts, n, err, errlen))
        return -1;
    for (size_t i = 0; i < n; i++) {
        int k = 0;
        while (k < base->n_inc && base->inc[k].ti != pts[i].theta_i)
            k++;
        if (k == base->n_inc) {
            snprintf(err, errlen, "point %zu: incidence %.6g deg is not one of the plan's", i + 1,
                     pts[i].theta_i * 180.0 / M_PI);
            return -1;
        }
        /* the air grid reaches as far as base's points needed (air_grid) */
        if (!base->v1 && !base->first && air_reach(&base->scene, &pts[i]) > base->a.pb[base->a.np - 1]) {
            snprintf(err, errlen, "point %zu: exit angle %.6g deg beyond the plan's", i + 1,
                     pts[i].theta_s * 180.0 / M_PI);
            return -1;
        }
    }
    sim_plan *p = malloc(sizeof *p);
    if (!p) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    *p = *base;
    p->base = base;
    p->pts = NULL;
    p->order = NULL;
    p->seed_at = NULL;
    p->seed = NULL;
    p->seed_c1 = NULL;
    p->n_seed = 0;
    p->pt = NULL;
    p->term = NULL;
    p->n_term = 0;
    if (sort_points(p, pts, n, err, errlen)) {
        sim_plan_free(p);
        return -1;
    }
    int rc = 0;
    if (!p->v1 && !p->first)
        rc = build_seeds(p);
    if (rc == 0 && !p->v1)
        rc = build_points(p);
    if (rc) {
        snprintf(err, errlen, "out of memory");
        sim_plan_free(p);
        return -1;
    }
    *out = p;
    return 0;
}

/* Whether plan resolution a is at least as fine as b in every count and
 * rule (the defaults grow finer as a lobe narrows, so a plan built for a
 * narrower start serves a wider result). A rough back's band at the
 * critical angle is not a count: within sim_plan_suits's 25 % of tilt
 * scale it is as near as the rest (measured: a gauss 1 deg plan serving
 * 0.9 deg 0.129 % of peak, 0.9 deg's own 0.130 %; 2.3 serving 2.85 deg
 * 0.071 %). */
static int as_fine(const sim_fast_opts *a, const sim_fast_opts *b)
{
    return a->n_mu >= b->n_mu && a->n_phi >= b->n_phi && a->n_out >= b->n_out && a->n_tilt >= b->n_tilt &&
           a->det_rule >= b->det_rule && a->beam_rule >= b->beam_rule && a->splat == b->splat &&
           a->n_psi >= b->n_psi;
}

int sim_plan_suits(const sim_plan *p, const sim_ndf_spec *spec)
{
    sim_scene s = p->scene;
    s.ndf = *spec;
    if (plan_needs_v1(&s) != p->v1 || seed_jumps(&s) != seed_jumps(&p->scene))
        return 0;
    sim_fast_opts r = sim_fast_resolve(&s, &p->user);
    if (!as_fine(&p->res, &r))
        return 0;
    if (p->v1)
        return 1;
    double w = sim_ndf_tilt_scale(spec), w0 = sim_ndf_tilt_scale(&p->scene.ndf);
    if (!(w <= 1.25 * w0 && w >= 0.8 * w0))
        return 0;
    if (!isfinite(p->far_from))
        return 1;
    /* the coarser rules away from the plan's table (build_caps) hold for
     * a pure base or a table of the same nodes and family whose own rules
     * there would be no finer */
    const sim_ndf_spec *o = &p->scene.ndf;
    if (spec->family != o->family || (spec->n_nodes && spec->n_nodes != o->n_nodes))
        return 0;
    for (int k = 0; k < spec->n_nodes; k++)
        if (spec->node_tilt[k] != o->node_tilt[k])
            return 0;
    int rule[4] = {r.det_rule, r.beam_rule, r.det_rule, r.beam_rule}; /* a pure base: its own rules */
    if (spec->n_nodes)
        zone_rules(&s, &p->res, &p->user, rule);
    for (int k = 0; k < 4; k++)
        if (rule[k] > p->zone_rule[k])
            return 0;
    return 1;
}

/* The glass field's narrowest feature as a tilt scale: a rough back's seed
 * is the reflection lobe (about twice the tilt wide in the glass), a rough
 * front's the transmission lobe, (1 - 1/n) times the tilt: six times
 * narrower at n 1.5, and its grids must be as fine as for such a lobe. */
double plan_lobe_scale(const sim_scene *s)
{
    double w = sim_ndf_tilt_scale(&s->ndf);
    return s->rough == SIM_ROUGH_FRONT ? w * 0.5 * (1.0 - 1.0 / s->n) : w;
}

/* Scenes the facet-space kernel does not do: glass fields narrower than
 * PLAN_NARROWEST's lobe, and a rough front's under PLAN_NARROWEST_FRONT
 * (its light crosses the rough face twice, and the grid would have to
 * resolve the transmission lobe at both crossings). */
int plan_needs_v1(const sim_scene *s)
{
    double w = plan_lobe_scale(s);
    return w < (s->rough == SIM_ROUGH_FRONT ? PLAN_NARROWEST_FRONT : PLAN_NARROWEST);
}

/* The first-order plan: the points' closed forms and deltas. */
static int plan_first(sim_plan *p, const sim_point *pts, size_t n, sim_plan **out, char *err, size_t errlen)
{
    p->first = 1;
    p->res = sim_fast_overlay(sim_fast_defaults(&p->scene), &p->user);
    p->n = p->scene.n;
    p->muc = sqrt(1.0 - 1.0 / (p->n * p->n));
    if (sort_points(p, pts, n, err, errlen)) {
        sim_plan_free(p);
        return -1;
    }
    build_caps(p);
    if (build_points(p)) {
        snprintf(err, errlen, "out of memory");
        sim_plan_free(p);
        return -1;
    }
    *out = p;
    return 0;
}

/* The seeds and the points' terms read none of the rows: on a thread of
 * their own while the rows are built, when the plan has threads (a plan
 * of cauchy 6 deg on two threads: 22 of its 76 ms were these, after the
 * rows). */
typedef struct {
    sim_plan *p;
    int rc;
} side_job;

static void *side_worker(void *vp)
{
    side_job *j = vp;
    j->rc = build_seeds(j->p) || build_points(j->p) ? -1 : 0;
    return NULL;
}

static int build_all(sim_plan *p)
{
    side_job side = {p, 0};
    pthread_t tid;
    int started = p->user.threads > 1 && pthread_create(&tid, NULL, side_worker, &side) == 0;
    int rc = build_rows(p);
    if (started)
        pthread_join(tid, NULL);
    else
        side_worker(&side);
    return rc || side.rc ? -1 : 0;
}

static int plan_make(const sim_scene *s, const sim_point *pts, size_t n, const sim_fast_opts *res, int direct,
                     sim_plan **out, char *err, size_t errlen)
{
    *out = NULL;
    if (sim_scene_check(s, err, errlen) || sim_points_check(pts, n, err, errlen))
        return -1;
    if (s->scattering == SIM_SCATTER_MULTIPLE && plan_needs_v1(s)) { /* what it would silently leave out */
        snprintf(err, errlen, "multiple scattering: a lobe this narrow (under %.1f deg) goes to the path-series "
                              "engine, which models single scattering only (the mc engine has both)",
                 (s->rough == SIM_ROUGH_FRONT ? PLAN_NARROWEST_FRONT : PLAN_NARROWEST) * 180.0 / M_PI);
        return -1;
    }
    sim_plan *p = calloc(1, sizeof *p);
    if (!p) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    p->scene = *s;
    p->direct = direct;
    p->mid_from = p->far_from = INFINITY;
    p->user = *res;
    p->gl = malloc(sizeof *p->gl);
    if (!p->gl) {
        snprintf(err, errlen, "out of memory");
        free(p);
        return -1;
    }
    sim_gl_table_build(p->gl);
    if (res->orders == 1) /* closed forms only: no grids, no kernel, any density */
        return plan_first(p, pts, n, out, err, errlen);
    if (plan_needs_v1(s)) {
        p->v1 = 1;
        p->res = sim_fast_resolve_v1(s, res);
        if (sort_points(p, pts, n, err, errlen)) {
            sim_plan_free(p);
            return -1;
        }
        *out = p;
        return 0;
    }
    p->res = sim_fast_resolve(s, res);
    p->n = s->n;
    p->muc = sqrt(1.0 - 1.0 / (s->n * s->n));
    p->M = p->res.n_phi - 1;
    if (p->M < 0 || p->M > PLAN_MODES - 1)
        p->M = p->M < 0 ? 0 : PLAN_MODES - 1;
    p->nseed = 2 * (p->M + 1) > 32 ? 2 * (p->M + 1) : 32; /* fewer than 2 per mode alias the high modes */
    if (sim_ndf_init(&p->shape, &s->ndf, s->shadowing, err, errlen)) {
        sim_plan_free(p);
        return -1;
    }
    if (sort_points(p, pts, n, err, errlen)) {
        sim_plan_free(p);
        return -1;
    }
    if (glass_grid(p) || air_grid(p)) {
        snprintf(err, errlen, "the engine's grid is too fine (resolution)");
        sim_plan_free(p);
        return -1;
    }
    build_caps(p);
    if (build_all(p)) {
        snprintf(err, errlen, "out of memory building the engine's plan");
        sim_plan_free(p);
        return -1;
    }
    *out = p;
    return 0;
}
