/* measure_csv.c - the measured-data reader of `gonio fit`: strict, because
 * a silently misread column would fit the wrong sample, but a file of
 * points is a set: instruments interleave sides and incidences, so rows
 * come in any order and leave grouped and sorted. */
#include "measure_csv.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "settings.h"

#define DEG (M_PI / 180.0)
#define LINE_MAX_LEN 1024

enum { COL_SIDE, COL_TI, COL_TS, COL_BSDF, COL_STD, COL_READING, N_COLS };
static const char *col_name[N_COLS] = {"side", "theta_i", "theta_s", "bsdf", "std", "reading"};
#define COLUMNS "side,theta_i,theta_s,bsdf[,std][,reading]"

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
            snprintf(err, errlen, "%s:1: %s column '%.40s' (expected " COLUMNS ")", path,
                     c == N_COLS ? "unknown" : "repeated", f[k]);
            return -1;
        }
        pos[c] = k;
    }
    for (int c = 0; c < COL_STD; c++)
        if (pos[c] < 0) {
            snprintf(err, errlen, "%s:1: missing column '%s' (expected " COLUMNS ")", path,
                     col_name[c]);
            return -1;
        }
    return 0;
}

/* One point of the file, with what its messages name: the angles as
 * parsed (degrees), which reading of its place it is (1 without the
 * column) and its line. */
typedef struct {
    fit_obs o;
    double ti, ts;
    long reading;
    size_t line;
} row;

/* One data line into r. 0 or -1 with a message naming the line. */
static int parse_row(char *line, const int *pos, int nf, row *r, const char *where, char *err, size_t errlen)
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
    if (v[COL_STD] < 0) {
        snprintf(err, errlen, "%s: std = %g is negative", where, v[COL_STD]);
        return -1;
    }
    if (pos[COL_READING] >= 0 && !(v[COL_READING] >= 1 && v[COL_READING] <= 1e6 && v[COL_READING] == floor(v[COL_READING]))) {
        snprintf(err, errlen, "%s: reading = %g is not a whole number from 1", where, v[COL_READING]);
        return -1;
    }
    double used;
    if (fit_reading(v[COL_BSDF], v[COL_STD], &used) == FIT_READING_BAD) {
        snprintf(err, errlen, "%s: bsdf = %g is negative beyond %g std of its noise%s", where, v[COL_BSDF],
                 FIT_NOISE_STD, v[COL_STD] > 0 ? "" : " (no std given)");
        return -1;
    }
    r->o.p = (sim_point){side[0] == 'T' ? SIM_SIDE_T : SIM_SIDE_R, v[COL_TI] * DEG, v[COL_TS] * DEG, 0.0};
    r->o.value = used;
    r->o.std = v[COL_STD];
    r->ti = v[COL_TI];
    r->ts = v[COL_TS];
    r->reading = pos[COL_READING] >= 0 ? (long)v[COL_READING] : 1;
    return 0;
}

/* The order the points leave in, whatever the file's: by incidence, T
 * before R, then by angle (gonio sim's order); the line last, so equal
 * points sit together, earliest first. */
static int cmp_row(const void *pa, const void *pb)
{
    const row *a = pa, *b = pb;
    if (a->ti != b->ti)
        return a->ti < b->ti ? -1 : 1;
    if (a->o.p.side != b->o.p.side)
        return a->o.p.side == SIM_SIDE_T ? -1 : 1;
    if (a->ts != b->ts)
        return a->ts < b->ts ? -1 : 1;
    if (a->reading != b->reading)
        return a->reading < b->reading ? -1 : 1;
    return a->line < b->line ? -1 : a->line > b->line;
}

/* The same reading of the same place: a place read again is another
 * point only under another reading number. */
static int same_point(const row *a, const row *b)
{
    return a->ti == b->ti && a->o.p.side == b->o.p.side && a->ts == b->ts && a->reading == b->reading;
}

/* Sort the rows; a point listed twice is refused, naming the first line
 * at which the file repeats a point and the line it repeats. */
