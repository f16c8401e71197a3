/* ms.c - the multiply scattered part of the rough boundary as energy
 * compensation (see ms.h): tables of the single-scattering albedo and of
 * where the masked light goes, by quadrature over facet normals.
 *
 * Every integral here is over facet normals m = (sin t cos psi, sin t sin
 * psi, cos t) on the density's own tilt nodes and a midpoint rule in psi
 * over [0, pi] (the directions lie in the xz plane: the integrand is even
 * in psi). A side's frame has its medium above (+z); the glass's facets
 * are the air's turned over, with the same density. */
#include <math.h>
#include <stdio.h>

#include "fresnel.h"
#include "lu.h"
#include "ms.h"
#include "quad.h"

#define PER_PANEL 6 /* tilt nodes per panel of the density (its own, and split at the kinks) */
#define PER_PIECE 8 /* azimuth nodes per piece of a ring between kinks */
#define MAX_TILT 512
#define MAX_KINK 16
#define STEP (M_PI / 2.0 / (SIM_MS_N - 1)) /* the albedo tables' step in theta */
#define STEP_P (M_PI / (SIM_MS_N - 1))     /* the stay tables' step in the travelling angle */

typedef struct {
    const sim_ndf *d;
    double eta[2];            /* the index of each side's medium: air, glass */
    double gx[PER_PIECE], gw[PER_PIECE]; /* Gauss-Legendre on [0, 1] */
    double air[2][SIM_MS_N];  /* the chance that a ray in side s's medium, travelling at angle k STEP_P from
                               * that side's +z, ends in the air */
} ms_quad;

/* Catmull-Rom in a uniform table of n values at x / step. */
static double table_at(const double *v, int n, double x, double step)
{
    double u = x / step;
    if (u <= 0.0)
        return v[0];
    if (u >= n - 1)
        return v[n - 1];
    int i = (int)u;
    double t = u - i;
    double p0 = v[i > 0 ? i - 1 : 0], p1 = v[i], p2 = v[i + 1], p3 = v[i + 2 < n ? i + 2 : n - 1];
    return p1 + 0.5 * t * (p2 - p0 + t * (2 * p0 - 5 * p1 + 4 * p2 - p3 + t * (3 * (p1 - p2) + p3 - p0)));
}

static double angle_of(double z) { return acos(z > 1.0 ? 1.0 : z < -1.0 ? -1.0 : z); }

/* What an integral is of: light along v = (vx, 0, vz) meeting facets
 * (c = v.m) on side s. albedo: v is the incidence, and the integrand has
 * kinks where the reflected and the refracted light reach the horizon;
 * otherwise (the stay tables) only where facets turn away or totally
 * reflect. */
typedef struct {
    const ms_quad *q;
    int s, albedo;
    double vx, vz, e, ct_tir; /* e = eta_s / eta_other; ct_tir: below this c a facet totally reflects (or 0) */
    double acc[3];
    double *row;              /* the chain's: the next state's weights over both sides' nodes */
} ms_job;

/* z of the light refracted at a facet of tilt cosine ct with c = v.m. */
static double refracted_z(const ms_job *j, double c, double ct)
{
    double k = 1.0 - j->e * j->e * (1.0 - c * c);
    return k > 0.0 ? -j->e * j->vz + (j->e * c - sqrt(k)) * ct : NAN;
}

/* The kink values of c on a ring of tilt cosine ct. */
static int ring_kinks(const ms_job *j, double ct, double *K)
{
    int n = 0;
    K[n++] = 0.0;
    if (j->ct_tir > 0.0)
        K[n++] = j->ct_tir;
    if (!j->albedo)
        return n;
    K[n++] = j->vz / (2.0 * ct); /* reflected o.z = 2 c ct - vz = 0 */
    double lo = j->ct_tir, hi = 1.0, flo = refracted_z(j, lo + 1e-12, ct), fhi = refracted_z(j, hi, ct);
    if (isfinite(flo) && isfinite(fhi) && (flo < 0.0) != (fhi < 0.0)) { /* monotone in c */
        for (int it = 0; it < 50; it++) {
            double mid = 0.5 * (lo + hi), fm = refracted_z(j, mid, ct);
            if ((fm < 0.0) == (flo < 0.0))
                lo = mid, flo = fm;
            else
                hi = mid;
        }
        K[n++] = 0.5 * (lo + hi);
    }
    return n;
}

/* The kink functions on the plane of v (cos psi = cp, +-1), whose zeros in
 * the tilt are where a kink curve is tangent to a ring. */
