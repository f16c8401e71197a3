/* config.c - goniod's INI configuration (see config.h).
 *
 * inih calls us once per key; a counting reader tells which line that key
 * came from, so every message, including a driver's own about its
 * settings, can name file:line. The fixed sections are one table; the
 * instrument sections are handed to their drivers' check-only open. */
#include "config.h"

#include <arpa/inet.h>
#include <ctype.h>
#include <errno.h>
#include <ini.h>
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "backends.h"
#include "family.h"

enum { T_STR, T_ADDR, T_DOUBLE, T_INT, T_BOOL, T_LIST, T_HOSTS };

typedef struct {
    const char *section, *key;
    int type;
    size_t off, size; /* T_STR: buffer size */
    double lo, hi;
} key_spec;

#define S(sec, k, field) {sec, k, T_STR, offsetof(gd_config, field), sizeof(((gd_config *)0)->field), 0, 0}
#define D(sec, k, field, lo, hi) {sec, k, T_DOUBLE, offsetof(gd_config, field), 0, lo, hi}
#define I(sec, k, field, lo, hi) {sec, k, T_INT, offsetof(gd_config, field), 0, lo, hi}

static const key_spec keys[] = {
    S("daemon", "database", database),
    I("daemon", "log_level", log_level, 0, 3),
    S("daemon", "fit_model", fit_model),
    S("daemon", "fit_hybrid", fit_hybrid),
    {"daemon", "fit_engine_check", T_BOOL, offsetof(gd_config, fit_engine_check), 0, 0, 1},
    {"http", "address", T_ADDR, offsetof(gd_config, http_address), sizeof(((gd_config *)0)->http_address), 0, 0},
    I("http", "port", http_port, 0, 65535),
    S("http", "token_file", token_file),
    {"http", "read_requires_token", T_BOOL, offsetof(gd_config, read_requires_token), 0, 0, 1},
    {"http", "allowed_hosts", T_HOSTS, offsetof(gd_config, http_allowed_hosts),
     sizeof(((gd_config *)0)->http_allowed_hosts), 0, 0},
    I("http", "max_connections", http_max_connections, 4, 1000),
    I("http", "connections_per_address", http_per_address, 1, 1000),
    I("http", "request_timeout_s", http_request_timeout_s, 1, 3600),
    D("geometry", "detector_radius_mm", detector_radius_mm, 0.01, 100),
    D("geometry", "detector_distance_mm", detector_distance_mm, 1, 10000),
    D("geometry", "divergence_deg", divergence_deg, 0, 5), /* sim_scene_check's range */
    D("geometry", "blind_zone_deg", blind_zone_deg, 0, 60),
    D("geometry", "reference_sample_deg", reference_sample_deg, -180, 180),
    {"scan", "incidence", T_LIST, offsetof(gd_config, scan.incidence), 0, 0, 89},
    D("scan", "from_deg", scan.from_deg, -89.9, 89.9),
    D("scan", "to_deg", scan.to_deg, -89.9, 89.9),
    D("scan", "near_step_deg", scan.near_step_deg, 0.01, 30),
    D("scan", "far_step_deg", scan.far_step_deg, 0.01, 30),
    D("scan", "near_width_deg", scan.near_width_deg, 0, 90),
    I("scan", "averaging", scan.averaging, 1, 100000),
    I("scan", "reference_averaging", scan.reference_averaging, 1, 100000),
    D("scan", "wavelength_nm", scan.wavelength_nm, 200, 2500),
    D("scan", "arm_speed_deg_s", scan.arm_speed_deg_s, 0.01, 1000),
    D("scan", "sample_speed_deg_s", scan.sample_speed_deg_s, 0.01, 1000),
    D("scan", "move_s", scan.move_s, 0, 60),
    D("scan", "reading_s", scan.reading_s, 0, 60),
};

static const char *const part_names[] = {"stage.sample", "stage.detector", "detector", "io"};

#define N_KEYS (sizeof keys / sizeof keys[0])

typedef struct {
    gd_config *c;
    int line;
    char *err;
    size_t errlen;
    int failed;
    int set_at[N_KEYS]; /* the line each fixed key was set on (0: not set) */
} load_ctx;

