/* plan_eval.c - one density through a plan (see sim_plan.h).
 *
 * D on the rings and G1 on the grids make the kernel A_m (glass to glass,
 * per azimuthal mode) and the exit rows T_m (glass to air through the
 * rough face). Per incidence the first scattering into the glass, d1, is
 * analysed into modes at the glass nodes (its azimuth split where its
 * facets turn totally reflecting), and the field leaving the rough face
 * into the glass, all path orders at once, is d = (I - A)^-1 d1: one LU
 * per mode for every incidence. Points read the first order in closed
 * form over their detector and beam nodes, the multiply scattered light
 * from d (through the polished face) or from T d (through the rough
 * face), and a rough back's delta. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fresnel.h"
#include "jobs.h"
#include "lu.h"
#include "ms.h"
#include "sim_plan.h"

/* ---- pieces ---- */

/* A point's first-order terms: beam nodes outer, detector nodes inner,
 * so consecutive terms share ta, and every beam node sees the same few
 * detector directions tb: their G1 is worked out once per point (G1 was
 * 15 % of an evaluation's time). */
static double terms_value(const sim_ndf *d, const plan_term *t, size_t n)
{
    enum { KEEP = 16 };
    double v = 0.0, ta = -1.0, ga = 0.0, tbk[KEEP], gbk[KEEP];
    int nk = 0;
    for (size_t k = 0; k < n; k++, t++) {
        double D = sim_ndf_D_tilt_cos(d, t->th, t->ct);
        if (D == 0.0)
            continue;
        if (t->ta != ta) {
            ta = t->ta;
            ga = sim_ndf_g1_theta(d, t->ta, t->ca);
        }
        double gb = -1.0;
        for (int q = 0; q < nk; q++)
            if (tbk[q] == t->tb) {
                gb = gbk[q];
                break;
            }
        if (gb < 0.0) {
            gb = sim_ndf_g1_theta(d, t->tb, t->cb);
            if (nk < KEEP) {
                tbk[nk] = t->tb;
                gbk[nk++] = gb;
            }
        }
        v += t->c * D * sim_ndf_g2(d, ga, gb, t->same);
    }
    return v;
}

/* Modes of the first scattering into the glass at every glass node. */
static void seed_modes(const sim_plan *p, const sim_ndf *d, const double *G, int k, double *a)
{
    int N = p->g.n, M1 = p->M + 1;
    memset(a, 0, sizeof(double) * (size_t)M1 * N);
    const plan_term *t0 = p->seed_at[(size_t)k * N] < p->n_seed ? &p->seed[p->seed_at[(size_t)k * N]] : NULL;
    double gwi = t0 ? sim_ndf_g1_theta(d, t0->ta, t0->ca) : 0.0;
    int same = t0 ? t0->same : 1; /* the incidence's wi against every glass node: one side or across */
    for (int j = 0; j < N; j++) {
        size_t q0 = p->seed_at[(size_t)k * N + j], q1 = p->seed_at[(size_t)k * N + j + 1];
        double gj = sim_ndf_g2(d, gwi, G[j], same);
        for (size_t q = q0; q < q1; q++) {
            double D = sim_ndf_D_tilt_cos(d, p->seed[q].th, p->seed[q].ct);
            if (D == 0.0)
                continue;
            double f = p->seed[q].c * D * gj;
            if (f == 0.0)
                continue;
            double c1 = p->seed_c1[q], cm1 = 1.0, cm = 1.0;
            a[j] += f;
            for (int m = 1; m < M1; m++) {
                double next = m == 1 ? c1 : 2.0 * c1 * cm - cm1;
                cm1 = cm;
                cm = next;
                a[(size_t)m * N + j] += 2.0 * f * cm;
            }
        }
    }
}

/* The spectral radius of the energy mode's kernel by power iteration: the
 * series of path orders converges (and the solve is the physical sum)
 * only below 1. */
