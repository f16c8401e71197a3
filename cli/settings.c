/* settings.c - the scene settings table, its INI loader and the builder. */
#include "settings.h"

#include <errno.h>
#include <ini.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "commands.h"

#define DEG (M_PI / 180.0)
#define MAX_LIST 512

static const struct { const char *key, *section, *def; } table[] = {
    {"n", "sample", "1.5"},          {"thickness", "sample", "2"},
    {"absorption", "sample", "0"},   {"rough", "sample", "back"},
    {"ndf", "surface", "gauss:sigma=10"}, {"shadowing", "surface", "on"},
    {"scattering", "surface", "single"},
    {"detector", "instrument", "0.5"}, {"divergence", "instrument", "0"},
    {"incidence", "plan", "0,15,30,45,60,75"}, {"angles", "plan", "-89:89:1"},
    {"sides", "plan", "T,R"},        {"engine", "engine", "fast"},
    {"samples", "engine", "200000"}, {"seed", "engine", "1"},
};
#define N_SET (int)(sizeof table / sizeof table[0])

void settings_init(settings *st)
{
    memset(st, 0, sizeof *st);
}

void settings_free(settings *st)
{
    for (int i = 0; i < SET_MAX; i++)
        free(st->value[i]);
    memset(st, 0, sizeof *st);
}

int settings_find(const char *key)
{
    for (int i = 0; i < N_SET; i++)
        if (strcmp(table[i].key, key) == 0)
            return i;
    return -1;
}

int settings_set(settings *st, const char *key, const char *value, const char *origin)
{
    int i = settings_find(key);
    if (i < 0)
        return -1;
    char *v = strdup(value);
    if (!v)
        return -2;
    free(st->value[i]);
    st->value[i] = v;
    snprintf(st->origin[i], sizeof st->origin[i], "%s", origin);
    return 0;
}

struct load_ctx {
    settings *st;
    const char *path;
    int line;       /* ini_parse reports the line of the first failure */
    char msg[CLI_ERRLEN];
};

static int on_ini(void *user, const char *section, const char *name, const char *value)
{
    struct load_ctx *c = user;
    int i = settings_find(name);
    if (i < 0 || strcmp(table[i].section, section) != 0) {
        if (i >= 0)
            snprintf(c->msg, sizeof c->msg, "'%s' belongs in section [%s], not [%s]", name, table[i].section,
                     section);
        else
            snprintf(c->msg, sizeof c->msg, "unknown key '%s' in section [%s]", name, section);
        return 0;
    }
    if (!*value) {
        snprintf(c->msg, sizeof c->msg, "'%s' has no value", name);
        return 0;
    }
    /* the line is known only after the parser returns; fill it in then */
    char origin[160];
    snprintf(origin, sizeof origin, "%s [%s] %s", c->path, section, name);
    if (settings_set(c->st, name, value, origin)) {
        snprintf(c->msg, sizeof c->msg, "out of memory");
        return 0;
    }
    return 1;
}

int settings_load(settings *st, const char *path, char *err, size_t errlen)
{
    struct load_ctx c = {st, path, 0, ""};
    int rc = ini_parse(path, on_ini, &c);
    if (rc == -1) {
        snprintf(err, errlen, "%s: cannot open: %s", path, strerror(errno));
        return -1;
    }
    if (rc == -2) {
        snprintf(err, errlen, "%s: out of memory", path);
        return -1;
    }
    if (rc > 0) {
        snprintf(err, errlen, "%s:%d: %s", path, rc, c.msg[0] ? c.msg : "syntax error");
        return -1;
    }
    return 0;
}

int parse_double(const char *s, double *out)
{
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    while (*end == ' ' || *end == '\t')
        end++;
    if (end == s || *end || errno || !isfinite(v))
        return -1;
    *out = v;
    return 0;
}

int parse_list(const char *s, double *v, int max, char *err, size_t errlen)
{
    int n = 0;
    const char *p = s;
    while (1) {
        const char *c = strchr(p, ',');
        size_t len = c ? (size_t)(c - p) : strlen(p);
        char buf[64];
        if (len == 0 || len >= sizeof buf) {
            snprintf(err, errlen, "empty or overlong item in list '%s'", s);
            return -1;
        }
        memcpy(buf, p, len);
        buf[len] = 0;
        if (n == max) {
            snprintf(err, errlen, "more than %d items in list", max);
            return -1;
        }
        if (parse_double(buf, &v[n])) {
            snprintf(err, errlen, "'%s' is not a number", buf);
            return -1;
        }
        n++;
        if (!c)
            break;
        p = c + 1;
    }
    return n;
}