static int sort_rows(row *r, size_t n, const char *path, char *err, size_t errlen)
{
    qsort(r, n, sizeof *r, cmp_row);
    const row *dup = NULL, *orig = NULL;
    for (size_t i = 1; i < n; i++) {
        /* r[i] the second of its run of equal points: the earliest repeat */
        int second = same_point(&r[i], &r[i - 1]) && (i < 2 || !same_point(&r[i - 1], &r[i - 2]));
        if (second && (!dup || r[i].line < dup->line)) {
            dup = &r[i];
            orig = &r[i - 1];
        }
    }
    if (dup) {
        char which[32] = "";
        if (dup->reading > 1)
            snprintf(which, sizeof which, ", reading %ld", dup->reading);
        snprintf(err, errlen, "%s:%zu: duplicate of line %zu: %c at %g deg, theta_s %g deg%s", path, dup->line,
                 orig->line, dup->o.p.side == SIM_SIDE_T ? 'T' : 'R', dup->ti, dup->ts, which);
        return -1;
    }
    return 0;
}

/* Drop the sides not kept; an incidence must keep a point. Rows are
 * sorted, so an incidence's rows are together; the message names the
 * incidence's first line in the file. */
static int filter_sides(row *r, size_t *n, int keepT, int keepR, const char *path, char *err, size_t errlen)
{
    size_t m = 0, bad_line = 0;
    double bad_ti = 0;
    for (size_t i = 0; i < *n;) { /* one incidence: rows i..j-1, the kept ones moved to m.. */
        double ti = r[i].ti;
        size_t j = i, first = r[i].line, kept = 0;
        for (; j < *n && r[j].ti == ti; j++) {
            if (r[j].line < first)
                first = r[j].line;
            if (r[j].o.p.side == SIM_SIDE_T ? keepT : keepR)
                r[m + kept++] = r[j]; /* m + kept <= j: never a row not yet read */
        }
        if (!kept && (!bad_line || first < bad_line)) {
            bad_line = first;
            bad_ti = ti;
        }
        m += kept;
        i = j;
    }
    if (bad_line) {
        snprintf(err, errlen, "%s:%zu: incidence %g deg has no points on the sides fitted (%s)", path, bad_line,
                 bad_ti, keepT ? "T" : "R");
        return -1;
    }
    *n = m;
    return 0;
}

/* The rows as observations, in their order (malloc'd), or NULL. */
static fit_obs *observations(const row *r, size_t n)
{
    fit_obs *obs = malloc(sizeof *obs * (n ? n : 1));
    for (size_t i = 0; obs && i < n; i++)
        obs[i] = r[i].o;
    return obs;
}

/* Every data line of fp into *rows (malloc'd, file order). 0 or -1. */
static int read_rows(FILE *fp, const char *path, row **rows, size_t *cnt, char *err, size_t errlen)
{
    char line[LINE_MAX_LEN], where[300];
    size_t cap = 0, lineno = 0;
    int pos[N_COLS], nf = 0, have_header = 0;
    *rows = NULL;
    *cnt = 0;
    while (fgets(line, sizeof line, fp)) {
        lineno++;
        snprintf(where, sizeof where, "%s:%zu", path, lineno);
        if (!strchr(line, '\n') && !feof(fp)) {
            snprintf(err, errlen, "%s: line longer than %d characters", where, LINE_MAX_LEN - 2);
            return -1;
        }
        trim(line);
        if (!line[0] || line[0] == '#')
            continue;
        if (!have_header) {
            if (parse_header(line, pos, &nf, err, errlen, path))
                return -1;
            have_header = 1;
            continue;
        }
        if (*cnt == cap) {
            cap = cap ? 2 * cap : 1024;
            row *r2 = realloc(*rows, sizeof **rows * cap);
            if (!r2) {
                snprintf(err, errlen, "out of memory reading %s", path);
                return -1;
            }
            *rows = r2;
        }
        if (parse_row(line, pos, nf, &(*rows)[*cnt], where, err, errlen))
            return -1;
        (*rows)[(*cnt)++].line = lineno;
    }
    if (ferror(fp)) {
        snprintf(err, errlen, "%s: read error", path);
        return -1;
    }
    if (!have_header || *cnt == 0) {
        snprintf(err, errlen, "%s: %s", path, have_header ? "no data rows after the header" : "empty file");
        return -1;
    }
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
    row *rows;
    size_t cnt;
    int rc = read_rows(fp, path, &rows, &cnt, err, errlen);
    fclose(fp);
    if (rc == 0)
        rc = sort_rows(rows, cnt, path, err, errlen) || filter_sides(rows, &cnt, keepT, keepR, path, err, errlen)
                 ? -1
                 : 0;
    if (rc == 0 && !(*out = observations(rows, cnt))) {
        snprintf(err, errlen, "out of memory reading %s", path);
        rc = -1;
    }
    if (rc == 0)
        *n = cnt;
    free(rows);
    return rc;
}