static double spectral_radius(const double *A0, int N, double *x, double *y)
{
    for (int i = 0; i < N; i++)
        x[i] = 1.0;
    double rho = 0.0;
    for (int it = 0; it < 200; it++) {
        double nx = 0.0, ny = 0.0;
        for (int i = 0; i < N; i++) {
            double s = 0.0;
            for (int j = 0; j < N; j++)
                s += A0[(size_t)i * N + j] * x[j];
            y[i] = s;
            ny += fabs(s);
            nx += fabs(x[i]);
        }
        double r = nx > 0 ? ny / nx : 0.0;
        if (!(ny > 0))
            return 0.0;
        for (int i = 0; i < N; i++)
            x[i] = y[i] / ny;
        if (it > 10 && fabs(r - rho) < 1e-7 * r)
            return r;
        rho = r;
    }
    return rho;
}

/* The energy light going up toward the rough face along p gets back into
 * the glass after one scattering and the polished face's round trip, by
 * facet quadrature: F D G1 G1 |wi.h| / |wi.z| P(mu_out) over facets. With
 * shadowing on it stays below 1; without masking it passes 1 toward
 * grazing, where trapped light then gains at every bounce: the series has
 * no finite sum, whatever a discretised kernel's spectral radius says. */
static double glass_albedo(const sim_plan *p, const sim_ndf *d, sim_vec up)
{
    double th[PLAN_RINGS], tw[PLAN_RINGS], sum = 0.0;
    int nt = sim_ndf_tilt_nodes(d, 8, th, tw, PLAN_RINGS);
    sim_vec wi = sim_neg(up);
    enum { NPSI = 256 };
    for (int r = 0; r < nt; r++)
        for (int q = 0; q < NPSI; q++) {
            double psi = 2.0 * M_PI * (q + 0.5) / NPSI;
            sim_vec h = sim_v(sin(th[r]) * cos(psi), sin(th[r]) * sin(psi), cos(th[r]));
            double ih = sim_dot(wi, h);
            if (ih >= 0.0)
                continue;
            sim_vec wo = sim_add(sim_scale(h, 2.0 * ih), sim_neg(wi));
            if (wo.z >= 0.0)
                continue;
            double f = sim_fresnel(-ih, p->n, 1.0) * sim_ndf_D_tilt(d, th[r]) * sim_ndf_g1(d, -wi.z) *
                       sim_ndf_g1(d, -wo.z) * -ih / -wi.z * plate_round_trip(&p->scene, -wo.z);
            sum += f * tw[r] * sin(th[r]) * 2.0 * M_PI / NPSI;
        }
    return sum;
}

/* The largest of it over the glass directions nearest grazing. */
static double max_albedo(const sim_plan *p, const sim_ndf *d)
{
    double worst = 0.0;
    for (int k = 0; k < 3; k++) {
        double th = 0.5 * M_PI - (k == 0 ? 1e-3 : k == 1 ? 0.01 : 0.05);
        worst = fmax(worst, glass_albedo(p, d, sim_v(sin(th), 0.0, cos(th))));
    }
    return worst;
}

/* ---- the evaluation ---- */

/* The path-series engine on the plan's points (sorted by incidence). */
static int plan_eval_v1(const sim_plan *p, const sim_ndf_spec *spec, double *bsdf, sim_energy *energy, char *err,
                        size_t errlen)
{
    sim_ndf ndf;
    if (sim_ndf_init(&ndf, spec, p->scene.shadowing, err, errlen))
        return -1;
    sim_scene s = p->scene;
    s.ndf = *spec;
    size_t n = p->n_pts ? p->n_pts : 1;
    double *v = malloc(sizeof(double) * n);
    sim_energy *e = calloc(n, sizeof *e);
    int rc = -1;
    if (!v || !e)
        snprintf(err, errlen, "out of memory");
    else {
        sim_result r = {.n = p->n_pts, .bsdf = v, .energy = e};
        rc = sim_fast_run(&s, &p->res, &ndf, p->pts, p->n_pts, &r, err, errlen);
        if (rc == 0) {
            for (size_t k = 0; k < p->n_pts; k++)
                bsdf[p->order[k]] = v[k];
            if (energy)
                memcpy(energy, e, sizeof *e * r.n_energy);
        }
    }
    free(v);
    free(e);
    sim_ndf_free(&ndf);
    return rc;
}