static const char *get(const settings *st, int i)
{
    return st->value[i] ? st->value[i] : table[i].def;
}

static const char *origin_of(const settings *st, int i, char *buf, size_t len)
{
    if (st->value[i])
        snprintf(buf, len, "%s", st->origin[i]);
    else
        snprintf(buf, len, "default %s", table[i].key);
    return buf;
}

/* Angles: "A:B:STEP" (inclusive range) or a comma list. */
static int parse_angles(const char *s, double *v, int max, char *err, size_t errlen)
{
    double a, b, h;
    char tail;
    if (strchr(s, ':')) {
        if (sscanf(s, "%lf:%lf:%lf%c", &a, &b, &h, &tail) != 3 || !(h > 0) || !(b >= a) ||
            !isfinite(a) || !isfinite(b)) {
            snprintf(err, errlen, "'%s' is not START:STOP:STEP with STEP > 0 and STOP >= START", s);
            return -1;
        }
        double count = floor((b - a) / h + 1e-9) + 1;
        if (count > max) {
            snprintf(err, errlen, "'%s' gives more than %d angles", s, max);
            return -1;
        }
        for (int i = 0; i < (int)count; i++)
            v[i] = a + i * h;
        return (int)count;
    }
    return parse_list(s, v, max, err, errlen);
}

static int fail(char *err, size_t errlen, const char *where, const char *what)
{
    snprintf(err, errlen, "%s: %s", where, what);
    return -1;
}

static int number_in(const settings *st, int i, double lo, double hi, double *out, char *err, size_t errlen)
{
    char where[200], msg[CLI_ERRLEN];
    origin_of(st, i, where, sizeof where);
    if (parse_double(get(st, i), out)) {
        snprintf(msg, sizeof msg, "'%s' is not a number", get(st, i));
        return fail(err, errlen, where, msg);
    }
    if (!(*out >= lo && *out <= hi)) {
        snprintf(msg, sizeof msg, "%g out of range [%g, %g]", *out, lo, hi);
        return fail(err, errlen, where, msg);
    }
    return 0;
}

static int whole_in(const settings *st, int i, double lo, double hi, double *out, char *err, size_t errlen)
{
    char where[200];
    if (number_in(st, i, lo, hi, out, err, errlen))
        return -1;
    if (*out != floor(*out))
        return fail(err, errlen, origin_of(st, i, where, sizeof where), "must be a whole number");
    return 0;
}

static int on_off(const char *s)
{
    if (!strcmp(s, "on") || !strcmp(s, "1") || !strcmp(s, "yes") || !strcmp(s, "true"))
        return 1;
    if (!strcmp(s, "off") || !strcmp(s, "0") || !strcmp(s, "no") || !strcmp(s, "false"))
        return 0;
    return -1;
}

