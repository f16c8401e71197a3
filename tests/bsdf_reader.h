/* bsdf_reader.h - a reader of the exported BSDF tables written from the
 * formats' documentation (Zemax tabular BSDF, libbsdf's SSDD 0.2), working
 * the way an optical-design program does: it parses the text, keeps one
 * block per incidence on the file's own (radial, azimuth) grid, interpolates
 * linearly in those coordinates (and between incidence blocks when asked for
 * an incidence between nodes) and integrates BSDF |cos theta_o| over the
 * outgoing hemisphere with its own quadrature. It knows nothing of the
 * exporter's grids or of the model. */
#ifndef BSDF_READER_H
#define BSDF_READER_H

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "quad.h"

#define BR_DEG (M_PI / 180.0)

typedef struct {
    int btdf;          /* ScatterType BTDF / DATA_TYPE btdf */
    int ni, nr, na;    /* incidence blocks, radial and azimuth nodes */
    double *inc;       /* true incidence, deg (SSDD PARAM0; NAN in Zemax, which does not say) */
    double *spec;      /* polar angle of the specular direction, deg */
    double *tis;       /* the file's TIS line per block (Zemax), NAN in SSDD */
    double *rad, *az;  /* deg */
    double *v;         /* BSDF, index (i * na + a) * nr + r */
} br_table;

static inline void br_free(br_table *t)
{
    free(t->inc);
    free(t->spec);
    free(t->tis);
    free(t->rad);
    free(t->az);
    free(t->v);
    memset(t, 0, sizeof *t);
}