/* One mode's matrices and solve: a thread's own. */
typedef struct {
    double *A, *T, *lu;
    double *B, *TB; /* one mode's field and exit rows, the incidences innermost */
    int *piv;
} mode_ws;

typedef struct {
    sim_ndf ndf;
    double G[PLAN_NMAX]; /* G1 at the glass nodes */
    double *G2;          /* correlated shadowing: plan_g2_new's (dv is then D alone) */
    double *work, *dv;   /* dv: D times the row's G1 per block */
    /* multiple scattering (sim/ms.h): its lobe has modes 0 to SIM_MS_MODES - 1 in azimuth and is smooth,
     * so it adds to the modes the plan has of them (a truncated series, as the plan's own kernel is) on the
     * kernel and the exit rows on the nodes themselves (the column's quadrature weight and the polished face's
     * round trip in it), to the first scattering into the glass its own seed, and to the points leaving
     * through the rough face their direct part (the whole series, nowhere negative) */
    sim_ms *ms;   /* NULL: single scattering; 166 KB, so on the heap, off the threads' stacks */
    int ms_modes; /* the lobe's modes the plan has (M + 1 at most) */
    double *msA[SIM_MS_MODES], *msT[SIM_MS_MODES]; /* per mode: glass to glass (N x N), glass to air (Na x N) */
    double *d1ms[SIM_MS_MODES];                    /* per mode, per incidence, at the glass nodes */
    double *d1_all, *dt_all, *ta_all; /* per incidence: seed modes, solved field, exit rows times it */
    mode_ws mw[PLAN_THREADS];
    int threads;
    double rho;
} eval_ws;

static void mode_ws_free(mode_ws *m)
{
    free(m->A);
    free(m->T);
    free(m->lu);
    free(m->B);
    free(m->TB);
    free(m->piv);
}

static int mode_ws_alloc(const sim_plan *p, mode_ws *m)
{
    size_t N = (size_t)p->g.n, Na = (size_t)(p->a.n > 0 ? p->a.n : 1), R = (size_t)(p->n_inc > 0 ? p->n_inc : 1);
    m->A = malloc(sizeof(double) * N * N);
    m->T = malloc(sizeof(double) * Na * N);
    m->lu = malloc(sizeof(double) * N * N);
    m->B = malloc(sizeof(double) * R * N);
    m->TB = malloc(sizeof(double) * R * Na);
    m->piv = malloc(sizeof(int) * N);
    return m->A && m->T && m->lu && m->B && m->TB && m->piv ? 0 : -1;
}

static void ws_free(eval_ws *w)
{
    for (int t = 0; t < PLAN_THREADS; t++)
        mode_ws_free(&w->mw[t]);
    free(w->dv);
    free(w->G2);
    free(w->ms);
    for (int m = 0; m < SIM_MS_MODES; m++) {
        free(w->msA[m]);
        free(w->msT[m]);
        free(w->d1ms[m]);
    }
    free(w->d1_all);
    free(w->dt_all);
    free(w->ta_all);
    free(w->work);
    sim_ndf_free(&w->ndf);
}

double *plan_g2_new(const sim_plan *p, const sim_ndf *d, const double *G)
{
    int N = p->g.n, Na = p->a.n;
    double *G2 = malloc(sizeof(double) * (size_t)(N + Na) * N);
    for (int i = 0; G2 && i < N + Na; i++) {
        double gi = i < N ? G[i] : sim_ndf_g1_theta(d, p->a.th[i - N], p->a.mu[i - N]);
        for (int j = 0; j < N; j++)
            G2[(size_t)i * N + j] = sim_ndf_g2(d, gi, G[j], i < N);
    }
    return G2;
}

