/* ms.c - the multiply scattered part of the rough boundary: the chain of
 * facets after the first (see ms.h).
 *
 * Every integral here is over facet normals m = (sin t cos psi, sin t sin
 * psi, cos t) on the density's own tilt nodes, split where a kink curve
 * touches a ring, and Gauss-Legendre in psi over [0, pi] between each
 * ring's kinks (the directions meeting the facets lie in the xz plane:
 * the integrand is even in psi). A side's frame has its medium above (+z);
 * the glass's is the air's turned over about x (y and z change sign), with
 * the same density of facets, and azimuths measured from +x keep their
 * cosine. */
#define _DEFAULT_SOURCE /* lgamma_r: the tables are made on several threads */
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fresnel.h"
#include "lu.h"
#include "ms.h"
#include "quad.h"

#define PER_PANEL 3 /* tilt nodes per panel of the density (its own, and split at the kinks): 2 left the plate's
                     * energy 0.4 % off, 4 the same as 3 */
#define PER_PIECE 6 /* azimuth nodes per piece of a ring between kinks */
#define MAX_TILT 512
#define MAX_KINK 16
#define NO (2 * SIM_MS_N)  /* exits: side by polar node */
#define NS (2 * SIM_MS_NP) /* the chain's rays: side by travel angle (from that side's +z) */
#define DTH (M_PI / 2.0 / SIM_MS_N)
#define DAL (M_PI / (SIM_MS_NP - 1))

#define SCAN 360 /* tilts a kink curve's tangency is looked for between */
#define NPHI 24  /* azimuths of the chain's exits over [0, pi]: 1.5 per mode (32 and 48 the same) */

typedef struct {
    const sim_ndf *d;
    double eta[2];                       /* the index of each side's medium: air, glass */
    double gx[PER_PIECE], gw[PER_PIECE]; /* Gauss-Legendre on [0, 1] */
    double scan_t[SCAN + 1], scan_s[SCAN + 1], scan_c[SCAN + 1]; /* over [0, tilt_max], sin, cos */
    double ex_c[NPHI], ex_s[NPHI];       /* the exits' azimuths: cos, sin */
    double ex_m[SIM_MS_MODES][NPHI];     /* cos(m phi) there */
    double ex_st[SIM_MS_N], ex_ct[SIM_MS_N], ex_g[SIM_MS_N]; /* the exit nodes: sin, cos, G1 */
} ms_quad;

static double angle_of(double z) { return acos(z > 1.0 ? 1.0 : z < -1.0 ? -1.0 : z); }

/* Linear hats on nodes x0 + k step (k < n), flat past the ends: x's lower
 * node, *t the upper one's weight. */
static int hat(double x, double x0, double step, int n, double *t)
{
    double u = (x - x0) / step;
    if (!(u > 0.0)) {
        *t = 0.0;
        return 0;
    }
    if (u >= n - 1) {
        *t = 1.0;
        return n - 2;
    }
    int i = (int)u;
    *t = u - i;
    return i;
}

static double node_th(int k) { return (k + 0.5) * DTH; }

/* What an integral is of: light along -v, v = (vx, 0, vz), meeting facets
 * (c = v.m) on side s. albedo: v is the incidence, and the integrand has
 * kinks where the reflected and the refracted light reach the horizon;
 * otherwise (a ray of the chain, which leaves by G1 of its new direction,
 * smooth at the horizon) only where facets turn away or totally reflect. */
typedef struct {
    const ms_quad *q;
    int s, albedo;
    double vx, vz, e, ct_tir; /* e = eta_s / eta_other; ct_tir: below this c a facet totally reflects (or 0) */
    double g1i;               /* albedo: G1 of the incidence */
    double lv, lg_lv;         /* a ray of the chain going down into its side's surface: Lambda of its reverse
                               * (see escape), and ln Gamma(1 + lv + 1e-6); lv -1 otherwise */
    double acc[3];            /* albedo: the light that leaves after the first facet (E), the masked light,
                               * E's part that crosses; the chain: the facets' visible area, the light that
                               * leaves */
    double (*next)[SIM_MS_MODES]; /* per ray of the chain (NS), per mode: the weights into it */
} ms_job;

