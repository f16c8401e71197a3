/* measure_csv.c - the measured-data reader of `gonio fit`: strict, because
 * a silently misread column would fit the wrong sample. */
#include "measure_csv.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "settings.h"

#define DEG (M_PI / 180.0)
#define LINE_MAX_LEN 1024

enum { COL_SIDE, COL_TI, COL_TS, COL_BSDF, COL_STD, N_COLS };
static const char *col_name[N_COLS] = {"side", "theta_i", "theta_s", "bsdf", "std"};

/* Split line in place at commas; returns the field count (at most max). */
static int split(char *line, char **f, int max)
{
    int k = 0;
    char *p = line;
    while (k < max) {
        f[k++] = p;
        char *c = strchr(p, ',');
        if (!c)
            break;
        *c = '\0';
        p = c + 1;
    }
    return strchr(p, ',') ? max + 1 : k;
}

static void trim(char *s)
{
    size_t n = strlen(s);
    while (n && (s[n - 1] == '\n' || s[n - 1] == '\r' || s[n - 1] == ' ' || s[n - 1] == '\t'))
        s[--n] = '\0';
    size_t a = strspn(s, " \t");
    memmove(s, s + a, n - a + 1);
}

static int parse_header(char *line, int *pos, int *nf, char *err, size_t errlen, const char *path)
{
    char *f[16];
    *nf = split(line, f, 15);
    for (int c = 0; c < N_COLS; c++)
        pos[c] = -1;
    for (int k = 0; k < *nf && k < 15; k++) {
        trim(f[k]);
        int c = 0;
        while (c < N_COLS && strcmp(f[k], col_name[c]))
            c++;
        if (c == N_COLS || pos[c] >= 0) {
            snprintf(err, errlen, "%s:1: %s column '%.40s' (expected side,theta_i,theta_s,bsdf[,std])", path,
                     c == N_COLS ? "unknown" : "repeated", f[k]);
            return -1;
        }
        pos[c] = k;
    }
    for (int c = 0; c < COL_STD; c++)
        if (pos[c] < 0) {
            snprintf(err, errlen, "%s:1: missing column '%s' (expected side,theta_i,theta_s,bsdf[,std])", path,
                     col_name[c]);
            return -1;
        }
    return 0;
}

/* One data line into o. 0 or -1 with a message naming the line. */
static int parse_row(char *line, const int *pos, int nf, fit_obs *o, const char *where, char *err, size_t errlen)
{
    char *f[16];
    int k = split(line, f, 15);
    if (k != nf) {
        snprintf(err, errlen, "%s: %d fields, the header has %d", where, k, nf);
        return -1;
    }
    for (int i = 0; i < k; i++)
        trim(f[i]);
    const char *side = f[pos[COL_SIDE]];
    if (strcmp(side, "T") && strcmp(side, "R")) {
        snprintf(err, errlen, "%s: side '%.20s' is not T or R", where, side);
        return -1;
    }
    double v[N_COLS] = {0};
    for (int c = COL_TI; c < N_COLS; c++) {
        if (pos[c] < 0)
            continue;
        if (parse_double(f[pos[c]], &v[c]) || !isfinite(v[c])) {
            snprintf(err, errlen, "%s: %s '%.30s' is not a finite number", where, col_name[c], f[pos[c]]);
            return -1;
        }
    }
    if (!(v[COL_TI] >= 0 && v[COL_TI] < 90)) {
        snprintf(err, errlen, "%s: theta_i = %g outside [0, 90) deg", where, v[COL_TI]);
        return -1;
    }
    if (!(fabs(v[COL_TS]) < 90)) {
        snprintf(err, errlen, "%s: theta_s = %g outside (-90, 90) deg", where, v[COL_TS]);
        return -1;
    }
    /* a measured value may fall below zero by noise (dark subtracted from a
     * signal near zero): within 5 std it is 0 within its error and enters
     * as 0; anything further below is an error in the data */
    int noise = v[COL_STD] > 0 && v[COL_BSDF] >= -5 * v[COL_STD];
    if ((v[COL_BSDF] < 0 && !noise) || v[COL_STD] < 0) {
        snprintf(err, errlen, "%s: %s = %g is negative%s", where, v[COL_STD] < 0 ? "std" : "bsdf",
                 v[COL_STD] < 0 ? v[COL_STD] : v[COL_BSDF], v[COL_STD] < 0 ? "" : " beyond 5 std of its noise");
        return -1;
    }
    o->p = (sim_point){side[0] == 'T' ? SIM_SIDE_T : SIM_SIDE_R, v[COL_TI] * DEG, v[COL_TS] * DEG, 0.0};
    o->value = fmax(v[COL_BSDF], 0.0);
    o->std = v[COL_STD];
    return 0;
}