/* G1 at the glass nodes, and per block D on its ring times its row's G1
 * (with correlated shadowing D alone, and the rows' G2): what every mode's
 * assembly shares. -1 when out of memory. */
static int block_weights(const sim_plan *p, eval_ws *w)
{
    int N = p->g.n, Na = p->a.n;
    for (int j = 0; j < N; j++)
        w->G[j] = sim_ndf_g1_theta(&w->ndf, p->g.th[j], p->g.mu[j]);
    if (p->direct)
        return 0;
    if (p->scene.shadowing == SIM_SHADOW_CORRELATED && !(w->G2 = plan_g2_new(p, &w->ndf, w->G)))
        return -1;
    size_t q = 0;
    for (int i = 0; i < N + Na; i++) {
        const plan_row *row = &p->rows[i];
        double gi = i < N ? w->G[i] : sim_ndf_g1_theta(&w->ndf, p->a.th[i - N], p->a.mu[i - N]);
        for (int b = 0; b < row->nb; b++, q++)
            w->dv[q] = gi == 0.0 ? 0.0 : sim_ndf_D_tilt_cos(&w->ndf, row->b[b].t, row->b[b].ct) * (w->G2 ? 1.0 : gi);
    }
    return 0;
}

/* The multiply scattered part on the nodes, and its seeds. -1 with the
 * message. */
static int ms_prepare(const sim_plan *p, eval_ws *w, char *err, size_t errlen)
{
    int N = p->g.n, Na = p->a.n;
    size_t R = (size_t)(p->n_inc > 0 ? p->n_inc : 1);
    int K = p->M + 1 < SIM_MS_MODES ? p->M + 1 : SIM_MS_MODES;
    if (!(w->ms = malloc(sizeof *w->ms))) {
        snprintf(err, errlen, "out of memory in the fast engine");
        return -1;
    }
    if (sim_ms_init_on(w->ms, &w->ndf, p->n, w->threads, err, errlen))
        return -1;
    for (int m = 0; m < K; m++) {
        w->msA[m] = malloc(sizeof(double) * (size_t)N * N);
        w->msT[m] = malloc(sizeof(double) * (size_t)(Na > 0 ? Na : 1) * N);
        w->d1ms[m] = malloc(sizeof(double) * R * N);
        if (!w->msA[m] || !w->msT[m] || !w->d1ms[m]) {
            snprintf(err, errlen, "out of memory in the fast engine");
            return -1;
        }
    }
    /* a row's output at azimuth 0 from the field's mode m, whose azimuth is that of the light's travel:
     * Walter's wi is the other way, so cos(m (phi_o - phi_i)) = (-1)^m cos(m phi) there */
    double turn[SIM_MS_MODES];
    for (int m = 0; m < K; m++)
        turn[m] = m == 0 ? 2.0 * M_PI : m % 2 ? -M_PI : M_PI;
    sim_ms_node gx[PLAN_NMAX], ax[PLAN_NMAX];
    for (int j = 0; j < N; j++)
        sim_ms_node_at(p->g.th[j], &gx[j]);
    for (int a = 0; a < Na; a++)
        sim_ms_node_at(p->a.th[a], &ax[a]);
    for (int m = 0; m < K; m++)
        for (int j = 0; j < N; j++) {
            double mu = p->g.mu[j], c = turn[m] * p->g.w[j] * mu * plate_round_trip(&p->scene, mu);
            for (int i = 0; i < N; i++)
                w->msA[m][(size_t)i * N + j] = c * sim_ms_mode_at(w->ms, m, 1, &gx[j], 1, &gx[i]);
            for (int a = 0; a < Na; a++)
                w->msT[m][(size_t)a * N + j] = c * sim_ms_mode_at(w->ms, m, 1, &gx[j], 0, &ax[a]);
        }
    for (int k = 0; k < p->n_inc; k++) {
        sim_vec wi = p->inc[k].wi;
        double r = hypot(wi.x, wi.y), phi = atan2(wi.y, wi.x); /* the seed's azimuths are from +x */
        sim_ms_node in;
        sim_ms_node_at(acos(fmin(1.0, fabs(wi.z))), &in);
        for (int m = 0; m < K; m++)
            for (int j = 0; j < N; j++)
                w->d1ms[m][(size_t)k * N + j] = p->inc[k].e0 * (m == 0 ? 1.0 : r > 1e-12 ? cos(m * phi) : 0.0) *
                                                sim_ms_mode_at(w->ms, m, wi.z < 0.0, &in, 1, &gx[j]);
    }
    w->ms_modes = K;
    return 0;
}

