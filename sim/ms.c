/* ms.c - the multiply scattered part of the rough boundary: its tables
 * (see ms.h) from the facet integrals (ms_facets.c), the chain's solve per
 * mode, the balance that makes them reciprocal, energy-exact and positive,
 * and their reading. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "jobs.h"
#include "lu.h"
#include "ms_int.h"

/* What the tables are made in (on the heap): the chain's system and its
 * exits per mode, and the first facet's integrals per incidence node. */
typedef struct {
    double A[SIM_MS_MODES][MS_NS * MS_NS];
    double Y[SIM_MS_MODES][MS_NS * MS_NO];
    double K[SIM_MS_MODES][2 * SIM_MS_N][2 * SIM_MS_N];
    double c[MS_NO][SIM_MS_MODES][MS_NS]; /* incidence node (side by node): its masked light into the chain's rays */
    double acc[MS_NO][2];                 /* and its ms_job.acc */
    double wk[SIM_MS_N];                  /* the exit nodes' shares of d mu */
    int singular[SIM_MS_MODES];
} ms_work;

/* The chain: Y_m = M_m Y_m + B_m over its rays, M_m the light a ray
 * passes to the next (mode m: times the cosine of the turn in azimuth,
 * which composes), B_m the modes of what it sends out, per solid angle at
 * each exit node: in closed form (ms_leave_density times the escape), so
 * that the exits are smooth in angle, scaled to the facet quadrature's own
 * share that leaves (the chain then keeps all the light). Ray r's rows of
 * A (M_m, to become 1 - M_m) and Y (B_m, solved in place by chain_solve). */
static void chain_ray(const ms_quad *q, ms_work *wm, int r)
{
    const double *wk = wm->wk;
    static const int S = MS_NS;
    double(*A)[MS_NS * MS_NS] = wm->A, (*Y)[MS_NS * MS_NO] = wm->Y;
    int s = r / SIM_MS_NP, k = r % SIM_MS_NP;
    double a = k * MS_DAL;
    ms_job j;
    double next[MS_NS][SIM_MS_MODES] = {{0.0}};
    ms_job_init(&j, q, s, 0, -sin(a), -cos(a));
    j.next = next;
    ms_integrate(&j);
    for (int m = 0; m < SIM_MS_MODES; m++)
        for (int x = 0; x < S; x++)
            A[m][(size_t)r * S + x] = next[x][m];
    double *y0 = Y[0] + (size_t)r * MS_NO;
    if (!(j.acc[0] > 0.0)) { /* no facet faces it (it goes up, steeper than the facets turn): it leaves as it
                              * goes, along its own azimuth (modes above 0: twice mode 0's, but straight up,
                              * where it has none) */
        double t;
        int i = ms_hat(a, ms_node_th(0), MS_DTH, SIM_MS_N, &t) + s * SIM_MS_N;
        y0[i] = (1.0 - t) / (2.0 * M_PI * wk[i % SIM_MS_N]);
        y0[i + 1] = t / (2.0 * M_PI * wk[(i + 1) % SIM_MS_N]);
        for (int m = 1; m < SIM_MS_MODES && a > 0.0; m++) {
            Y[m][(size_t)r * MS_NO + i] = 2.0 * y0[i];
            Y[m][(size_t)r * MS_NO + i + 1] = 2.0 * y0[i + 1];
        }
        return;
    }
    sim_vec v = sim_v(j.vx, 0.0, j.vz);
    double out = 0.0;
    for (int side = 0; side < 2; side++)
        for (int ko = 0; ko < SIM_MS_N; ko++) {
            double st = q->ex_st[ko], ct = q->ex_ct[ko], g = ms_escape(&j, q->ex_g[ko], side == s);
            double pm[SIM_MS_MODES] = {0.0};
            for (int f = 0; f < MS_NPHI && g > 0.0; f++) {
                double cp = q->ex_c[f], sp = q->ex_s[f];
                sim_vec o = side == s ? sim_v(st * cp, st * sp, ct) : sim_v(st * cp, -st * sp, -ct);
                double pd = ms_leave_density(q, s, v, o, j.acc[0]) * g;
                if (pd != 0.0)
                    for (int m = 0; m < SIM_MS_MODES; m++)
                        pm[m] += pd * q->ex_m[m][f];
            }
            for (int m = 0; m < SIM_MS_MODES; m++)
                Y[m][(size_t)r * MS_NO + side * SIM_MS_N + ko] = (m ? 2.0 : 1.0) * pm[m] / MS_NPHI;
            out += 2.0 * M_PI * wk[ko] * pm[0] / MS_NPHI;
        }
    double sc = out > 0.0 ? j.acc[1] / j.acc[0] / out : 0.0;
    for (int m = 0; m < SIM_MS_MODES; m++) {
        for (int x = 0; x < MS_NO; x++)
            Y[m][(size_t)r * MS_NO + x] *= sc;
        for (int x = 0; x < S; x++)
            A[m][(size_t)r * S + x] /= -j.acc[0];
    }
}