int scene_build(const settings *st, scene_setup *out, char *err, size_t errlen)
{
    memset(out, 0, sizeof *out);
    sim_scene *s = &out->scene;
    sim_scene_default(s);
    char where[200], msg[CLI_ERRLEN];
    double x;
#define IDX(k) settings_find(k)
    if (number_in(st, IDX("n"), 1.0 + 1e-9, 5.0, &s->n, err, errlen) ||
        number_in(st, IDX("thickness"), 1e-6, 1000.0, &s->thickness, err, errlen) ||
        number_in(st, IDX("absorption"), 0.0, 1000.0, &s->absorption, err, errlen))
        return -1;
    const char *r = get(st, IDX("rough"));
    if (strcmp(r, "back") && strcmp(r, "front"))
        return fail(err, errlen, origin_of(st, IDX("rough"), where, sizeof where), "must be back or front");
    s->rough = strcmp(r, "front") ? SIM_ROUGH_BACK : SIM_ROUGH_FRONT;
    if (sim_ndf_parse(get(st, IDX("ndf")), &s->ndf, msg, sizeof msg))
        return fail(err, errlen, origin_of(st, IDX("ndf"), where, sizeof where), msg);
    const char *sc = get(st, IDX("scattering"));
    if (strcmp(sc, "single") && strcmp(sc, "multiple") && strcmp(sc, "auto"))
        return fail(err, errlen, origin_of(st, IDX("scattering"), where, sizeof where),
                    "must be single, multiple or auto (auto: gonio fit only)");
    s->scattering = strcmp(sc, "multiple") ? SIM_SCATTER_SINGLE : SIM_SCATTER_MULTIPLE;
    out->scattering_auto = !strcmp(sc, "auto");
    /* on: the separable form, as before there was a choice; left out with
     * multiple scattering: the correlated one, the only one it has */
    const char *shv = st->value[IDX("shadowing")] || !s->scattering ? get(st, IDX("shadowing")) : "correlated";
    int sh = !strcmp(shv, "separable") ? SIM_SHADOW_SEPARABLE : !strcmp(shv, "correlated") ? SIM_SHADOW_CORRELATED
                                                                                           : on_off(shv);
    if (sh < 0)
        return fail(err, errlen, origin_of(st, IDX("shadowing"), where, sizeof where),
                    "must be separable, correlated or off (on: separable)");
    s->shadowing = sh;
    if (number_in(st, IDX("detector"), 0.0, 10.0, &x, err, errlen))
        return -1;
    s->detector = x * DEG;
    if (number_in(st, IDX("divergence"), 0.0, 5.0, &x, err, errlen))
        return -1;
    s->divergence = x * DEG;
    const char *e = get(st, IDX("engine"));
    if (strcmp(e, "fast") && strcmp(e, "mc"))
        return fail(err, errlen, origin_of(st, IDX("engine"), where, sizeof where), "must be fast or mc");
    out->opts.engine = strcmp(e, "mc") ? SIM_ENGINE_FAST : SIM_ENGINE_MC;
    if (whole_in(st, IDX("samples"), 1.0, 1e10, &x, err, errlen))
        return -1;
    out->opts.samples = (long)x;
    if (whole_in(st, IDX("seed"), 0.0, 4294967295.0, &x, err, errlen))
        return -1;
    out->opts.seed = (unsigned long)x;

    double inc[64], ang[MAX_LIST];
    int ni = parse_list(get(st, IDX("incidence")), inc, 64, msg, sizeof msg);
    if (ni < 0)
        return fail(err, errlen, origin_of(st, IDX("incidence"), where, sizeof where), msg);
    for (int i = 0; i < ni; i++)
        if (!(inc[i] >= 0 && inc[i] < 90))
            return fail(err, errlen, origin_of(st, IDX("incidence"), where, sizeof where),
                        "incidences must lie in [0, 90) deg");
    int na = parse_angles(get(st, IDX("angles")), ang, MAX_LIST, msg, sizeof msg);
    if (na < 0)
        return fail(err, errlen, origin_of(st, IDX("angles"), where, sizeof where), msg);
    for (int i = 0; i < na; i++)
        if (!(fabs(ang[i]) < 90))
            return fail(err, errlen, origin_of(st, IDX("angles"), where, sizeof where),
                        "scattering angles must lie in (-90, 90) deg");
    const char *sd = get(st, IDX("sides"));
    int sides[2], ns = 0;
    if (!strcmp(sd, "T")) { sides[0] = SIM_SIDE_T; ns = 1; }
    else if (!strcmp(sd, "R")) { sides[0] = SIM_SIDE_R; ns = 1; }
    else if (!strcmp(sd, "T,R")) { sides[0] = SIM_SIDE_T; sides[1] = SIM_SIDE_R; ns = 2; }
    else if (!strcmp(sd, "R,T")) { sides[0] = SIM_SIDE_R; sides[1] = SIM_SIDE_T; ns = 2; }
    else
        return fail(err, errlen, origin_of(st, IDX("sides"), where, sizeof where), "must be T, R or T,R");
#undef IDX
    out->n = (size_t)ni * ns * na;
    out->pts = malloc(sizeof(sim_point) * (out->n ? out->n : 1));
    if (!out->pts)
        return fail(err, errlen, "plan", "out of memory");
    size_t k = 0;
    for (int i = 0; i < ni; i++)
        for (int j = 0; j < ns; j++)
            for (int a = 0; a < na; a++)
                out->pts[k++] = (sim_point){(sim_side)sides[j], inc[i] * DEG, ang[a] * DEG, 0.0};
    return 0;
}

void scene_setup_free(scene_setup *s)
{
    free(s->pts);
    s->pts = NULL;
}