/* Mode m's multiply scattered part (m < ms_modes) added to A0 and T0
 * (the kernel and exit rows of single scattering), into A and T (which may
 * be A0 and T0). */
static void ms_add(const sim_plan *p, const eval_ws *w, int m, const double *A0, const double *T0, double *A,
                   double *T)
{
    size_t NN = (size_t)p->g.n * p->g.n, AN = (size_t)p->a.n * p->g.n;
    for (size_t x = 0; x < NN; x++)
        A[x] = A0[x] + w->msA[m][x];
    for (size_t x = 0; x < AN; x++)
        T[x] = T0[x] + w->msT[m][x];
}

/* Row i of one mode from its store's run cm: each block times its weight
 * and the columns' G1 (or the row's G2), added into out. */
static void add_row(const sim_plan *p, const eval_ws *w, int i, const float *cm, double *out)
{
    const plan_row *row = &p->rows[i];
    for (int b = 0; b < row->nb; b++) {
        double dv = w->dv[row->q0 + (size_t)b];
        if (dv == 0.0)
            continue;
        const plan_block *bl = &row->b[b];
        const float *c = cm + bl->off;
        const double *g = (w->G2 ? w->G2 + (size_t)i * p->g.n : w->G) + bl->j0;
        double *dst = out + bl->j0;
        for (int x = 0; x < bl->len; x++)
            dst[x] += dv * c[x] * g[x];
    }
}

/* Mode m's kernel A and exit rows T: the blocks' runs of that mode times
 * their weights and the columns' G1, added into one mode's matrices (the
 * store is read once, in order, and the matrices stay in cache through
 * the factorisation that follows); a one-evaluation plan's own. */
static void assemble_mode(const sim_plan *p, const eval_ws *w, mode_ws *mw, int m, const double **A,
                          const double **T)
{
    int N = p->g.n, Na = p->a.n;
    size_t NN = (size_t)N * N, AN = (size_t)Na * N;
    if (p->direct) {
        *A = p->Ad + m * NN;
        *T = p->Td + m * AN;
        if (m < w->ms_modes) { /* the plan's own stay as they are */
            ms_add(p, w, m, *A, *T, mw->A, mw->T);
            *A = mw->A;
            *T = mw->T;
        }
        return;
    }
    memset(mw->A, 0, sizeof(double) * NN);
    memset(mw->T, 0, sizeof(double) * AN);
    for (int t = 0; t < p->n_store; t++) {
        const float *cm = p->store[t] + (size_t)m * p->store_stride[t];
        for (int i = t; i < N + Na; i += p->n_store)
            add_row(p, w, i, cm, i < N ? mw->A + (size_t)i * N : mw->T + (size_t)(i - N) * N);
    }
    if (m < w->ms_modes)
        ms_add(p, w, m, mw->A, mw->T, mw->A, mw->T);
    *A = mw->A;
    *T = mw->T;
}

/* Mode m of every incidence's field d = (I - A)^-1 d1 and of the exit
 * rows times it, the incidences as the sides of one solve. -1 when
 * I - A is singular. */