/* The refracted light at a facet with c = v.m is -e v + b m: b, or NAN
 * where the facet totally reflects. */
static double refracted_b(const ms_job *j, double c)
{
    double k = 1.0 - j->e * j->e * (1.0 - c * c);
    return k > 0.0 ? j->e * c - sqrt(k) : NAN;
}

/* z of the light refracted at a facet of tilt cosine ct with c = v.m. */
static double refracted_z(const ms_job *j, double c, double ct) { return -j->e * j->vz + refracted_b(j, c) * ct; }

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
        for (int it = 0; it < 36; it++) { /* to 1.5e-11 in c */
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
static double kink_at(const ms_job *j, int k, double st, double ct, double cp)
{
    double c = j->vx * st * cp + j->vz * ct;
    switch (k) {
    case 0: return c;
    case 1: return c - j->ct_tir;
    case 2: return 2.0 * c * ct - j->vz;
    default: return refracted_z(j, c, ct);
    }
}

static double kink_fn(const ms_job *j, int k, double t, double cp) { return kink_at(j, k, sin(t), cos(t), cp); }

static int tilt_kinks(const ms_job *j, double *br)
{
    const ms_quad *q = j->q;
    int nb = 0, kinds = j->albedo ? 4 : 2;
    for (int k = 0; k < kinds; k++)
        for (int side = 0; side < 2 && !(k == 1 && j->ct_tir <= 0.0); side++) { /* no total reflection: k 0's */
            double cp = side ? -1.0 : 1.0, t0 = 0.0, f0 = kink_at(j, k, 0.0, 1.0, cp);
            for (int i = 1; i <= SCAN && nb < MAX_KINK; i++) {
                double t1 = q->scan_t[i], f1 = kink_at(j, k, q->scan_s[i], q->scan_c[i], cp);
                if (isfinite(f0) && isfinite(f1) && (f0 < 0.0) != (f1 < 0.0)) {
                    double a = t0, b = t1, fa = f0;
                    for (int it = 0; it < 24; it++) { /* a scan step (<= 0.0044 rad) to 3e-10 */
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
static void facet(ms_job *j, double w, double st, double ct, double cp, double sp);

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
        for (int k = 0; k < nk && fabs(a) > 1e-14; k++) {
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
                double cp = cos(psi);
                facet(j, wr * wg, st, ct, cp, sqrt(fmax(0.0, 1.0 - cp * cp))); /* psi in [0, pi] */
            }
        }
    }
}

static void job_for(ms_job *j, const ms_quad *q, int s, int albedo, double vx, double vz)
{
    *j = (ms_job){.q = q, .s = s, .albedo = albedo, .vx = vx, .vz = vz, .e = q->eta[s] / q->eta[!s], .lv = -1.0};
    j->ct_tir = j->e > 1.0 ? sqrt(1.0 - 1.0 / (j->e * j->e)) : 0.0;
    if (!albedo && vz > 0.0) {
        double g = sim_ndf_g1(q->d, vz);
        int sg;
        j->lv = g > 0.0 ? fmax(1.0 / g - 1.0, 1e-6) : -1.0; /* the limit lv -> 0 to an error of order lv; the
                                                              * difference in escape keeps 10 digits */
        j->lg_lv = j->lv > 0.0 ? lgamma_r(1.0 + j->lv, &sg) : 0.0;
    }
}

/* The chance that light leaving the chain's next facet toward o gets out
 * (g1 = G1(o)), to the ray's own side or through to the other. Smith's
 * heights: a ray starting at height u (the height's CDF, uniform over a
 * ray's starting points) that goes up and is masked meets its facet at a
 * height uniform again, where the mean G1 is right; one going down (its
 * reverse's Lambda lv) meets it below, at x with density
 * (1 + lv)(1 - x^lv) / lv, whence the light gets out to its side with
 * E[x^Lo] = g1 (1 + lv) / (1 + lv + Lo) and to the other side (whose
 * heights are 1 - x) with E[(1 - x)^Lo] = (1 + lv) / lv (g1 - B(1 + lv,
 * 1 + Lo)). Measured against the
 * walk: the mean G1 alone left the lobe from the glass at normal
 * incidence 10 % low at normal exit and twice the walk's at 85 deg. */
static double escape(const ms_job *j, double g1, int same_side)
{
    if (j->lv < 0.0 || g1 <= 0.0 || g1 >= 1.0)
        return g1;
    double lo = 1.0 / g1 - 1.0, lv = j->lv;
    if (same_side)
        return g1 * (1.0 + lv) / (1.0 + lv + lo);
    int s2, s3;
    double B = exp(j->lg_lv + lgamma_r(1.0 + lo, &s2) - lgamma_r(2.0 + lv + lo, &s3));
    return fmin(1.0, (1.0 + lv) / lv * (g1 - B));
}


/* cos of the azimuth of (x, y) from +x (0 for a vertical direction). */
static double cos_az(double x, double y)
{
    double r = hypot(x, y);
    return r > 1e-12 ? x / r : 0.0;
}

/* Weight w of light going on from a facet along o (unit, side's frame)
 * into the chain's rays, per mode. */
static void go(ms_job *j, int side, double ox, double oy, double oz, double w)
{
    double t, c = cos_az(ox, oy), cm[SIM_MS_MODES];
    int i = hat(angle_of(oz), 0.0, DAL, SIM_MS_NP, &t) + side * SIM_MS_NP;
    cm[0] = 1.0;
    cm[1] = c;
    for (int m = 2; m < SIM_MS_MODES; m++)
        cm[m] = 2.0 * c * cm[m - 1] - cm[m - 2];
    double *lo = j->next[i], *hi = j->next[i + 1], wl = w * (1.0 - t), wh = w * t;
    for (int m = 0; m < SIM_MS_MODES; m++) {
        lo[m] += wl * cm[m];
        hi[m] += wh * cm[m];
    }
}

/* One facet m, weight w (dw_m and the density in it), met by light along
 * -v: reflection o = 2 c m - v stays in this medium; refraction
 * o = -e v + (e c - cos_t) m goes into the other, whose frame is this one
 * turned over. */
static void facet(ms_job *j, double w, double st, double ct, double cp, double sp)
{
    double mx = st * cp, my = st * sp, c = j->vx * mx + j->vz * ct;
    if (c <= 0.0)
        return;
    const ms_quad *q = j->q;
    int s = j->s;
    double F = sim_fresnel(c, q->eta[s], q->eta[!s]);
    double ox = 2.0 * c * mx - j->vx, oy = 2.0 * c * my, oz = 2.0 * c * ct - j->vz;
    double b = F < 1.0 ? refracted_b(j, c) : NAN;
    double tx = -j->e * j->vx + b * mx, ty = b * my, tz = -j->e * j->vz + b * ct; /* NAN where none */
    if (j->albedo) { /* the first facet: leaving as single scattering does (G2 / G1), else masked */
        double g1i = j->g1i, wv = w * c / j->vz * g1i; /* the visible normals of the incidence */
        double er = oz > 0.0 ? sim_ndf_g2(q->d, g1i, sim_ndf_g1(q->d, oz), 1) / g1i : 0.0;
        j->acc[0] += wv * F * er;
        j->acc[1] += wv * F * (1.0 - er);
        go(j, s, ox, oy, oz, wv * F * (1.0 - er));
        if (isfinite(tz)) {
            double et = tz < 0.0 ? sim_ndf_g2(q->d, g1i, sim_ndf_g1(q->d, -tz), 0) / g1i : 0.0;
            j->acc[0] += wv * (1.0 - F) * et;
            j->acc[2] += wv * (1.0 - F) * et;
            j->acc[1] += wv * (1.0 - F) * (1.0 - et);
            go(j, !s, tx, -ty, -tz, wv * (1.0 - F) * (1.0 - et));
        }
        return;
    }
    double wc = w * c, er = oz > 0.0 ? escape(j, sim_ndf_g1(q->d, oz), 1) : 0.0;
    j->acc[0] += wc;
    j->acc[1] += wc * F * er;
    go(j, s, ox, oy, oz, wc * F * (1.0 - er));
    if (isfinite(tz)) {
        double et = tz < 0.0 ? escape(j, sim_ndf_g1(q->d, -tz), 0) : 0.0;
        j->acc[1] += wc * (1.0 - F) * et;
        go(j, !s, tx, -ty, -tz, wc * (1.0 - F) * (1.0 - et));
    }
}

/* The density per solid angle of the directions light along -v (side s's
 * frame) leaves a facet in, toward o (unit; o.z > 0 this side, < 0 the
 * other side in this frame): the visible normals of v times Fresnel and
 * the Jacobian of the facet's reflection or refraction (Walter's BSDF with
 * |v.z| |o.z|, without the G terms), over the visible area A. */
static double leave_density(const ms_quad *q, int s, sim_vec v, sim_vec o, double A)
{
    double ei = q->eta[s], eo = o.z > 0.0 ? ei : q->eta[!s];
    if (o.z > 0.0) {
        sim_vec h = sim_add(v, o);
        double l = sim_norm(h);
        if (l < 1e-12 || h.z <= 0.0)
            return 0.0;
        h = sim_scale(h, 1.0 / l);
        double c = sim_dot(v, h), D = sim_ndf_D(q->d, h.z);
        return c > 0.0 && D > 0.0 ? sim_fresnel(c, ei, q->eta[!s]) * D / (4.0 * A) : 0.0;
    }
    sim_vec h;
    if (!sim_refraction_half(v, ei, o, eo, &h))
        return 0.0;
    double vh = sim_dot(v, h), oh = sim_dot(o, h);
    if (vh <= 0.0 || oh >= 0.0)
        return 0.0;
    double F = sim_fresnel(vh, ei, eo), D = sim_ndf_D(q->d, h.z);
    if (F >= 1.0 || D <= 0.0)
        return 0.0;
    double den = ei * vh + eo * oh;
    return vh * -oh * eo * eo * (1.0 - F) * D / (den * den * A);
}

/* What the tables are made in (on the heap): the chain's system and its
 * exits per mode, and the first facet's integrals per incidence node. */
typedef struct {
    double A[SIM_MS_MODES][NS * NS];
    double Y[SIM_MS_MODES][NS * NO];
    double K[SIM_MS_MODES][2 * SIM_MS_N][2 * SIM_MS_N];
    double c[NO][SIM_MS_MODES][NS]; /* incidence node (side by node): its masked light into the chain's rays */
    double acc[NO][3];              /* and its ms_job.acc */
    double wk[SIM_MS_N];            /* the exit nodes' shares of d mu */
    int singular[SIM_MS_MODES];
} ms_work;

/* The chain: Y_m = M_m Y_m + B_m over its rays, M_m the light a ray
 * passes to the next (mode m: times the cosine of the turn in azimuth,
 * which composes), B_m the modes of what it sends out, per solid angle at
 * each exit node: in closed form (leave_density times the escape), so
 * that the exits are smooth in angle, scaled to the facet quadrature's own
 * share that leaves (the chain then keeps all the light). Ray r's rows of
 * A (M_m, to become 1 - M_m) and Y (B_m, solved in place by chain_solve). */
static void chain_ray(const ms_quad *q, const double *wk, ms_work *wm, int r)
{
    static const int S = NS;
    double(*A)[NS * NS] = wm->A, (*Y)[NS * NO] = wm->Y;
    int s = r / SIM_MS_NP, k = r % SIM_MS_NP;
    double a = k * DAL;
    ms_job j;
    double next[NS][SIM_MS_MODES] = {{0.0}};
    job_for(&j, q, s, 0, -sin(a), -cos(a));
    j.next = next;
    integrate(&j);
    for (int m = 0; m < SIM_MS_MODES; m++)
        for (int x = 0; x < S; x++)
            A[m][(size_t)r * S + x] = next[x][m];
    double *y0 = Y[0] + (size_t)r * NO;
    if (!(j.acc[0] > 0.0)) { /* no facet faces it (it goes up, steeper than the facets turn): it leaves as it
                              * goes, along its own azimuth (modes above 0: twice mode 0's, but straight up,
                              * where it has none) */
        double t;
        int i = hat(a, node_th(0), DTH, SIM_MS_N, &t) + s * SIM_MS_N;
        y0[i] = (1.0 - t) / (2.0 * M_PI * wk[i % SIM_MS_N]);
        y0[i + 1] = t / (2.0 * M_PI * wk[(i + 1) % SIM_MS_N]);
        for (int m = 1; m < SIM_MS_MODES && a > 0.0; m++) {
            Y[m][(size_t)r * NO + i] = 2.0 * y0[i];
            Y[m][(size_t)r * NO + i + 1] = 2.0 * y0[i + 1];
        }
        return;
    }
    sim_vec v = sim_v(j.vx, 0.0, j.vz);
    double out = 0.0;
    for (int side = 0; side < 2; side++)
        for (int ko = 0; ko < SIM_MS_N; ko++) {
            double st = q->ex_st[ko], ct = q->ex_ct[ko], g = escape(&j, q->ex_g[ko], side == s);
            double pm[SIM_MS_MODES] = {0.0};
            for (int f = 0; f < NPHI && g > 0.0; f++) {
                double cp = q->ex_c[f], sp = q->ex_s[f];
                sim_vec o = side == s ? sim_v(st * cp, st * sp, ct) : sim_v(st * cp, -st * sp, -ct);
                double pd = leave_density(q, s, v, o, j.acc[0]) * g;
                if (pd != 0.0)
                    for (int m = 0; m < SIM_MS_MODES; m++)
                        pm[m] += pd * q->ex_m[m][f];
            }
            for (int m = 0; m < SIM_MS_MODES; m++)
                Y[m][(size_t)r * NO + side * SIM_MS_N + ko] = (m ? 2.0 : 1.0) * pm[m] / NPHI;
            out += 2.0 * M_PI * wk[ko] * pm[0] / NPHI;
        }
    double sc = out > 0.0 ? j.acc[1] / j.acc[0] / out : 0.0;
    for (int m = 0; m < SIM_MS_MODES; m++) {
        for (int x = 0; x < NO; x++)
            Y[m][(size_t)r * NO + x] *= sc;
        for (int x = 0; x < S; x++)
            A[m][(size_t)r * S + x] /= -j.acc[0];
    }
}

/* Incidence node x (side by polar node): the first facet's integrals,
 * its albedo and where the light it masks goes into the chain. */
static void first_facet(const ms_quad *q, ms_work *wm, int x)
{
    int s = x / SIM_MS_N;
    double th = node_th(x % SIM_MS_N);
    ms_job j;
    job_for(&j, q, s, 1, sin(th), cos(th));
    j.g1i = sim_ndf_g1(q->d, cos(th));
    double next[NS][SIM_MS_MODES] = {{0.0}};
    j.next = next;
    if (j.g1i > 0.0)
        integrate(&j);
    for (int mode = 0; mode < SIM_MS_MODES; mode++)
        for (int r = 0; r < NS; r++)
            wm->c[x][mode][r] = next[r][mode];
    memcpy(wm->acc[x], j.acc, sizeof j.acc);
}

/* Mode m: the chain's system solved for its exits (wm->Y[m] in place;
 * wm->singular[m] when it has no solution), then each incidence's lobe
 * (m->F[m], before the balance). */
static void chain_solve(sim_ms *ms, ms_work *wm, int m)
{
    static const int S = NS;
    int piv[NS];
    double *A = wm->A[m], *Y = wm->Y[m];
    for (int r = 0; r < S; r++)
        A[(size_t)r * S + r] += 1.0;
    wm->singular[m] = sim_lu_factor(A, S, piv) != 0;
    if (wm->singular[m])
        return;
    sim_lu_solve(A, S, piv, Y, NO);
    for (int x = 0; x < NO; x++) {
        int s = x / SIM_MS_N, k = x % SIM_MS_N;
        double E = fmin(1.0, wm->acc[x][0]), scale = wm->acc[x][1] > 0.0 ? (1.0 - E) / wm->acc[x][1] : 0.0;
        double h[NO] = {0.0};
        for (int r = 0; r < S; r++) {
            double cr = wm->c[x][m][r];
            if (cr != 0.0)
                for (int o = 0; o < NO; o++)
                    h[o] += cr * Y[(size_t)r * NO + o];
        }
        for (int o = 0; o < NO; o++) /* per solid angle over mu_o */
            ms->F[m][s][o / SIM_MS_N][k][o % SIM_MS_N] = scale * h[o] / cos(node_th(o % SIM_MS_N));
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
        int k = hat(th, node_th(0), DTH, SIM_MS_N, &t);
        wk[k] += w * (1.0 - t);
        wk[k + 1] += w * t;
    }
}

enum { NCHK = 2 * SIM_MS_MODES }; /* azimuths over [0, pi] a lobe's sign is checked on */

/* A narrow lobe that leans hard (Beckmann 0.3 at 75 deg) cut at
 * SIM_MS_MODES rings negative backward (Gibbs), and a point's value cut at
 * 0 there makes light (0.3 % of the plate's at 12 modes): the modes are
 * damped toward Fejer's means, by (1 - t m / SIM_MS_MODES), with the least
 * t that leaves the lobe nowhere negative (Fejer's own, t = 1, keeps a
 * positive lobe positive; scaling the modes alike instead flattened the
 * lean: Beckmann 0.3's R 60 11 % of peak off the walk, 0.6 % so). The
 * damped lobe is a(phi) - t b(phi): t's bounds in closed form. Pair and
 * reverse differ by a positive factor and get the same t (reciprocity
 * kept); mode 0, the energy, stays. Where even t = 1 leaves it negative
 * (a lobe the chain made so) its damped modes are scaled alike too. */
static void positive(sim_ms *m, int a, int b, int i, int o, const double (*cs)[SIM_MS_MODES])
{
    double f[SIM_MS_MODES], lo = 0.0, hi = INFINITY, least = INFINITY;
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
        least = fmin(least, va - vb);
        if (vb < 0.0)
            lo = fmax(lo, va / vb);
        else if (vb > 0.0)
            hi = fmin(hi, va / vb);
        else if (va < 0.0)
            lo = INFINITY;
    }
    if (lo == 0.0)
        return;
    double t = lo <= hi && lo <= 1.0 ? lo : 1.0, lam = 1.0;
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
        for (int i = w->t; i < NO + NS; i += w->step) {
            if (i < NO)
                first_facet(w->q, w->wm, i);
            else
                chain_ray(w->q, w->wm->wk, w->wm, i - NO);
        }
    else
        for (int m = w->t; m < SIM_MS_MODES; m += w->step)
            chain_solve(w->ms, w->wm, m);
    return NULL;
}

static void ms_phase(ms_thread *jobs, int nt)
{
    pthread_t tid[SIM_MS_THREADS];
    int started[SIM_MS_THREADS] = {0};
    for (int t = 1; t < nt; t++)
        started[t] = pthread_create(&tid[t], NULL, ms_worker, &jobs[t]) == 0;
    ms_worker(&jobs[0]);
    for (int t = 1; t < nt; t++)
        if (started[t])
            pthread_join(tid[t], NULL);
        else
            ms_worker(&jobs[t]);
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
    ms_quad q = {.d = d, .eta = {1.0, n}};
    sim_gl(PER_PIECE, 0.0, 1.0, q.gx, q.gw);
    for (int i = 0; i <= SCAN; i++) {
        q.scan_t[i] = d->tilt_max * i / SCAN;
        q.scan_s[i] = sin(q.scan_t[i]);
        q.scan_c[i] = cos(q.scan_t[i]);
    }
    for (int f = 0; f < NPHI; f++) {
        q.ex_c[f] = cos(M_PI * (f + 0.5) / NPHI);
        q.ex_s[f] = sin(M_PI * (f + 0.5) / NPHI);
        for (int mode = 0; mode < SIM_MS_MODES; mode++)
            q.ex_m[mode][f] = cos(mode * M_PI * (f + 0.5) / NPHI);
    }
    for (int k = 0; k < SIM_MS_N; k++) {
        q.ex_st[k] = sin(node_th(k));
        q.ex_ct[k] = cos(node_th(k));
        q.ex_g[k] = sim_ndf_g1(d, q.ex_ct[k]);
    }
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
        ms_phase(jobs, nt);
    }
    for (int mode = 0; mode < SIM_MS_MODES; mode++)
        if (wm->singular[mode]) {
            snprintf(err, errlen, "multiple scattering: the chain of facets has no solution (singular)");
            free(wm);
            return -1;
        }
    for (int x = 0; x < NO; x++) {
        m->E[x / SIM_MS_N][x % SIM_MS_N] = fmin(1.0, wm->acc[x][0]);
        m->ET[x / SIM_MS_N][x % SIM_MS_N] = fmin(m->E[x / SIM_MS_N][x % SIM_MS_N], wm->acc[x][2]);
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
    int i = hat(th, node_th(0), DTH, SIM_MS_N, &t);
    double t2 = t * t, t3 = t2 * t;
    double c[4] = {-0.5 * t3 + t2 - 0.5 * t, 1.5 * t3 - 2.5 * t2 + 1.0, -1.5 * t3 + 2.0 * t2 + 0.5 * t, 0.5 * t3 - 0.5 * t2};
    for (int k = 0; k < 4; k++) {
        int x = i - 1 + k;
        idx[k] = x < 0 ? 0 : x > SIM_MS_N - 1 ? SIM_MS_N - 1 : x;
        w[k] = c[k];
    }
}

void sim_ms_node_at(double th, sim_ms_node *x)
{
    cubic_weights(th, x->i, x->w);
    x->o = hat(th, node_th(0), DTH, SIM_MS_N, &x->t);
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
    sim_ms_node_at(angle_of(mu_i), &a);
    sim_ms_node_at(angle_of(mu_o), &b);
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
    sim_ms_node_at(angle_of(fabs(wi.z)), &x);
    sim_ms_node_at(angle_of(fabs(wo.z)), &y);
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
    cubic_weights(angle_of(mu), idx, w);
    for (int k = 0; k < 4; k++)
        v += w[k] * t[idx[k]];
    return v;
}

double sim_ms_albedo(const sim_ms *m, int from_glass, double mu) { return cubic_at(m->E[!!from_glass], mu); }

double sim_ms_albedo_crossing(const sim_ms *m, int from_glass, double mu)
{
    return cubic_at(m->ET[!!from_glass], mu);
}

double sim_ms_energy(const sim_ms *m, int from_glass, int to_glass, double mu)
{
    double sum = 0.0;
    sim_ms_node in, out = {.t = 0.0};
    sim_ms_node_at(angle_of(mu), &in);
    for (int k = 0; k < SIM_MS_N; k++) {
        out.o = k < SIM_MS_N - 1 ? k : k - 1; /* node k itself */
        out.t = k < SIM_MS_N - 1 ? 0.0 : 1.0;
        sum += 2.0 * M_PI * m->wmu[k] * sim_ms_mode_at(m, 0, from_glass, &in, to_glass, &out);
    }
    return sum;
}