static double kink_fn(const ms_job *j, int k, double t, double cp)
{
    double st = sin(t), ct = cos(t), c = j->vx * st * cp + j->vz * ct;
    switch (k) {
    case 0: return c;
    case 1: return c - j->ct_tir;
    case 2: return 2.0 * c * ct - j->vz;
    default: return refracted_z(j, c, ct);
    }
}

static int tilt_kinks(const ms_job *j, double *br)
{
    enum { SCAN = 360 };
    int nb = 0, kinds = j->albedo ? 4 : 2;
    double tmax = j->q->d->tilt_max;
    for (int k = 0; k < kinds; k++)
        for (int side = 0; side < 2; side++) {
            double cp = side ? -1.0 : 1.0, t0 = 0.0, f0 = kink_fn(j, k, 0.0, cp);
            for (int i = 1; i <= SCAN && nb < MAX_KINK; i++) {
                double t1 = tmax * i / SCAN, f1 = kink_fn(j, k, t1, cp);
                if (isfinite(f0) && isfinite(f1) && (f0 < 0.0) != (f1 < 0.0)) {
                    double a = t0, b = t1, fa = f0;
                    for (int it = 0; it < 40; it++) {
                        double mid = 0.5 * (a + b), fm = kink_fn(j, k, mid, cp);
                        if (isfinite(fm) && (fm < 0.0) == (fa < 0.0))
                            a = mid, fa = fm;
                        else
                            b = mid;
                    }
                    br[nb++] = 0.5 * (a + b);
                }
                t0 = t1;
                f0 = f1;
            }
        }
    return nb;
}

/* The integrand at one facet, weight w (dw_m and the density in it). */
static void facet(ms_job *j, double w, double st, double ct, double cp);

/* Integrate over the facets facing v: tilt panels split where kink curves
 * touch a ring, each ring's azimuth split at its kinks. */
static void integrate(ms_job *j)
{
    double br[MAX_KINK], th[MAX_TILT], tw[MAX_TILT], K[4], ps[6];
    int nb = tilt_kinks(j, br), nt = sim_ndf_tilt_nodes_kinks(j->q->d, PER_PANEL, br, nb, th, tw, MAX_TILT);
    j->acc[0] = j->acc[1] = j->acc[2] = 0.0;
    for (int r = 0; r < nt; r++) {
        double st = sin(th[r]), ct = cos(th[r]), a = j->vx * st, b = j->vz * ct;
        double wr = tw[r] * sim_ndf_D_tilt_cos(j->q->d, th[r], ct) * st * 2.0; /* psi over [0, pi], twice */
        if (wr == 0.0 || b + fabs(a) <= 0.0)
            continue;
        int nk = ring_kinks(j, ct, K), np = 0;
        ps[np++] = 0.0;
        ps[np++] = M_PI;
        for (int k = 0; k < nk; k++)
            if (fabs(a) > 1e-14) {
                double cp = (K[k] - b) / a;
                if (cp > -1.0 && cp < 1.0)
                    ps[np++] = acos(cp);
            }
        for (int x = 1; x < np; x++) /* sort the few */
            for (int y = x; y > 0 && ps[y] < ps[y - 1]; y--) {
                double tmp = ps[y];
                ps[y] = ps[y - 1];
                ps[y - 1] = tmp;
            }
        for (int p = 0; p + 1 < np; p++) {
            double lo = ps[p], hi = ps[p + 1];
            if (hi - lo < 1e-13 || a * cos(0.5 * (lo + hi)) + b <= 0.0)
                continue;
            for (int g = 0; g < PER_PIECE; g++) {
                double u = j->q->gx[g], psi = lo + (hi - lo) * u * u * (3.0 - 2.0 * u);
                double wg = j->q->gw[g] * (hi - lo) * 6.0 * u * (1.0 - u);
                facet(j, wr * wg, st, ct, cos(psi));
            }
        }
    }
}

static void job_for(ms_job *j, const ms_quad *q, int s, int albedo, double vx, double vz)
{
    *j = (ms_job){.q = q, .s = s, .albedo = albedo, .vx = vx, .vz = vz, .e = q->eta[s] / q->eta[!s]};
    j->ct_tir = j->e > 1.0 ? sqrt(1.0 - 1.0 / (j->e * j->e)) : 0.0;
}

/* The chance that a ray in side s's medium travelling at z (that side's
 * frame) ends on side s. */
static double stay_at(const ms_quad *q, int s, double z)
{
    double a = table_at(q->air[s], SIM_MS_N, angle_of(z), STEP_P);
    return s ? 1.0 - a : a;
}

/* A ray going on from a facet: weight w of the chain's row into side s's
 * state at z, linear between the nodes in angle. */