/* Skip blanks and '#' comment lines. */
static inline const char *br_skip(const char *p)
{
    for (;;) {
        while (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r')
            p++;
        if (*p != '#')
            return p;
        while (*p && *p != '\n')
            p++;
    }
}

/* n numbers from *p into v; 0, or -1 when one is missing. */
static inline int br_numbers(const char **p, double *v, int n)
{
    for (int k = 0; k < n; k++) {
        char *end;
        const char *at = br_skip(*p);
        v[k] = strtod(at, &end);
        if (end == at)
            return -1;
        *p = end;
    }
    return 0;
}

/* The numbers after key on its line (an SSDD list); count, or -1. */
static inline int br_line_list(const char *meta, const char *key, double **v)
{
    const char *at = strstr(meta, key);
    if (!at)
        return -1;
    at += strlen(key);
    int n = 0, cap = 64;
    if (!(*v = malloc(sizeof(double) * cap)))
        return -1;
    for (;;) {
        while (*at == ' ' || *at == '\t')
            at++;
        char *end;
        double x = strtod(at, &end);
        if (end == at)
            break;
        if (n == cap) {
            double *w = realloc(*v, sizeof(double) * (cap *= 2));
            if (!w)
                return -1;
            *v = w;
        }
        (*v)[n++] = x;
        at = end;
    }
    return n;
}

static inline double *br_nan_list(int n)
{
    double *v = malloc(sizeof(double) * n);
    for (int k = 0; v && k < n; k++)
        v[k] = NAN;
    return v;
}

/* "Key count" then count numbers. */
static inline int br_zemax_list(const char *text, const char *key, double **v)
{
    const char *at = strstr(text, key);
    if (!at)
        return -1;
    at += strlen(key);
    int n = (int)strtol(at, (char **)&at, 10);
    if (n <= 0)
        return -1;
    *v = malloc(sizeof(double) * n);
    return !*v || br_numbers(&at, *v, n) ? -1 : n;
}

/* A Zemax tabular BSDF file: header lists, then per AngleOfIncidence a
 * "TIS x" line and ScatterAzimuth rows of ScatterRadial values. 0, or -1
 * on a format error or out of memory (br_free what was read). */
static inline int br_read_zemax(const char *text, br_table *t)
{
    memset(t, 0, sizeof *t);
    const char *st = strstr(text, "ScatterType ");
    if (!st)
        return -1;
    t->btdf = strncmp(st + 12, "BTDF", 4) == 0;
    t->ni = br_zemax_list(text, "AngleOfIncidence", &t->spec);
    t->na = br_zemax_list(text, "ScatterAzimuth", &t->az);
    t->nr = br_zemax_list(text, "ScatterRadial", &t->rad);
    const char *p = strstr(text, "DataBegin");
    if (t->ni <= 0 || t->na <= 1 || t->nr <= 1 || !p)
        return -1;
    p += strlen("DataBegin");
    t->inc = br_nan_list(t->ni);
    t->tis = br_nan_list(t->ni);
    t->v = malloc(sizeof(double) * t->ni * t->na * t->nr);
    if (!t->inc || !t->tis || !t->v)
        return -1;
    for (int i = 0; i < t->ni; i++) {
        p = br_skip(p);
        if (strncmp(p, "TIS", 3))
            return -1;
        p += 3;
        if (br_numbers(&p, t->tis + i, 1) || br_numbers(&p, t->v + (size_t)i * t->na * t->nr, t->na * t->nr))
            return -1;
    }
    return strncmp(br_skip(p), "DataEnd", 7) ? -1 : 0;
}

/* The SSDD data block after *text (DATA_TYPE ... DATA ascii, then one value
 * a line, PARAM0 varying fastest); *text moves past it. 0, or -1 on a
 * format error or out of memory (br_free what was read). */
static inline int br_read_ssdd(const char **text, br_table *t)
{
    memset(t, 0, sizeof *t);
    const char *blk = strstr(*text, "DATA_TYPE"), *data = blk ? strstr(blk, "DATA ascii\n") : NULL;
    if (!data)
        return -1;
    size_t len = (size_t)(data - blk);
    char *meta = malloc(len + 1);
    if (!meta)
        return -1;
    memcpy(meta, blk, len);
    meta[len] = '\0';
    t->btdf = strncmp(blk + 10, "btdf", 4) == 0;
    double *off = NULL;
    t->ni = br_line_list(meta, "PARAM0_LIST", &t->inc);
    t->nr = br_line_list(meta, "PARAM2_LIST", &t->rad);
    t->na = br_line_list(meta, "PARAM3_LIST", &t->az);
    int no = br_line_list(meta, "PARAM4_LIST", &off);
    free(meta);
    if (t->ni <= 0 || t->nr <= 1 || t->na <= 1 || (no >= 0 && no != t->ni)) {
        free(off);
        return -1;
    }
    t->spec = malloc(sizeof(double) * t->ni);
    if (!t->spec) {
        free(off);
        return -1;
    }
    for (int i = 0; i < t->ni; i++) /* the offsets put the radial grid on the specular direction */
        t->spec[i] = t->inc[i] + (no > 0 ? off[i] : 0.0);
    free(off);
    t->tis = br_nan_list(t->ni);
    size_t n = (size_t)t->ni * t->na * t->nr;
    t->v = malloc(sizeof(double) * n);
    if (!t->tis || !t->v)
        return -1;
    const char *p = data + strlen("DATA ascii\n");
    for (int a = 0; a < t->na; a++)
        for (int r = 0; r < t->nr; r++)
            for (int i = 0; i < t->ni; i++)
                if (br_numbers(&p, t->v + ((size_t)i * t->na + a) * t->nr + r, 1))
                    return -1;
    *text = p;
    return 0;
}

/* Integral of BSDF |cos theta_o| over the outgoing hemisphere for one
 * block blk ([a][r], the table's grid) around a specular direction of polar
 * angle ts (rad): bilinear in (radial, azimuth), Gauss-Legendre inside each
 * cell, cut at the horizon, both halves of the plane-symmetric azimuth.
 * Directions beyond the last radial node are outside the table (nothing). */
static inline double br_integrate(const br_table *t, const double *blk, double ts)
{
    enum { NGA = 6, NGR = 4 };
    double xa[NGA], wa[NGA], xr[NGR], wr[NGR], sum = 0.0, ct = cos(ts), stt = sin(ts);
    for (int j = 0; j + 1 < t->na; j++) {
        double a0 = t->az[j] * BR_DEG, a1 = t->az[j + 1] * BR_DEG;
        sim_gl(NGA, a0, a1, xa, wa);
        for (int q = 0; q < NGA; q++) {
            double s = (xa[q] - a0) / (a1 - a0), ca = cos(xa[q]);
            /* horizon: cos r cos ts + sin r cos a sin ts = 0 */
            double top = fmin(atan2(ct, -ca * stt), t->rad[t->nr - 1] * BR_DEG);
            const double *v0 = blk + (size_t)j * t->nr, *v1 = v0 + t->nr;
            for (int k = 0; k + 1 < t->nr && t->rad[k] * BR_DEG < top; k++) {
                double r0 = t->rad[k] * BR_DEG, r1 = t->rad[k + 1] * BR_DEG, hi = fmin(r1, top);
                double f0 = (1 - s) * v0[k] + s * v1[k], f1 = (1 - s) * v0[k + 1] + s * v1[k + 1];
                sim_gl(NGR, r0, hi, xr, wr);
                for (int g = 0; g < NGR; g++) {
                    double u = (xr[g] - r0) / (r1 - r0), co = cos(xr[g]) * ct + sin(xr[g]) * ca * stt;
                    if (co > 0)
                        sum += ((1 - u) * f0 + u * f1) * co * sin(xr[g]) * wr[g] * wa[q];
                }
            }
        }
    }
    return 2.0 * sum;
}

/* The block of node i integrated. */
static inline double br_block_tis(const br_table *t, int i)
{
    return br_integrate(t, t->v + (size_t)i * t->na * t->nr, t->spec[i] * BR_DEG);
}

/* A reader asked for a specular angle between nodes i and i + 1 (weight w
 * toward i + 1): the blocks and the specular angle interpolated linearly,
 * then integrated. */
static inline double br_between_tis(const br_table *t, int i, double w)
{
    size_t m = (size_t)t->na * t->nr;
    double *blk = malloc(sizeof(double) * m);
    if (!blk)
        return NAN;
    for (size_t k = 0; k < m; k++)
        blk[k] = (1 - w) * t->v[i * m + k] + w * t->v[(i + 1) * m + k];
    double r = br_integrate(t, blk, ((1 - w) * t->spec[i] + w * t->spec[i + 1]) * BR_DEG);
    free(blk);
    return r;
}

#endif