static int solve_mode(const sim_plan *p, eval_ws *w, mode_ws *mw, int m, const double *A, const double *T)
{
    int N = p->g.n, Na = p->a.n, M1 = p->M + 1, R = p->n_inc;
    size_t NN = (size_t)N * N, MN = (size_t)M1 * N, MA = (size_t)M1 * Na;
    double *l = mw->lu, *B = mw->B, *TB = mw->TB;
    for (size_t x = 0; x < NN; x++)
        l[x] = -A[x];
    for (int i = 0; i < N; i++)
        l[(size_t)i * N + i] += 1.0;
    if (sim_lu_factor(l, N, mw->piv))
        return -1;
    const double *d1m = m < w->ms_modes ? w->d1ms[m] : NULL; /* its multiply scattered seed */
    for (int j = 0; j < N; j++)
        for (int k = 0; k < R; k++)
            B[(size_t)j * R + k] = w->d1_all[(size_t)k * MN + (size_t)m * N + j] + (d1m ? d1m[(size_t)k * N + j] : 0.0);
    sim_lu_solve(l, N, mw->piv, B, R);
    for (int j = 0; j < N; j++)
        for (int k = 0; k < R; k++)
            w->dt_all[(size_t)k * MN + (size_t)m * N + j] = B[(size_t)j * R + k];
    for (int a = 0; a < Na; a++) {
        const double *t = T + (size_t)a * N;
        double *tb = TB + (size_t)a * R;
        for (int k = 0; k < R; k++)
            tb[k] = 0.0;
        for (int j = 0; j < N; j++) {
            double tj = t[j];
            const double *bj = B + (size_t)j * R;
            for (int k = 0; k < R; k++)
                tb[k] += tj * bj[k];
        }
    }
    for (int a = 0; a < Na; a++)
        for (int k = 0; k < R; k++)
            w->ta_all[(size_t)k * MA + (size_t)m * Na + a] = TB[(size_t)a * R + k];
    return 0;
}

static void diverged_message(const sim_scene *s, double rho, char *err, size_t errlen)
{
    if (!s->shadowing)
        snprintf(err, errlen, "shadowing off: the light trapped in the plate grows from bounce to bounce "
                 "(without masking the rough face returns more light than it receives at oblique directions: "
                 "%.4f times, near grazing), so the path series diverges; turn shadowing on", rho);
    else
        snprintf(err, errlen, "the path series does not converge (spectral radius %.4f)", rho);
}

/* The points of incidence i (plan positions first .. first + count). */
static void incidence_points(const sim_plan *p, eval_ws *w, int i, size_t first, size_t count, double *out)
{
    int M1 = p->M + 1;
    const double *d1 = w->d1_all + (size_t)i * M1 * p->g.n, *dt = w->dt_all + (size_t)i * M1 * p->g.n;
    const double *ta = w->ta_all + (size_t)i * M1 * p->a.n;
    for (size_t k = first; k < first + count; k++) {
        const plan_pt *pt = &p->pt[k];
        double v = terms_value(&w->ndf, p->term + pt->t0, pt->nt);
        if (pt->exit > 0.0) {
            int n = pt->glass ? p->g.n : p->a.n;
            const double *f = pt->glass ? dt : ta, *f1 = d1;
            double ms = 0.0, c1 = cos(pt->phi), cm1 = 1.0, cm = 1.0;
            double pm = 1.0;
            for (int m = 0; m < M1; m++) {
                const double *fm = f + (size_t)m * n + pt->j0, *gm = f1 + (size_t)m * n + pt->j0;
                double x;
                if (m > 0 && pt->pole >= 0.0) { /* near the pole: regular in sin^m, from the first node */
                    pm *= pt->pole;
                    x = pm * (f[(size_t)m * n] - (pt->glass ? f1[(size_t)m * n] : 0.0));
                } else {
                    x = pt->lw[0] * fm[0] + pt->lw[1] * fm[1] + pt->lw[2] * fm[2] + pt->lw[3] * fm[3];
                    if (pt->glass) /* the first scattering is in the closed form already */
                        x -= pt->lw[0] * gm[0] + pt->lw[1] * gm[1] + pt->lw[2] * gm[2] + pt->lw[3] * gm[3];
                }
                ms += cm * x;
                double next = m == 0 ? c1 : 2.0 * c1 * cm - cm1;
                cm1 = cm;
                cm = next;
            }
            v += pt->exit * ms;
        }
        if (w->ms && pt->leave.z > 0.0) /* straight out through the rough face: the lobe at the centre */
            v += p->inc[i].e0 * sim_ms_bsdf(w->ms, p->inc[i].wi, pt->leave);
        v += pt->delta;
        out[p->order[k]] = v > 0.0 ? v : 0.0; /* interpolation ringing never makes light negative */
    }
}