static void defaults(gd_config *c)
{
    memset(c, 0, sizeof *c);
    snprintf(c->database, sizeof c->database, "goniolab.db");
    c->log_level = 2;
    snprintf(c->fit_model, sizeof c->fit_model, "auto");
    snprintf(c->fit_hybrid, sizeof c->fit_hybrid, "auto");
    c->fit_engine_check = 1;
    snprintf(c->http_address, sizeof c->http_address, "127.0.0.1");
    c->http_port = 8750;
    snprintf(c->token_file, sizeof c->token_file, "token");
    c->http_max_connections = 128;
    c->http_per_address = 16;
    c->http_request_timeout_s = 10;
    c->detector_radius_mm = 2.5;
    c->detector_distance_mm = 286.5; /* 0.5 deg angular radius */
    c->divergence_deg = 0.1;
    c->blind_zone_deg = 8;
    c->reference_sample_deg = 90;
    static const double inc[] = {0, 15, 30, 45, 60, 75};
    memcpy(c->scan.incidence, inc, sizeof inc);
    c->scan.n_incidence = 6;
    c->scan.from_deg = -85;
    c->scan.to_deg = 85;
    c->scan.near_step_deg = 1;
    c->scan.far_step_deg = 5;
    c->scan.near_width_deg = 15;
    c->scan.averaging = 10;
    c->scan.reference_averaging = 1000;
    c->scan.wavelength_nm = 632.8;
    c->scan.arm_speed_deg_s = 10; /* a lab rotation stage's usual top speed */
    c->scan.sample_speed_deg_s = 10;
    c->scan.move_s = 0.3;         /* acceleration, settling and the read-back of one move */
    c->scan.reading_s = 0.1;      /* one of a point's averaged readings */
    gd_part *parts[] = {&c->stage_sample, &c->stage_detector, &c->detector, &c->io};
    for (int i = 0; i < 4; i++) {
        parts[i]->name = part_names[i];
        parts[i]->kv.section = part_names[i];
    }
}

static gd_part *part_of(gd_config *c, const char *section)
{
    gd_part *parts[] = {&c->stage_sample, &c->stage_detector, &c->detector, &c->io};
    for (int i = 0; i < 4; i++)
        if (!strcmp(section, part_names[i]))
            return parts[i];
    return NULL;
}

static const char *keep(gd_config *c, const char *s)
{
    char **p = realloc(c->pool, (size_t)(c->n_pool + 1) * sizeof *p);
    if (!p)
        return NULL;
    c->pool = p;
    if (!(p[c->n_pool] = strdup(s)))
        return NULL;
    return p[c->n_pool++];
}