/* Incidence node x (side by polar node): the first facet's integrals,
 * its albedo (ms->E) and where the light it masks goes into the
 * chain. */
static void first_facet(const ms_quad *q, ms_work *wm, sim_ms *ms, int x)
{
    int s = x / SIM_MS_N, k = x % SIM_MS_N;
    double th = ms_node_th(k);
    ms_job j;
    ms_job_init(&j, q, s, 1, sin(th), cos(th));
    j.g1i = sim_ndf_g1(q->d, cos(th));
    double next[MS_NS][SIM_MS_MODES] = {{0.0}};
    j.next = next;
    if (j.g1i > 0.0)
        ms_integrate(&j);
    for (int mode = 0; mode < SIM_MS_MODES; mode++)
        for (int r = 0; r < MS_NS; r++)
            wm->c[x][mode][r] = next[r][mode];
    memcpy(wm->acc[x], j.acc, sizeof j.acc);
    ms->E[s][k] = fmin(1.0, j.acc[0]);
}

/* Mode m: the chain's system solved for its exits (wm->Y[m] in place;
 * wm->singular[m] when it has no solution), then each incidence's lobe
 * (m->F[m], before the balance). */
static void chain_solve(sim_ms *ms, ms_work *wm, int m)
{
    static const int S = MS_NS;
    int piv[MS_NS];
    double *A = wm->A[m], *Y = wm->Y[m];
    for (int r = 0; r < S; r++)
        A[(size_t)r * S + r] += 1.0;
    wm->singular[m] = sim_lu_factor(A, S, piv) != 0;
    if (wm->singular[m])
        return;
    sim_lu_solve(A, S, piv, Y, MS_NO);
    for (int x = 0; x < MS_NO; x++) {
        int s = x / SIM_MS_N, k = x % SIM_MS_N;
        double scale = wm->acc[x][1] > 0.0 ? (1.0 - ms->E[s][k]) / wm->acc[x][1] : 0.0;
        double h[MS_NO] = {0.0};
        for (int r = 0; r < S; r++) {
            double cr = wm->c[x][m][r];
            if (cr != 0.0)
                for (int o = 0; o < MS_NO; o++)
                    h[o] += cr * Y[(size_t)r * MS_NO + o];
        }
        for (int o = 0; o < MS_NO; o++) /* per solid angle over mu_o */
            ms->F[m][s][o / SIM_MS_N][k][o % SIM_MS_N] = scale * h[o] / cos(ms_node_th(o % SIM_MS_N));
    }
}

/* int hat_k(theta) sin theta cos^p theta dtheta: a polar node's share of
 * d mu (p 0) and of mu d mu (p 1, what a lobe interpolated linearly
 * returns in energy). */
static void node_weights(double *wk, int p)
{
    enum { STEPS = 1800 };
    for (int k = 0; k < SIM_MS_N; k++)
        wk[k] = 0.0;
    for (int i = 0; i < STEPS; i++) {
        double th = (i + 0.5) * (M_PI / 2.0) / STEPS, w = sin(th) * (p ? cos(th) : 1.0) * (M_PI / 2.0) / STEPS, t;
        int k = ms_hat(th, ms_node_th(0), MS_DTH, SIM_MS_N, &t);
        wk[k] += w * (1.0 - t);
        wk[k + 1] += w * t;
    }
}

enum { NCHK = 2 * SIM_MS_MODES }; /* azimuths over [0, pi] a lobe's sign is checked on */