static void chain_to(ms_job *j, int s, double z, double w)
{
    double u = angle_of(z) / STEP_P;
    int i = (int)u;
    if (i >= SIM_MS_N - 1)
        i = SIM_MS_N - 2;
    double t = u - i;
    j->row[s * SIM_MS_N + i] += w * (1.0 - t);
    j->row[s * SIM_MS_N + i + 1] += w * t;
}

/* A facet of the chain (a ray along -v in side s's medium meets it):
 * acc[0] the facets' projected area, acc[1] the light that leaves into
 * the air from here (Smith's G1 of where it goes: later facets are met
 * at heights the first one's correlation no longer tells), row the light
 * that meets another. The albedo: acc[0] the light that leaves after the
 * first facet (G2 / G1: correlated with the incidence as the single
 * scattering is), acc[1] the masked light that ends on the side, acc[2]
 * across. */
static void facet(ms_job *j, double w, double st, double ct, double cp)
{
    double mx = st * cp, c = j->vx * mx + j->vz * ct;
    if (c <= 0.0)
        return;
    const ms_quad *q = j->q;
    int s = j->s;
    double F = sim_fresnel(c, q->eta[s], q->eta[!s]);
    double oz = 2.0 * c * ct - j->vz; /* reflection o = 2 c m - v, in this medium */
    double tz = F < 1.0 ? refracted_z(j, c, ct) : NAN; /* refraction, into the other (frame turned over) */
    if (!j->albedo) {
        double wc = w * c, er = oz > 0.0 ? sim_ndf_g1(q->d, oz) : 0.0;
        j->acc[0] += wc;
        j->acc[1] += wc * F * er * (s == 0);
        chain_to(j, s, oz, wc * F * (1.0 - er));
        if (isfinite(tz)) {
            double et = tz < 0.0 ? sim_ndf_g1(q->d, -tz) : 0.0;
            j->acc[1] += wc * (1.0 - F) * et * (s == 1);
            chain_to(j, !s, -tz, wc * (1.0 - F) * (1.0 - et));
        }
        return;
    }
    double ci = j->vz, g1i = sim_ndf_g1(q->d, ci), wv = w * c / ci; /* times g1i / g1i */
    double g = oz > 0.0 ? sim_ndf_g2(q->d, g1i, sim_ndf_g1(q->d, oz), 1) : 0.0, p = stay_at(q, s, oz);
    j->acc[0] += wv * F * g;
    j->acc[1] += wv * F * (g1i - g) * p;
    j->acc[2] += wv * F * (g1i - g) * (1.0 - p);
    if (!isfinite(tz))
        return;
    g = tz < 0.0 ? sim_ndf_g2(q->d, g1i, sim_ndf_g1(q->d, -tz), 0) : 0.0;
    p = stay_at(q, !s, -tz);
    j->acc[0] += wv * (1.0 - F) * g;
    j->acc[2] += wv * (1.0 - F) * (g1i - g) * p;
    j->acc[1] += wv * (1.0 - F) * (g1i - g) * (1.0 - p);
}

/* The chain of facets after the first: x = b + M x over both sides'
 * states (x the chance of ending in the air), M each state's share that
 * meets another facet, solved once. -1 when the matrix is singular (a
 * chain that never leaves: never for a density with shadowing). */
static int chain_solve(ms_quad *q)
{
    enum { S = 2 * SIM_MS_N };
    double A[S * S], b[S];
    int piv[S];
    for (int s = 0; s < 2; s++)
        for (int k = 0; k < SIM_MS_N; k++) {
            int r = s * SIM_MS_N + k;
            double *row = A + (size_t)r * S, a = k * STEP_P;
            for (int x = 0; x < S; x++)
                row[x] = 0.0;
            ms_job j;
            job_for(&j, q, s, 0, -sin(a), -cos(a));
            j.row = row;
            integrate(&j);
            double norm = j.acc[0] > 0.0 ? 1.0 / j.acc[0] : 0.0;
            for (int x = 0; x < S; x++)
                row[x] = -row[x] * norm;
            row[r] += 1.0;
            b[r] = j.acc[1] * norm;
            if (!(j.acc[0] > 0.0)) /* no facet faces it (beyond the density's tilts): it goes on as it is */
                b[r] = s == 0 ? 1.0 : 0.0, row[r] = 1.0;
        }
    if (sim_lu_factor(A, S, piv))
        return -1;
    sim_lu_solve(A, S, piv, b, 1);
    for (int s = 0; s < 2; s++)
        for (int k = 0; k < SIM_MS_N; k++)
            q->air[s][k] = fmin(1.0, fmax(0.0, b[s * SIM_MS_N + k]));
    return 0;
}

