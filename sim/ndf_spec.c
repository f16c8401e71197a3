/* ndf_spec.c - the text form of an ndf (the CLI's --ndf and the scene
 * file's [surface] ndf), parsed and written in one place. Degrees in the
 * text, radians in the struct. */
#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "family.h"

#define DEG (M_PI / 180.0)

static int parse_number(const char *s, size_t len, double *out)
{
    char buf[64];
    if (len == 0 || len >= sizeof buf)
        return -1;
    memcpy(buf, s, len);
    buf[len] = 0;
    char *end;
    errno = 0;
    double v = strtod(buf, &end);
    if (errno || *end || !isfinite(v) || isspace((unsigned char)buf[0]))
        return -1;
    *out = v;
    return 0;
}

/* The family named by the first len bytes of s, or NULL with a message
 * listing the table's names. */
static const sim_family *family_named(const char *s, size_t len, char *err, size_t errlen)
{
    char name[32], known[128];
    const sim_family *f = NULL;
    if (len < sizeof name) {
        memcpy(name, s, len);
        name[len] = '\0';
        f = sim_family_find(name);
    }
    if (!f)
        snprintf(err, errlen, "unknown ndf family '%.*s' (%s, hybrid)", (int)len, s,
                 sim_family_list(known, sizeof known, ", "));
    return f;
}

/* One key=value of a base into out; the width's range is the table's. */
static int parse_param(const sim_family *fam, const char *key, size_t klen, double v, sim_ndf_spec *out,
                       int *have_width, char *err, size_t errlen)
{
    int angle = fam->unit == SIM_WIDTH_ANGLE;
    if (klen == strlen(fam->width_name) && strncmp(key, fam->width_name, klen) == 0) {
        double w = angle ? v * DEG : v;
        if (!(w > 0 && w <= fam->width_max)) {
            snprintf(err, errlen, "ndf %s = %g out of range (0, %g]%s", fam->width_name, v,
                     angle ? fam->width_max / DEG : fam->width_max, angle ? " deg" : "");
            return -1;
        }
        out->width = w;
        *have_width = 1;
    } else if (fam->theta0_fit_max > 0 && klen == 6 && strncmp(key, "theta0", 6) == 0) {
        if (!(v >= 0 && v < 90)) {
            snprintf(err, errlen, "ndf theta0 = %g out of range [0, 90) deg", v);
            return -1;
        }
        out->theta0 = v * DEG;
    } else {
        snprintf(err, errlen, "unknown ndf parameter '%.*s' for %s (%s%s)", (int)klen, key, fam->name,
                 fam->width_name, fam->theta0_fit_max > 0 ? ", theta0" : "");
        return -1;
    }
    return 0;
}

/* "family:key=value[,key=value]" into out (width, theta0). */
static int parse_base(const char *s, size_t len, sim_ndf_spec *out, char *err, size_t errlen)
{
    const char *colon = memchr(s, ':', len);
    const sim_family *fam = family_named(s, colon ? (size_t)(colon - s) : len, err, errlen);
    if (!fam)
        return -1;
    out->family = fam->id;
    out->theta0 = 0.0;
    int have_width = 0;
    const char *p = colon ? colon + 1 : s + len, *end = s + len;
    while (p < end) {
        const char *comma = memchr(p, ',', (size_t)(end - p));
        const char *item_end = comma ? comma : end;
        const char *eq = memchr(p, '=', (size_t)(item_end - p));
        double v;
        if (!eq || parse_number(eq + 1, (size_t)(item_end - eq - 1), &v)) {
            snprintf(err, errlen, "ndf parameter '%.*s' is not key=number", (int)(item_end - p), p);
            return -1;
        }
        if (parse_param(fam, p, (size_t)(eq - p), v, out, &have_width, err, errlen))
            return -1;
        p = comma ? comma + 1 : end;
    }
    if (!have_width) {
        snprintf(err, errlen, "ndf %s needs %s=", fam->name, fam->width_name);
        return -1;
    }
    return 0;
}