/* Angles increase within a curve and a curve is not split: o against the
 * points read before it. */
static int check_order(const fit_obs *all, size_t k, const char *where, char *err, size_t errlen)
{
    const fit_obs *o = &all[k];
    if (k == 0)
        return 0;
    const fit_obs *prev = &all[k - 1];
    if (prev->p.side == o->p.side && prev->p.theta_i == o->p.theta_i) {
        if (!(o->p.theta_s > prev->p.theta_s)) {
            snprintf(err, errlen, "%s: theta_s %g does not increase within its curve (after %g)", where,
                     o->p.theta_s / DEG, prev->p.theta_s / DEG);
            return -1;
        }
        return 0;
    }
    for (size_t j = 0; j + 1 < k; j++)
        if (all[j].p.side == o->p.side && all[j].p.theta_i == o->p.theta_i) {
            snprintf(err, errlen, "%s: the %c curve at %g deg continues after other curves (unsorted)", where,
                     o->p.side == SIM_SIDE_T ? 'T' : 'R', o->p.theta_i / DEG);
            return -1;
        }
    return 0;
}

/* Drop the sides not kept; an incidence must keep a point. */
static int filter_sides(fit_obs *obs, size_t *n, const size_t *line_of, int keepT, int keepR, const char *path,
                        char *err, size_t errlen)
{
    size_t m = 0;
    for (size_t i = 0; i < *n; i++) {
        int keep = obs[i].p.side == SIM_SIDE_T ? keepT : keepR;
        int any = 0;
        for (size_t j = 0; j < *n && !any; j++)
            any = obs[j].p.theta_i == obs[i].p.theta_i && (obs[j].p.side == SIM_SIDE_T ? keepT : keepR);
        if (!any) {
            snprintf(err, errlen, "%s:%zu: incidence %g deg has no points on the sides fitted (%s)", path,
                     line_of[i], obs[i].p.theta_i / DEG, keepT ? "T" : "R");
            return -1;
        }
        if (keep)
            obs[m++] = obs[i];
    }
    *n = m;
    return 0;
}

int measure_csv_read(const char *path, const char *keep, fit_obs **out, size_t *n, char *err, size_t errlen)
{
    int keepT = strchr(keep, 'T') != NULL, keepR = strchr(keep, 'R') != NULL;
    FILE *fp = fopen(path, "r");
    if (!fp) {
        snprintf(err, errlen, "%s: %s", path, strerror(errno));
        return -1;
    }
    char line[LINE_MAX_LEN], where[300];
    fit_obs *obs = NULL;
    size_t *line_of = NULL, cnt = 0, cap = 0, lineno = 0;
    int pos[N_COLS], nf = 0, rc = -1, have_header = 0;
    while (fgets(line, sizeof line, fp)) {
        lineno++;
        snprintf(where, sizeof where, "%s:%zu", path, lineno);
        if (!strchr(line, '\n') && !feof(fp)) {
            snprintf(err, errlen, "%s: line longer than %d characters", where, LINE_MAX_LEN - 2);
            goto done;
        }
        trim(line);
        if (!line[0] || line[0] == '#')
            continue;
        if (!have_header) {
            if (parse_header(line, pos, &nf, err, errlen, path))
                goto done;
            have_header = 1;
            continue;
        }
        if (cnt == cap) {
            cap = cap ? 2 * cap : 1024;
            fit_obs *o2 = realloc(obs, sizeof *obs * cap);
            size_t *l2 = o2 ? realloc(line_of, sizeof *line_of * cap) : NULL;
            if (o2)
                obs = o2;
            if (!o2 || !l2) {
                snprintf(err, errlen, "out of memory reading %s", path);
                goto done;
            }
            line_of = l2;
        }
        if (parse_row(line, pos, nf, &obs[cnt], where, err, errlen) || check_order(obs, cnt, where, err, errlen))
            goto done;
        line_of[cnt++] = lineno;
    }
    if (ferror(fp)) {
        snprintf(err, errlen, "%s: read error", path);
        goto done;
    }
    if (!have_header || cnt == 0) {
        snprintf(err, errlen, "%s: %s", path, have_header ? "no data rows after the header" : "empty file");
        goto done;
    }
    if (filter_sides(obs, &cnt, line_of, keepT, keepR, path, err, errlen))
        goto done;
    rc = 0;
done:
    fclose(fp);
    free(line_of);
    if (rc)
        free(obs);
    else {
        *out = obs;
        *n = cnt;
    }
    return rc;
}