static int fail(load_ctx *x, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* Record the first error as "file:line: message"; 0 for inih. */
static int fail(load_ctx *x, const char *fmt, ...)
{
    if (!x->failed) {
        char msg[GD_ERRLEN];
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(msg, sizeof msg, fmt, ap);
        va_end(ap);
        snprintf(x->err, x->errlen, "%s:%d: %s", x->c->path, x->line, msg);
    }
    x->failed = 1;
    return 0;
}

static int parse_list(const char *v, double *out, int max, int *n, double lo, double hi)
{
    *n = 0;
    for (const char *s = v; *s;) {
        char *end;
        errno = 0;
        double x = strtod(s, &end);
        if (end == s || errno || !isfinite(x) || x < lo || x > hi || *n == max)
            return -1;
        out[(*n)++] = x;
        while (*end == ' ')
            end++;
        if (*end && *end != ',')
            return -1;
        s = *end ? end + 1 : end;
    }
    return *n ? 0 : -1;
}

/* One allowed_hosts item: a host name or IPv4 address (letters, digits,
 * . - _) or an IPv6 literal in brackets, without a port. */
static int host_item_ok(const char *p, size_t n)
{
    int v6 = n > 2 && p[0] == '[' && p[n - 1] == ']';
    if (!n || n > 253)
        return 0;
    for (size_t i = v6; i < n - (size_t)v6; i++)
        if (v6 ? !(isxdigit((unsigned char)p[i]) || p[i] == ':' || p[i] == '.')
               : !(isalnum((unsigned char)p[i]) || strchr(".-_", p[i])))
            return 0;
    return 1;
}

/* allowed_hosts: a comma list of items, kept without its spaces (empty:
 * none). 0 or -1. */
static int parse_hosts(const char *v, char *out, size_t cap)
{
    size_t n = 0;
    out[0] = '\0';
    if (!v[strspn(v, " \t")])
        return 0;
    for (const char *p = v;;) {
        while (*p == ' ' || *p == '\t')
            p++;
        size_t len = strcspn(p, ", \t");
        const char *q = p + len;
        while (*q == ' ' || *q == '\t')
            q++;
        if (!host_item_ok(p, len) || (*q && *q != ',') || n + len + 2 > cap)
            return -1;
        memcpy(out + n, p, len);
        n += len;
        out[n] = '\0';
        if (!*q)
            return 0;
        out[n++] = ',';
        p = q + 1;
    }
}

static int set_fixed(load_ctx *x, const key_spec *k, const char *v)
{
    char *base = (char *)x->c + k->off, *end;
    char what[GD_ERRLEN];
    errno = 0;
    if (k->type == T_STR || k->type == T_ADDR) {
        if (!*v)
            return fail(x, "%s needs a value", k->key);
        if (strlen(v) >= k->size)
            return fail(x, "%s = '%.20s...' is %zu characters long, at most %zu", k->key, v, strlen(v), k->size - 1);
        unsigned char a[16];
        if (k->type == T_ADDR && inet_pton(AF_INET, v, a) != 1 && inet_pton(AF_INET6, v, a) != 1)
            return fail(x, "%s = '%s' is not an IPv4 or IPv6 address (names are not resolved: 127.0.0.1, ::1, "
                           "0.0.0.0 or an address of this machine)",
                        k->key, v);
        memcpy(base, v, strlen(v) + 1);
        return 1;
    }
    if (k->type == T_LIST) {
        snprintf(what, sizeof what, " = '%s' is not a list of up to 16 angles in [%g, %g]", v, k->lo, k->hi);
        return parse_list(v, (double *)base, 16, &x->c->scan.n_incidence, k->lo, k->hi) ? fail(x, "%s%s", k->key, what)
                                                                                            : 1;
    }
    if (k->type == T_HOSTS)
        return parse_hosts(v, base, k->size) ? fail(x, "%s = '%.200s' is not a comma list of host names", k->key, v)
                                             : 1;
    if (k->type == T_BOOL) {
        if (strcmp(v, "0") && strcmp(v, "1") && strcmp(v, "yes") && strcmp(v, "no"))
            return fail(x, "%s = '%s' is not 0, 1, yes or no", k->key, v);
        *(int *)base = !strcmp(v, "1") || !strcmp(v, "yes");
        return 1;
    }
    double d = strtod(v, &end);
    if (end == v || *end || errno || !isfinite(d) || d < k->lo || d > k->hi ||
        (k->type == T_INT && d != floor(d))) {
        snprintf(what, sizeof what, " = '%s' is not %s in [%g, %g]", v, k->type == T_INT ? "an integer" : "a number",
                 k->lo, k->hi);
        return fail(x, "%s%s", k->key, what);
    }
    if (k->type == T_INT)
        *(int *)base = (int)d;
    else
        *(double *)base = d;
    return 1;
}

static int on_key(void *user, const char *section, const char *key, const char *value)
{
    load_ctx *x = user;
    gd_config *c = x->c;
    gd_part *p = part_of(c, section);
    if (p) {
        for (int i = 0; i < p->kv.n; i++) /* the last would win without a word: refuse */
            if (!strcmp(p->kv.key[i], key))
                return fail(x, "duplicate key '%s' in [%s] (first set at %s)", key, section, p->kv.origin[i]);
        if (!strcmp(key, "driver")) {
            if (p->origin[0])
                return fail(x, "duplicate key 'driver' in [%s] (first set at %s)", section, p->origin);
            if (!*value || strlen(value) >= sizeof p->driver)
                return fail(x, "driver needs a value");
            snprintf(p->driver, sizeof p->driver, "%s", value);
            snprintf(p->origin, sizeof p->origin, "%s:%d", c->path, x->line);
            return 1;
        }
        char origin[GD_PATH + 16];
        snprintf(origin, sizeof origin, "%s:%d", c->path, x->line);
        const char *k = keep(c, key), *v = keep(c, value), *o = keep(c, origin);
        if (!k || !v || !o)
            return fail(x, "out of memory");
        if (drv_kv_add(&p->kv, k, v))
            return fail(x, "too many keys in [%s]", section);
        p->kv.origin[p->kv.n - 1] = o;
        return 1;
    }
    int known_section = 0;
    for (size_t i = 0; i < sizeof keys / sizeof keys[0]; i++) {
        if (strcmp(keys[i].section, section))
            continue;
        known_section = 1;
        if (strcmp(keys[i].key, key))
            continue;
        if (x->set_at[i])
            return fail(x, "duplicate key '%s' in [%s] (first set at line %d)", key, section, x->set_at[i]);
        x->set_at[i] = x->line;
        return set_fixed(x, &keys[i], value);
    }
    if (!known_section)
        return fail(x, "unknown section [%s]", section);
    return fail(x, "unknown key '%s' in [%s]", key, section);
}

/* A reader that counts lines for on_key's messages. */
typedef struct {
    FILE *f;
    const char *text;
    load_ctx *x;
} line_reader;

static int at_end(line_reader *r)
{
    if (!r->f)
        return !*r->text;
    int ch = getc(r->f);
    if (ch == EOF)
        return 1;
    ungetc(ch, r->f);
    return 0;
}

static char *read_line(char *str, int num, void *stream)
{
    line_reader *r = stream;
    char *got;
    if (r->f)
        got = fgets(str, num, r->f);
    else if (!*r->text)
        got = NULL;
    else {
        const char *nl = strchr(r->text, '\n');
        size_t n = nl ? (size_t)(nl - r->text) + 1 : strlen(r->text);
        if (n > (size_t)num - 1)
            n = (size_t)num - 1;
        memcpy(str, r->text, n);
        str[n] = '\0';
        r->text += n;
        got = str;
    }
    if (!got)
        return NULL;
    r->x->line++;
    /* what inih would take for a garbled line, said as what it is */
    size_t len = strlen(got);
    if (r->x->line == 1 && len >= 2 && (((unsigned char)got[0] == 0xFF && (unsigned char)got[1] == 0xFE) ||
                                        ((unsigned char)got[0] == 0xFE && (unsigned char)got[1] == 0xFF))) {
        fail(r->x, "the file is UTF-16 (it starts with a UTF-16 byte-order mark): save it as UTF-8");
        return NULL;
    }
    if (r->x->line > 1 && strstr(got, "\xEF\xBB\xBF")) {
        fail(r->x, "a byte-order mark inside the file (were two files joined?): remove it");
        return NULL;
    }
    if (len == (size_t)num - 1 && got[len - 1] != '\n' && !at_end(r)) {
        fail(r->x, "the line is longer than %d characters", num - 2);
        return NULL;
    }
    return got;
}

/* The driver of a part, checked in check-only mode, then its unread keys. */
static int check_part(gd_part *p, char *err, size_t errlen, const char *path)
{
    gd_part_kind kind;
    if (gd_part_kind_of(p->name, &kind)) {
        snprintf(err, errlen, "%s: [%s] is not an instrument part", path, p->name);
        return -1;
    }
    char names[64];
    gd_backend_names(kind, names, sizeof names);
    if (!p->driver[0]) {
        snprintf(err, errlen, "%s: [%s] needs driver = (%s)", path, p->name, names);
        return -1;
    }
    const gd_backend *b = gd_backend_find(kind, p->driver);
    if (!b) {
        snprintf(err, errlen, "%s: [%s] driver = '%s' is not %s %s driver (%s)", p->origin, p->name, p->driver,
                 kind == GD_KIND_IO ? "an" : "a", gd_part_kind_name(kind), names);
        return -1;
    }
    unsigned char used[DRV_KV_MAX] = {0};
    drv_kv kv = p->kv;
    kv.used = used;
    kv.check_only = 1;
    int rc = -1;
    drv_stage st;
    drv_detector det;
    drv_io io;
    switch (kind) {
    case GD_KIND_STAGE:
        rc = b->stage(&kv, &st, err, errlen);
        break;
    case GD_KIND_DETECTOR:
        rc = b->detector(&kv, &det, err, errlen);
        break;
    case GD_KIND_IO:
        rc = b->io(&kv, &io, err, errlen);
        break;
    }
    if (rc) {
        if (strncmp(err, path, strlen(path))) { /* name the file when the driver could not */
            char inner[GD_ERRLEN];
            snprintf(inner, sizeof inner, "%s", err);
            snprintf(err, errlen, "%s: %s", path, inner);
        }
        return -1;
    }
    for (int i = 0; i < kv.n; i++)
        if (!used[i]) {
            snprintf(err, errlen, "%s: unknown key '%s' in [%s] (driver %s)", kv.origin[i], kv.key[i], p->name,
                     p->driver);
            return -1;
        }
    return 0;
}

static int one_of(const char *v, const char *const *set)
{
    for (; *set; set++)
        if (!strcmp(v, *set))
            return 1;
    return 0;
}

int gd_config_fit_model_ok(const char *model)
{
    static const char *const models[] = {"auto", "off", NULL};
    return one_of(model, models) || sim_family_find(model);
}

const char *gd_config_fit_models(char *buf, size_t len)
{
    char families[128];
    snprintf(buf, len, "auto, off or a family: %s", sim_family_list(families, sizeof families, ", "));
    return buf;
}

int gd_config_fit_hybrid_ok(const char *hybrid)
{
    static const char *const hybrids[] = {"auto", "off", "2", "4", "8", NULL};
    return one_of(hybrid, hybrids);
}

static int check_whole(gd_config *c, char *err, size_t errlen)
{
    if (c->scan.from_deg >= c->scan.to_deg) {
        snprintf(err, errlen, "%s: [scan] from_deg %g must be below to_deg %g", c->path, c->scan.from_deg,
                 c->scan.to_deg);
        return -1;
    }
    if (!gd_config_fit_model_ok(c->fit_model)) {
        char models[160];
        snprintf(err, errlen, "%s: [daemon] fit_model = '%s' (%s)", c->path, c->fit_model,
                 gd_config_fit_models(models, sizeof models));
        return -1;
    }
    if (!gd_config_fit_hybrid_ok(c->fit_hybrid)) {
        snprintf(err, errlen, "%s: [daemon] fit_hybrid = '%s' (auto, off, 2, 4 or 8)", c->path, c->fit_hybrid);
        return -1;
    }
    gd_part *parts[] = {&c->stage_sample, &c->stage_detector, &c->detector, &c->io};
    for (int i = 0; i < 4; i++)
        if (check_part(parts[i], err, errlen, c->path))
            return -1;
    return 0;
}

int gd_config_load(gd_config *c, const char *path, const char *text, char *err, size_t errlen)
{
    defaults(c);
    snprintf(c->path, sizeof c->path, "%s", path);
    load_ctx x = {.c = c, .err = err, .errlen = errlen};
    line_reader r = {NULL, text, &x};
    struct stat st;
    if (!text && stat(path, &st) == 0 && S_ISDIR(st.st_mode)) {
        snprintf(err, errlen, "%s: is a directory, not a config file", path);
        return -1;
    }
    if (!text && !(r.f = fopen(path, "r"))) {
        snprintf(err, errlen, "%s: %s", path, strerror(errno));
        return -1;
    }
    int rc = ini_parse_stream(read_line, &r, on_key, &x);
    if (r.f)
        fclose(r.f);
    if (rc > 0 && !x.failed)
        snprintf(err, errlen, "%s:%d: not a key = value line or [section]", path, rc);
    if (rc || x.failed || check_whole(c, err, errlen)) {
        gd_config_free(c);
        return -1;
    }
    return 0;
}

void gd_config_free(gd_config *c)
{
    for (int i = 0; i < c->n_pool; i++)
        free(c->pool[i]);
    free(c->pool);
    c->pool = NULL;
    c->n_pool = 0;
}