/* A narrow lobe that leans hard (Beckmann 0.3 at 75 deg) cut at
 * SIM_MS_MODES rings negative backward (Gibbs), and a point's value cut at
 * 0 there makes light (0.3 % of the plate's, measured at 12 modes): the
 * modes are damped toward Fejer's means, by (1 - t m / SIM_MS_MODES), with
 * the least t that leaves the lobe nowhere negative (Fejer's own, t = 1,
 * keeps a positive lobe positive; scaling the modes alike instead
 * flattened the lean: Beckmann 0.3's R 60 1.9 % of peak off the walk so,
 * 0.6 % damped). The
 * damped lobe is a(phi) - t b(phi): t's bounds in closed form. Pair and
 * reverse differ by a positive factor and get the same t (reciprocity
 * kept); mode 0, the energy, stays. Where even t = 1 leaves it negative
 * (a lobe the chain made so) its damped modes are scaled alike too. */
static void positive(sim_ms *m, int a, int b, int i, int o, const double (*cs)[SIM_MS_MODES])
{
    double f[SIM_MS_MODES], lo = 0.0, hi = INFINITY, least = INFINITY, least0 = INFINITY;
    for (int mode = 0; mode < SIM_MS_MODES; mode++)
        f[mode] = m->F[mode][a][b][i][o];
    double sum = 0.0;
    for (int mode = 1; mode < SIM_MS_MODES; mode++)
        sum += fabs(f[mode]);
    if (sum <= f[0]) /* nowhere negative, wherever it is looked at */
        return;
    for (int k = 0; k <= NCHK; k++) {
        double va = f[0], vb = 0.0;
        for (int mode = 1; mode < SIM_MS_MODES; mode++) {
            va += f[mode] * cs[k][mode];
            vb += f[mode] * cs[k][mode] * mode / SIM_MS_MODES;
        }
        least0 = fmin(least0, va);
        least = fmin(least, va - vb);
        if (vb < 0.0)
            lo = fmax(lo, va / vb);
        else if (vb > 0.0)
            hi = fmin(hi, va / vb);
        else if (va < 0.0)
            lo = INFINITY;
    }
    if (least0 >= 0.0)
        return;
    double t = lo <= hi && lo <= 1.0 ? lo : 1.0, lam = 1.0; /* lo > hi: no t does, Fejer's and scaled */
    if (t == 1.0 && least < 0.0) /* the higher modes' most negative damped sum is f0 - least */
        lam = f[0] > 0.0 ? f[0] / (f[0] - least) : 0.0;
    for (int mode = 1; mode < SIM_MS_MODES; mode++)
        m->F[mode][a][b][i][o] = lam * (1.0 - t * mode / SIM_MS_MODES) * f[mode];
}

/* Reciprocity and energy at once: K(x, y) = F(x -> y) / eta_y^2 over both
 * sides' nodes is symmetric for a reciprocal lobe, and a lobe that keeps
 * the energy has sum_y K(x, y) u_y = 1 - E(x) with u_y = eta_y^2 2 pi int
 * hat_y mu dmu. The chain's lobe is neither exactly (its facets' heights
 * are known to first order only, and the first facet's correlation is not
 * carried on): K is made symmetric, then scaled as
 * D K D (a symmetric Sinkhorn balance) to the energy; the modes above 0
 * are made symmetric and scaled with the same D. */