/* From side s at polar angle th: the single-scattering albedo *E, and of
 * the masked light the shares that end on the side (*mr) and across (*mt). */
static void albedo_of(const ms_quad *q, int s, double th, double *E, double *mr, double *mt)
{
    ms_job j;
    job_for(&j, q, s, 1, sin(th), cos(th));
    integrate(&j);
    *E = j.acc[0];
    *mr = j.acc[1];
    *mt = j.acc[2];
}

/* 2 pi int f mu dmu over a table in theta (trapezoid: the weight vanishes
 * at both ends). */
static double hemisphere(const double *f)
{
    double sum = 0.0;
    for (int k = 1; k < SIM_MS_N - 1; k++)
        sum += f[k] * sin(k * STEP) * cos(k * STEP);
    return 2.0 * M_PI * sum * STEP;
}

/* The table's polar angle k: grazing itself (G1 = 0) is 0.1 deg inside. */
static double node_angle(int k) { return k == SIM_MS_N - 1 ? M_PI / 2.0 - 0.1 * M_PI / 180.0 : k * STEP; }

int sim_ms_init(sim_ms *m, const sim_ndf *d, double n, char *err, size_t errlen)
{
    if (!d->shadowing) {
        snprintf(err, errlen, "multiple scattering needs shadowing: without masking no light is lost to give back");
        return -1;
    }
    if (!(n > 1.0 && n <= 5.0)) {
        snprintf(err, errlen, "multiple scattering: n %g not in (1, 5]", n);
        return -1;
    }
    ms_quad q, *qp = &q;
    qp->d = d;
    qp->eta[0] = 1.0;
    qp->eta[1] = n;
    sim_gl(PER_PIECE, 0.0, 1.0, qp->gx, qp->gw);
    if (chain_solve(qp)) {
        snprintf(err, errlen, "multiple scattering: the chain of facets has no solution (singular)");
        return -1;
    }
    m->n = n;
    for (int s = 0; s < 2; s++)
        for (int k = 0; k < SIM_MS_N; k++) {
            double E, mr, mt;
            albedo_of(qp, s, node_angle(k), &E, &mr, &mt);
            double lost = E < 1.0 ? 1.0 - E : 0.0, x = mr + mt > 0.0 ? mt / (mr + mt) : 0.0;
            m->E[s][k] = E;
            m->T[s][k] = lost * x;
            m->R[s][k] = lost - m->T[s][k];
        }
    /* the n^2 rule, 2 pi int Ta mu = n^2 2 pi int Tg mu, met by the glass's share: the air's (nearly all
     * of its loss crosses) is the surer (GGX 0.6: the glass's estimate is 1.8 times the air's, too much
     * crossing at oblique incidence, where the third and later facets keep the light in the glass) */
    double ka = hemisphere(m->T[0]), kg = n * n * hemisphere(m->T[1]);
    double sc = ka > 0.0 && kg > 0.0 ? ka / kg : 1.0;
    for (int k = 0; k < SIM_MS_N; k++) {
        double lost = m->R[1][k] + m->T[1][k], t = m->T[1][k] * sc;
        m->T[1][k] = t < lost ? t : lost;
        m->R[1][k] = lost - m->T[1][k];
    }
    m->K[0] = hemisphere(m->R[0]);
    m->K[1] = hemisphere(m->R[1]);
    m->J = hemisphere(m->T[0]);
    return 0;
}

static double share(const double *v, double mu) { return fmax(0.0, table_at(v, SIM_MS_N, angle_of(mu), STEP)); }

double sim_ms_albedo(const sim_ms *m, int from_glass, double mu) { return share(m->E[!!from_glass], mu); }

double sim_ms_share(const sim_ms *m, int from_glass, int crossing, double mu)
{
    return share(crossing ? m->T[!!from_glass] : m->R[!!from_glass], mu);
}

double sim_ms_bsdf(const sim_ms *m, int from_glass, double mu_i, int to_glass, double mu_o)
{
    int a = !!from_glass, b = !!to_glass;
    if (mu_i <= 0.0 || mu_o <= 0.0)
        return 0.0;
    if (a == b)
        return m->K[a] > 0.0 ? share(m->R[a], mu_i) * share(m->R[a], mu_o) / m->K[a] : 0.0;
    if (!(m->J > 0.0))
        return 0.0;
    double f = share(m->T[a], mu_i) * share(m->T[b], mu_o) / m->J;
    return b ? m->n * m->n * f : f;
}