/* "T1:L1,T2:L2,..." hybrid nodes (tilt in degrees, log multiplier). */
static int parse_nodes(const char *p, sim_ndf_spec *out, char *err, size_t errlen)
{
    const char *end = p + strlen(p);
    out->n_nodes = 0;
    while (p < end) {
        const char *comma = memchr(p, ',', (size_t)(end - p));
        const char *item_end = comma ? comma : end;
        const char *colon = memchr(p, ':', (size_t)(item_end - p));
        double t, l;
        if (!colon || parse_number(p, (size_t)(colon - p), &t) ||
            parse_number(colon + 1, (size_t)(item_end - colon - 1), &l)) {
            snprintf(err, errlen, "hybrid node '%.*s' is not TILT:LOGMULT", (int)(item_end - p), p);
            return -1;
        }
        if (out->n_nodes == SIM_HYBRID_MAX) {
            snprintf(err, errlen, "hybrid: at most %d nodes", SIM_HYBRID_MAX);
            return -1;
        }
        if (!(t >= 0 && t < 90) || (out->n_nodes && t * DEG <= out->node_tilt[out->n_nodes - 1]) ||
            fabs(l) > 50) {
            snprintf(err, errlen, "hybrid node %d: tilts must increase within [0, 90) deg, |log multiplier| <= 50",
                     out->n_nodes + 1);
            return -1;
        }
        out->node_tilt[out->n_nodes] = t * DEG;
        out->node_logmul[out->n_nodes++] = l;
        p = comma ? comma + 1 : end;
    }
    if (out->n_nodes < 2) {
        snprintf(err, errlen, "hybrid needs at least 2 nodes");
        return -1;
    }
    if (out->node_logmul[out->n_nodes - 1] != 0.0) {
        snprintf(err, errlen, "hybrid: the last node's log multiplier must be 0 (the join is continuous)");
        return -1;
    }
    return 0;
}

int sim_ndf_parse(const char *spec, sim_ndf_spec *out, char *err, size_t errlen)
{
    sim_ndf_spec s;
    memset(&s, 0, sizeof s);
    if (!spec || !*spec) {
        snprintf(err, errlen, "empty ndf spec");
        return -1;
    }
    if (strncmp(spec, "hybrid:", 7) == 0) {
        const char *base = spec + 7, *semi = strchr(base, ';');
        if (!semi) {
            snprintf(err, errlen, "hybrid spec needs BASE;NODES (e.g. hybrid:gauss:sigma=5;0:0.5,2:0)");
            return -1;
        }
        if (parse_base(base, (size_t)(semi - base), &s, err, errlen) || parse_nodes(semi + 1, &s, err, errlen))
            return -1;
    } else if (parse_base(spec, strlen(spec), &s, err, errlen))
        return -1;
    *out = s;
    return 0;
}

/* snprintf at buf + *k, never past len (a cut stays terminated). */
static void append(char *buf, size_t len, int *k, const char *fmt, ...)
{
    if ((size_t)*k >= len)
        return;
    va_list ap;
    va_start(ap, fmt);
    int w = vsnprintf(buf + *k, len - (size_t)*k, fmt, ap);
    va_end(ap);
    if (w > 0)
        *k += w;
}

void sim_ndf_format(const sim_ndf_spec *s, char *buf, size_t len)
{
    const sim_family *f = sim_family_of(s->family);
    int k = 0;
    if (len == 0)
        return;
    buf[0] = '\0';
    if (!f) { /* not a family: nothing sim_ndf_parse would take back */
        snprintf(buf, len, "unknown");
        return;
    }
    if (s->n_nodes)
        append(buf, len, &k, "hybrid:");
    append(buf, len, &k, "%s:%s=%.10g", f->name, f->width_name, f->unit == SIM_WIDTH_ANGLE ? s->width / DEG : s->width);
    if (f->theta0_fit_max > 0 && s->theta0 != 0.0)
        append(buf, len, &k, ",theta0=%.10g", s->theta0 / DEG);
    for (int i = 0; i < s->n_nodes; i++)
        append(buf, len, &k, "%s%.10g:%.10g", i ? "," : ";", s->node_tilt[i] / DEG, s->node_logmul[i]);
}

/* The family's tilt scale, or narrower where a hybrid table changes log D
 * by dc over a node spacing h: h / dc, and h itself as a floor when
 * spacing_floor (a table's nodes as features in their own right). */
static double table_scale(const sim_ndf_spec *s, int spacing_floor)
{
    const sim_family *f = sim_family_of(s->family);
    double w = f ? f->tilt_scale(s->width) : s->width;
    for (int i = 1; i < s->n_nodes; i++) {
        double dc = fabs(s->node_logmul[i] - s->node_logmul[i - 1]);
        if (spacing_floor)
            dc = fmax(1.0, dc);
        if (dc > 0.0)
            w = fmin(w, (s->node_tilt[i] - s->node_tilt[i - 1]) / dc);
    }
    return w;
}

double sim_ndf_tilt_scale(const sim_ndf_spec *s)
{
    return table_scale(s, 1);
}

double sim_ndf_slope_scale(const sim_ndf_spec *s)
{
    return table_scale(s, 0);
}