static void balance(sim_ms *m, ms_work *wm)
{
    enum { X = 2 * SIM_MS_N };
    double(*K)[X][X] = wm->K, u[X], t[X], d[X], cs[NCHK + 1][SIM_MS_MODES];
    for (int k = 0; k <= NCHK; k++)
        for (int mode = 0; mode < SIM_MS_MODES; mode++)
            cs[k][mode] = cos(mode * M_PI * k / NCHK);
    for (int x = 0; x < X; x++) {
        int a = x / SIM_MS_N, i = x % SIM_MS_N;
        double ea = a ? m->n : 1.0;
        u[x] = ea * ea * 2.0 * M_PI * m->wmu[i];
        t[x] = 1.0 - m->E[a][i];
        d[x] = 1.0;
        for (int y = 0; y < X; y++) {
            int b = y / SIM_MS_N, o = y % SIM_MS_N;
            double eb = b ? m->n : 1.0;
            for (int mode = 0; mode < SIM_MS_MODES; mode++)
                K[mode][x][y] = m->F[mode][a][b][i][o] / (eb * eb);
        }
    }
    for (int mode = 0; mode < SIM_MS_MODES; mode++)
        for (int x = 0; x < X; x++)
            for (int y = 0; y < x; y++)
                K[mode][x][y] = K[mode][y][x] = 0.5 * (K[mode][x][y] + K[mode][y][x]);
    for (int it = 0; it < 200; it++) {
        double worst = 0.0;
        for (int x = 0; x < X; x++) {
            double r = 0.0;
            for (int y = 0; y < X; y++)
                r += K[0][x][y] * d[y] * u[y];
            double nd = r > 0.0 && t[x] > 0.0 ? sqrt(d[x] * t[x] / r) : 0.0;
            worst = fmax(worst, fabs(nd - d[x]) / fmax(nd, 1e-300));
            d[x] = nd;
        }
        if (worst < 1e-10)
            break;
    }
    for (int x = 0; x < X; x++)
        for (int y = 0; y < X; y++) {
            int a = x / SIM_MS_N, i = x % SIM_MS_N, b = y / SIM_MS_N, o = y % SIM_MS_N;
            double eb = b ? m->n : 1.0;
            for (int mode = 0; mode < SIM_MS_MODES; mode++)
                m->F[mode][a][b][i][o] = eb * eb * d[x] * K[mode][x][y] * d[y];
            positive(m, a, b, i, o, cs);
        }
}

/* One thread's share of a phase: items t, t + step, ... */
typedef struct {
    const ms_quad *q;
    ms_work *wm;
    sim_ms *ms;
    int phase, t, step;
} ms_thread;

static void *ms_worker(void *arg)
{
    const ms_thread *w = arg;
    if (w->phase == 0) /* the facet integrals: the first facet's per incidence node, the chain's per ray */
        for (int i = w->t; i < MS_NO + MS_NS; i += w->step) {
            if (i < MS_NO)
                first_facet(w->q, w->wm, w->ms, i);
            else
                chain_ray(w->q, w->wm, i - MS_NO);
        }
    else
        for (int m = w->t; m < SIM_MS_MODES; m += w->step)
            chain_solve(w->ms, w->wm, m);
    return NULL;
}

int sim_ms_init(sim_ms *m, const sim_ndf *d, double n, char *err, size_t errlen)
{
    return sim_ms_init_on(m, d, n, 1, err, errlen);
}

int sim_ms_init_on(sim_ms *m, const sim_ndf *d, double n, int threads, char *err, size_t errlen)
{
    if (!d->shadowing) {
        snprintf(err, errlen, "multiple scattering needs shadowing: without masking no light is lost to give back");
        return -1;
    }
    if (!(n > 1.0 && n <= 5.0)) {
        snprintf(err, errlen, "multiple scattering: n %g not in (1, 5]", n);
        return -1;
    }
    ms_quad q;
    ms_quad_init(&q, d, n);
    ms_work *wm = calloc(1, sizeof *wm);
    if (!wm) {
        snprintf(err, errlen, "multiple scattering: out of memory");
        return -1;
    }
    memset(m, 0, sizeof *m);
    m->n = n;
    node_weights(wm->wk, 0);
    node_weights(m->wmu, 1);
    int nt = threads < 1 ? 1 : threads > SIM_MS_THREADS ? SIM_MS_THREADS : threads;
    ms_thread jobs[SIM_MS_THREADS];
    for (int phase = 0; phase < 2; phase++) {
        for (int t = 0; t < nt; t++)
            jobs[t] = (ms_thread){.q = &q, .wm = wm, .ms = m, .phase = phase, .t = t, .step = nt};
        sim_jobs_run(ms_worker, jobs, sizeof jobs[0], nt);
    }
    for (int mode = 0; mode < SIM_MS_MODES; mode++)
        if (wm->singular[mode]) {
            snprintf(err, errlen, "multiple scattering: the chain of facets has no solution (singular)");
            free(wm);
            return -1;
        }
    balance(m, wm);
    free(wm);
    return 0;
}

/* Catmull-Rom weights over the polar nodes at angle th (flat past the
 * ends): the incidence's, where the albedo curves (GGX 0.6 at 80 deg from
 * the air: linear 0.5714, the walk 0.5759) and the energy a lobe returns
 * must follow it (Beckmann 0.3's plate at 75 deg: 1 to 2 % too much light
 * with linear weights). */