/* A share of an evaluation: modes t + m0, t + m0 + step, ... or the plan's
 * points [first, first + count). */
typedef struct {
    const sim_plan *p;
    eval_ws *w;
    int t, step, m0, rc;
    size_t first, count;
    double *out;
} eval_job;

static void *modes_worker(void *vp)
{
    eval_job *j = vp;
    mode_ws *mw = &j->w->mw[j->t];
    for (int m = j->m0 + j->t; m < j->p->M + 1 && j->rc == 0; m += j->step) {
        const double *A, *T;
        assemble_mode(j->p, j->w, mw, m, &A, &T);
        j->rc = solve_mode(j->p, j->w, mw, m, A, T);
    }
    return NULL;
}

static void *points_worker(void *vp)
{
    eval_job *j = vp;
    const sim_plan *p = j->p;
    size_t at = 0, end = j->first + j->count;
    if (p->first) { /* the first scattering alone: each point's closed forms and delta */
        for (size_t k = j->first; k < end; k++) {
            const plan_pt *pt = &p->pt[k];
            j->out[p->order[k]] = pt->delta + terms_value(&j->w->ndf, p->term + pt->t0, pt->nt);
        }
        return NULL;
    }
    for (int k = 0; k < p->n_inc; k++) {
        size_t n = (size_t)p->inc[k].n_pts, lo = at > j->first ? at : j->first, hi = at + n < end ? at + n : end;
        if (lo < hi)
            incidence_points(p, j->w, k, lo, hi - lo, j->out);
        at += n;
    }
    return NULL;
}

/* The plan's points shared among nt threads, in equal runs. */
static void all_points(const sim_plan *p, eval_ws *w, int nt, double *out)
{
    eval_job jobs[PLAN_THREADS];
    size_t n = p->n_pts, at = 0;
    for (int t = 0; t < nt; t++) {
        size_t c = n / (size_t)nt + ((size_t)t < n % (size_t)nt);
        jobs[t] = (eval_job){.p = p, .w = w, .t = t, .first = at, .count = c, .out = out};
        at += c;
    }
    sim_jobs_run(points_worker, jobs, sizeof jobs[0], nt);
}

/* Each incidence's energy line: the path orders the evaluation stands for
 * (this engine tracks no R, T or loss: -1). */
static void plan_energy(const sim_plan *p, int orders, sim_energy *energy)
{
    for (int k = 0; energy && k < p->n_inc; k++)
        energy[k] = (sim_energy){.theta_i = p->inc[k].ti, .r = -1.0, .t = -1.0, .absorbed = -1.0, .lost = -1.0,
                                 .orders = orders};
}

/* The first scattering alone, on threads. */
static int plan_eval_first(const sim_plan *p, const sim_ndf_spec *spec, int threads, double *bsdf,
                           sim_energy *energy, char *err, size_t errlen)
{
    eval_ws w;
    memset(&w, 0, sizeof w);
    if (sim_ndf_init(&w.ndf, spec, p->scene.shadowing, err, errlen))
        return -1;
    all_points(p, &w, threads, bsdf);
    plan_energy(p, 1, energy);
    sim_ndf_free(&w.ndf);
    return 0;
}

/* The energy mode first (it decides whether the series has a sum at all),
 * then the other modes shared among the threads. Returns 0, or -1 with
 * the message. */