static void cubic_weights(double th, int *idx, double *w)
{
    double t;
    int i = ms_hat(th, ms_node_th(0), MS_DTH, SIM_MS_N, &t);
    double t2 = t * t, t3 = t2 * t;
    double c[4] = {-0.5 * t3 + t2 - 0.5 * t, 1.5 * t3 - 2.5 * t2 + 1.0, -1.5 * t3 + 2.0 * t2 + 0.5 * t,
                   0.5 * t3 - 0.5 * t2};
    for (int k = 0; k < 4; k++) {
        int x = i - 1 + k;
        idx[k] = x < 0 ? 0 : x > SIM_MS_N - 1 ? SIM_MS_N - 1 : x;
        w[k] = c[k];
    }
}

void sim_ms_node_at(double th, sim_ms_node *x)
{
    cubic_weights(th, x->i, x->w);
    x->o = ms_hat(th, ms_node_th(0), MS_DTH, SIM_MS_N, &x->t);
}

double sim_ms_mode_at(const sim_ms *m, int mode, int from_glass, const sim_ms_node *in, int to_glass,
                      const sim_ms_node *out)
{
    if (mode < 0 || mode >= SIM_MS_MODES)
        return 0.0;
    const double(*F)[SIM_MS_N] = m->F[mode][!!from_glass][!!to_glass];
    int o = out->o;
    double to = out->t, v = 0.0;
    for (int k = 0; k < 4; k++)
        v += in->w[k] * ((1.0 - to) * F[in->i[k]][o] + to * F[in->i[k]][o + 1]);
    return v;
}

double sim_ms_mode(const sim_ms *m, int mode, int from_glass, double mu_i, int to_glass, double mu_o)
{
    sim_ms_node a, b;
    sim_ms_node_at(ms_angle_of(mu_i), &a);
    sim_ms_node_at(ms_angle_of(mu_o), &b);
    return sim_ms_mode_at(m, mode, from_glass, &a, to_glass, &b);
}

double sim_ms_bsdf(const sim_ms *m, sim_vec wi, sim_vec wo)
{
    if (wi.z == 0.0 || wo.z == 0.0)
        return 0.0;
    double ri = hypot(wi.x, wi.y), ro = hypot(wo.x, wo.y);
    int vertical = !(ri > 1e-12 && ro > 1e-12); /* no azimuth: mode 0 alone */
    double cphi = vertical ? 0.0 : (wi.x * wo.x + wi.y * wo.y) / (ri * ro);
    int a = wi.z < 0.0, b = wo.z < 0.0;
    sim_ms_node x, y;
    sim_ms_node_at(ms_angle_of(fabs(wi.z)), &x);
    sim_ms_node_at(ms_angle_of(fabs(wo.z)), &y);
    double f = 0.0, cm1 = 1.0, cm = 1.0;
    for (int mode = 0; mode < (vertical ? 1 : SIM_MS_MODES); mode++) {
        f += cm * sim_ms_mode_at(m, mode, a, &x, b, &y);
        double next = mode == 0 ? cphi : 2.0 * cphi * cm - cm1;
        cm1 = cm;
        cm = next;
    }
    return f > 0.0 ? f : 0.0;
}

static double cubic_at(const double *t, double mu)
{
    double w[4], v = 0.0;
    int idx[4];
    cubic_weights(ms_angle_of(mu), idx, w);
    for (int k = 0; k < 4; k++)
        v += w[k] * t[idx[k]];
    return v;
}

double sim_ms_albedo(const sim_ms *m, int from_glass, double mu) { return cubic_at(m->E[!!from_glass], mu); }

double sim_ms_energy(const sim_ms *m, int from_glass, int to_glass, double mu)
{
    double sum = 0.0;
    sim_ms_node in, out = {.t = 0.0};
    sim_ms_node_at(ms_angle_of(mu), &in);
    for (int k = 0; k < SIM_MS_N; k++) {
        out.o = k < SIM_MS_N - 1 ? k : k - 1; /* node k itself */
        out.t = k < SIM_MS_N - 1 ? 0.0 : 1.0;
        sum += 2.0 * M_PI * m->wmu[k] * sim_ms_mode_at(m, 0, from_glass, &in, to_glass, &out);
    }
    return sum;
}