static int all_modes(const sim_plan *p, eval_ws *w, char *err, size_t errlen)
{
    int M1 = p->M + 1, N = p->g.n;
    const double *A, *T;
    assemble_mode(p, w, &w->mw[0], 0, &A, &T);
    w->rho = spectral_radius(A, N, w->work, w->work + N);
    if (!p->scene.shadowing) /* near grazing without masking: more back than came */
        w->rho = fmax(w->rho, max_albedo(p, &w->ndf));
    int rc = w->rho < 1.0 - 1e-9 ? solve_mode(p, w, &w->mw[0], 0, A, T) : -1;
    if (rc == 0 && M1 > 1) {
        int nt = w->threads < M1 - 1 ? w->threads : M1 - 1;
        eval_job jobs[PLAN_THREADS];
        for (int t = 0; t < nt; t++)
            jobs[t] = (eval_job){.p = p, .w = w, .t = t, .step = nt, .m0 = 1};
        sim_jobs_run(modes_worker, jobs, sizeof jobs[0], nt);
        for (int t = 0; t < nt; t++)
            rc = rc || jobs[t].rc;
    }
    if (rc)
        diverged_message(&p->scene, w->rho, err, errlen);
    return rc;
}

static int eval_threads(int threads)
{
    return threads < 1 ? 1 : threads > PLAN_THREADS ? PLAN_THREADS : threads;
}

int sim_plan_eval(const sim_plan *p, const sim_ndf_spec *spec, double *bsdf, sim_energy *energy, char *err,
                  size_t errlen)
{
    return sim_plan_eval_on(p, 1, spec, bsdf, energy, err, errlen);
}

int sim_plan_eval_on(const sim_plan *p, int threads, const sim_ndf_spec *spec, double *bsdf, sim_energy *energy,
                     char *err, size_t errlen)
{
    if (p->first)
        return plan_eval_first(p, spec, eval_threads(threads), bsdf, energy, err, errlen);
    if (p->v1)
        return plan_eval_v1(p, spec, bsdf, energy, err, errlen);
    eval_ws w;
    memset(&w, 0, sizeof w);
    int N = p->g.n, Na = p->a.n, M1 = p->M + 1;
    if (p->direct && memcmp(spec, &p->scene.ndf, sizeof *spec)) {
        snprintf(err, errlen, "internal error: a one-evaluation plan asked for another density");
        return -1;
    }
    if (sim_ndf_init(&w.ndf, spec, p->scene.shadowing, err, errlen))
        return -1;
    w.threads = eval_threads(threads);
    size_t R = (size_t)(p->n_inc > 0 ? p->n_inc : 1);
    w.dv = malloc(sizeof(double) * (p->n_blocks ? p->n_blocks : 1));
    w.d1_all = malloc(sizeof(double) * R * M1 * N);
    w.dt_all = malloc(sizeof(double) * R * M1 * N);
    w.ta_all = malloc(sizeof(double) * R * M1 * (Na > 0 ? Na : 1));
    w.work = malloc(sizeof(double) * 2 * N);
    int rc = -1, ok = w.dv && w.d1_all && w.dt_all && w.ta_all && w.work;
    for (int t = 0; t < w.threads && ok; t++)
        ok = mode_ws_alloc(p, &w.mw[t]) == 0;
    if (!ok) {
        snprintf(err, errlen, "out of memory in the fast engine");
        goto done;
    }
    if (block_weights(p, &w)) {
        snprintf(err, errlen, "out of memory in the fast engine");
        goto done;
    }
    if (p->scene.scattering == SIM_SCATTER_MULTIPLE && ms_prepare(p, &w, err, errlen))
        goto done;
    for (int k = 0; k < p->n_inc; k++)
        seed_modes(p, &w.ndf, w.G, k, w.d1_all + (size_t)k * M1 * N);
    if (all_modes(p, &w, err, errlen))
        goto done;
    all_points(p, &w, w.threads, bsdf);
    double tol = p->res.tol > 0 ? p->res.tol : 1e-6;
    /* the orders a series would need to leave tol: the solve sums them all */
    plan_energy(p, w.rho > 0 ? 2 + (int)ceil(log(tol) / log(w.rho)) : 2, energy);
    rc = 0;
done:
    ws_free(&w);
    return rc;
}
