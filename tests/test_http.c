/* test_http.c - goniod's HTTP API in process (the daemon on the mock lab
 * and the server on a free loopback port, a libcurl client): every route,
 * every kind of bad request with its 4xx and JSON error, the token, a
 * whole scan over HTTP whose points CSV (read back by gonio fit's own
 * reader), BSDF downloads, curves, fit and /metrics (checked line by line
 * against the Prometheus text format) are examined, and a bounded load
 * (ab) during a scan that leaves its stored result bit for bit the same
 * as without load. */
#include <ctype.h>
#include <fcntl.h>
#include <curl/curl.h>
#include <jansson.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmocka.h>

#include "tmpdir.h"

#include "daemon.h"
#include "http.h"
#include "measure_csv.h"
#include "store.h"

static char dir[64];

typedef struct {
    gd_config cfg;
    gd_daemon *d;
    gd_http *h;
    char base[64], token[128], db[128];
} server;

static const char request[] =
    "{\"sample\": {\"name\": \"http plate\", \"n\": 1.5, \"thickness_mm\": 2}, \"incidences\": [0, 45],"
    " \"averaging\": 4, \"grid\": {\"from_deg\": -60, \"to_deg\": 60, \"near_step_deg\": 2, \"far_step_deg\": 10,"
    " \"near_width_deg\": 6}}";

static int start_server(server *s, const char *fit_model, int read_token)
{
    static int k;
    char text[4096], err[GD_ERRLEN];
    snprintf(s->db, sizeof s->db, "%s/h%d.db", dir, k);
    snprintf(text, sizeof text,
             "[daemon]\ndatabase = %s\nlog_level = 1\nfit_model = %s\nfit_hybrid = off\n"
             "[http]\naddress = 127.0.0.1\nport = 0\ntoken_file = %s/token%d\nread_requires_token = %d\n"
             "[scan]\nreference_averaging = 1000\n"
             "[stage.sample]\ndriver = mock\nspeed = 5000\naccel = 50000\ntime_scale = 100\nsettle_s = 0\n"
             "[stage.detector]\ndriver = mock\nmin_deg = -175\nmax_deg = 175\nspeed = 5000\naccel = 50000\n"
             "time_scale = 100\nsettle_s = 0\n"
             "[detector]\ndriver = mock\nndf = gauss:sigma=10\ndivergence_deg = 0.1\nseed = 11\n"
             "[io]\ndriver = mock\n",
             s->db, fit_model, dir, k, read_token);
    k++;
    if (gd_config_load(&s->cfg, "http.ini", text, err, sizeof err) || gd_daemon_open(&s->d, &s->cfg, err, sizeof err) ||
        gd_http_start(&s->h, s->d, &s->cfg, err, sizeof err)) {
        print_error("%s\n", err);
        return -1;
    }
    snprintf(s->base, sizeof s->base, "http://127.0.0.1:%d", gd_http_port(s->h));
    int shared;
    return gd_token_read(s->cfg.token_file, s->token, sizeof s->token, &shared, err, sizeof err);
}

static void stop_server(server *s)
{
    gd_http_stop(s->h);
    gd_daemon_wait_idle(s->d, 600);
    assert_int_equal(gd_daemon_close(s->d, 60), 0);
    gd_config_free(&s->cfg);
}

typedef struct {
    long code;
    char *body;
    size_t len;
    char disposition[256], type[128], allow[64], auth[128];
} response;

static size_t on_body(char *p, size_t size, size_t n, void *ctx)
{
    response *r = ctx;
    char *q = realloc(r->body, r->len + size * n + 1);
    if (!q)
        return 0;
    memcpy(q + r->len, p, size * n);
    r->body = q;
    r->len += size * n;
    r->body[r->len] = '\0';
    return size * n;
}

static size_t on_header(char *p, size_t size, size_t n, void *ctx)
{
    response *r = ctx;
    size_t len = size * n;
    static const struct {
        const char *name;
        size_t off, size;
    } want[] = {{"content-disposition:", offsetof(response, disposition), sizeof((response *)0)->disposition},
                {"content-type:", offsetof(response, type), sizeof((response *)0)->type},
                {"allow:", offsetof(response, allow), sizeof((response *)0)->allow},
                {"www-authenticate:", offsetof(response, auth), sizeof((response *)0)->auth}};
    for (size_t k = 0; k < 4; k++) {
        size_t m = strlen(want[k].name);
        if (len > m && !strncasecmp(p, want[k].name, m)) {
            char *dst = (char *)r + want[k].off;
            snprintf(dst, want[k].size, "%.*s", (int)(len - m), p + m);
            dst[strcspn(dst, "\r\n")] = '\0';
        }
    }
    return len;
}

/* One request; token NULL: none. body NULL for GET. */
static response http(const server *s, const char *method, const char *path, const char *token, const char *body,
                     long body_len)
{
    response r = {0};
    CURL *c = curl_easy_init();
    char url[512], auth[256];
    snprintf(url, sizeof url, "%s%s", s->base, path);
    struct curl_slist *hdr = NULL;
    if (token) {
        snprintf(auth, sizeof auth, "Authorization: Bearer %s", token);
        hdr = curl_slist_append(hdr, auth);
    }
    curl_easy_setopt(c, CURLOPT_URL, url);
    curl_easy_setopt(c, CURLOPT_HTTPHEADER, hdr);
    curl_easy_setopt(c, CURLOPT_WRITEFUNCTION, on_body);
    curl_easy_setopt(c, CURLOPT_WRITEDATA, &r);
    curl_easy_setopt(c, CURLOPT_HEADERFUNCTION, on_header);
    curl_easy_setopt(c, CURLOPT_HEADERDATA, &r);
    curl_easy_setopt(c, CURLOPT_TIMEOUT, 30L);
    curl_easy_setopt(c, CURLOPT_CUSTOMREQUEST, method);
    if (!strcmp(method, "HEAD"))
        curl_easy_setopt(c, CURLOPT_NOBODY, 1L); /* a HEAD answer has no body to wait for */
    if (body) {
        curl_easy_setopt(c, CURLOPT_POSTFIELDS, body);
        curl_easy_setopt(c, CURLOPT_POSTFIELDSIZE, body_len >= 0 ? body_len : (long)strlen(body));
    }
    CURLcode rc = curl_easy_perform(c);
    if (rc != CURLE_OK)
        fail_msg("%s %s: no answer (%s)", method, path, curl_easy_strerror(rc));
    curl_easy_getinfo(c, CURLINFO_RESPONSE_CODE, &r.code);
    curl_slist_free_all(hdr);
    curl_easy_cleanup(c);
    return r;
}

/* The reply is code with a JSON body; returns the body (caller frees). */
static json_t *expect(response r, long code, const char *what)
{
    if (r.code != code)
        fail_msg("%s: %ld (want %ld): %s", what, r.code, code, r.body ? r.body : "");
    json_t *o = r.body ? json_loads(r.body, 0, NULL) : NULL;
    free(r.body);
    if (!o)
        fail_msg("%s: the body is not JSON", what);
    if (code >= 400 && !json_is_string(json_object_get(o, "error")))
        fail_msg("%s: a %ld without {\"error\": ...}", what, code);
    return o;
}

static void expect_error(response r, long code, const char *what)
{
    json_decref(expect(r, code, what));
}

static long status_done(const server *s, char *state)
{
    json_t *o = expect(http(s, "GET", "/api/v1/status", NULL, NULL, 0), 200, "status");
    json_t *scan = json_object_get(o, "scan");
    snprintf(state, 16, "%s", json_is_object(scan) ? json_string_value(json_object_get(scan, "state")) : "none");
    long done = (long)json_integer_value(json_object_get(json_object_get(o, "progress"), "done"));
    json_decref(o);
    return done;
}

/* A reader never sees a finished fit of a scan still "fitting": not in the
 * status (one lock), not in the scan's record (one transaction). The e2e
 * test once read that in-between state on a slow machine. The status's fit
 * iteration only grows while the fit runs. */
static void fit_and_state_agree(const server *s, long id, long *iteration)
{
    json_t *o = expect(http(s, "GET", "/api/v1/status", NULL, NULL, 0), 200, "status");
    json_t *fit = json_object_get(o, "fit"), *scan = json_object_get(o, "scan");
    const char *fs = json_string_value(json_object_get(fit, "state"));
    long it = (long)json_integer_value(json_object_get(fit, "iteration"));
    if (!strcmp(fs, "running")) { /* counted up while it runs, never back */
        assert_true(it >= *iteration);
        *iteration = it;
    }
    if (json_integer_value(json_object_get(fit, "scan")) == id && (!strcmp(fs, "done") || !strcmp(fs, "failed")))
        assert_string_equal(json_string_value(json_object_get(scan, "state")), "done");
    json_decref(o);
    char path[64];
    snprintf(path, sizeof path, "/api/v1/scans/%ld", id);
    o = expect(http(s, "GET", path, NULL, NULL, 0), 200, "scan");
    if (json_is_string(json_object_get(o, "fit_status")))
        assert_string_equal(json_string_value(json_object_get(o, "state")), "done");
    json_decref(o);
}

static void bad_requests_get_4xx_with_json(void **st)
{
    (void)st;
    server s;
    assert_int_equal(start_server(&s, "off", 0), 0);
    char path[160];
    struct stat sb;
    assert_int_equal(stat(s.cfg.token_file, &sb), 0);
    assert_int_equal(sb.st_mode & 0777, 0600);
    response r = http(&s, "GET", "/", NULL, NULL, 0);
    assert_int_equal(r.code, 200);
    assert_non_null(strstr(r.type, "text/html"));
    /* the page is whole: its plotting library inlined with its licence,
     * nothing to load from anywhere else */
    assert_non_null(strstr(r.body, "id=\"plot-T\""));
    assert_non_null(strstr(r.body, "var uPlot=function()"));
    assert_non_null(strstr(r.body, "Copyright (c) 2022 Leon Sorokin"));
    assert_null(strstr(r.body, "<!-- include"));
    for (const char *p = r.body; (p = strstr(p, "http")); p++) /* URLs only in comments and the licence */
        if (!strncmp(p, "http://", 7) || !strncmp(p, "https://", 8))
            assert_true(strncmp(p - 5, "src=\"", 5) && strncmp(p - 6, "href=\"", 6) && strncmp(p - 4, "url(", 4));
    free(r.body);
    json_t *o = expect(http(&s, "GET", "/api/v1/status", NULL, NULL, 0), 200, "status");
    assert_string_equal(json_string_value(json_object_get(o, "state")), "idle");
    assert_true(json_is_null(json_object_get(o, "scan")));
    json_t *mock = json_object_get(json_object_get(o, "lab"), "mock");
    for (int i = 0; i < GD_PARTS; i++) /* the test lab is all mock */
        assert_true(json_is_true(json_object_get(mock, gd_lab_part_names[i])));
    json_decref(o);
    expect_error(http(&s, "GET", "/api/v1/nothing", NULL, NULL, 0), 404, "unknown route");
    expect_error(http(&s, "GET", "/etc/passwd", NULL, NULL, 0), 404, "a file path");
    expect_error(http(&s, "GET", "/../../etc/passwd", NULL, NULL, 0), 404, "a climbing path");
    expect_error(http(&s, "GET", "/api/v1/scans/1/x/y/z/w", NULL, NULL, 0), 404, "too deep");
    r = http(&s, "DELETE", "/api/v1/status", NULL, NULL, 0);
    assert_string_equal(r.allow, " GET");
    expect_error(r, 405, "wrong method");
    expect_error(http(&s, "GET", "/api/v1/scans/1/pause", NULL, NULL, 0), 405, "GET of a control");
    expect_error(http(&s, "GET", "/api/v1/scans/abc", NULL, NULL, 0), 400, "bad id");
    expect_error(http(&s, "GET", "/api/v1/scans/-3", NULL, NULL, 0), 400, "negative id");
    expect_error(http(&s, "GET", "/api/v1/scans/99999999999999999999", NULL, NULL, 0), 400, "huge id");
    expect_error(http(&s, "GET", "/api/v1/scans/7", NULL, NULL, 0), 404, "no such scan");
    expect_error(http(&s, "GET", "/api/v1/scans/7/points", NULL, NULL, 0), 404, "points of no scan");
    expect_error(http(&s, "GET", "/api/v1/scans?limit=abc", NULL, NULL, 0), 400, "bad limit");
    expect_error(http(&s, "GET", "/api/v1/scans?limit=1000", NULL, NULL, 0), 400, "limit too big");
    r = http(&s, "POST", "/api/v1/scans", NULL, request, -1);
    assert_non_null(strstr(r.auth, "Bearer"));
    expect_error(r, 401, "no token");
    expect_error(http(&s, "POST", "/api/v1/scans", "not-the-token-at-all", request, -1), 401, "wrong token");
    expect_error(http(&s, "POST", "/api/v1/scans", s.token, "{\"sample\": ", -1), 400, "malformed body");
    expect_error(http(&s, "POST", "/api/v1/scans", s.token, "{\"sample\": {}, \"x\": 1}", -1), 400, "unknown field");
    expect_error(http(&s, "POST", "/api/v1/scans", s.token, "", 0), 400, "empty body");
    char nul[] = "{\"sample\"\0: 1}";
    expect_error(http(&s, "POST", "/api/v1/scans", s.token, nul, sizeof nul - 1), 400, "a NUL in the body");
    size_t big = 70000;
    char *huge = malloc(big + 1);
    memset(huge, ' ', big);
    huge[big] = '\0';
    expect_error(http(&s, "POST", "/api/v1/scans", s.token, huge, (long)big), 413, "oversized body");
    free(huge);
    expect_error(http(&s, "POST", "/api/v1/scans/5/pause", s.token, "", 0), 404, "pause of no scan");
    o = expect(http(&s, "POST", "/api/v1/scans", s.token, request, -1), 202, "start");
    long id = (long)json_integer_value(json_object_get(o, "id"));
    json_decref(o);
    assert_true(id > 0);
    expect_error(http(&s, "POST", "/api/v1/scans", s.token, request, -1), 409, "a second scan");
    snprintf(path, sizeof path, "/api/v1/scans/%ld/resume", id);
    expect_error(http(&s, "POST", path, s.token, "", 0), 409, "resume of a running scan");
    snprintf(path, sizeof path, "/api/v1/scans/%ld/bsdf?format=ssdd", id);
    expect_error(http(&s, "GET", path, NULL, NULL, 0), 404, "bsdf before a fit");
    snprintf(path, sizeof path, "/api/v1/scans/%ld/bsdf?format=obj", id);
    expect_error(http(&s, "GET", path, NULL, NULL, 0), 400, "bsdf of a bad format");
    snprintf(path, sizeof path, "/api/v1/scans/%ld/points?format=xml", id);
    expect_error(http(&s, "GET", path, NULL, NULL, 0), 400, "points of a bad format");
    snprintf(path, sizeof path, "/api/v1/scans/%ld/abort", id);
    expect_error(http(&s, "POST", path, NULL, "", 0), 401, "abort without the token");
    json_decref(expect(http(&s, "POST", path, s.token, "", 0), 202, "abort"));
    gd_daemon_wait_idle(s.d, 60);
    expect_error(http(&s, "POST", path, s.token, "", 0), 409, "abort of an aborted scan");
    /* random paths, methods, queries and bodies: a 2xx or 4xx every time,
     * and the server still answers afterwards */
    static const char *const segs[] = {"api", "v1", "scans", "status", "1", "2", "0", "-1", "abc", "points",
                                       "curves", "fit", "face", "defaults", "bsdf", "pause", "resume", "abort", "..", "%00", "metrics",
                                       "", "%2e%2e", "scans?limit=2", "x%20y"};
    static const char *const verbs[] = {"GET", "POST", "PUT", "DELETE", "HEAD", "PATCH", "OPTIONS"};
    static const char *const queries[] = {"", "?format=csv", "?format=ssdd&dir=up", "?limit=-1", "?offset=9e99",
                                          "?format=zemax&dir=glass-air&type=btdf", "?a=%ff%fe"};
    unsigned long long x = 88172645463325252ull;
    for (int k = 0; k < 400; k++) {
        char p[256] = "";
        x ^= x << 13, x ^= x >> 7, x ^= x << 17;
        int depth = 1 + (int)(x % 6);
        for (int i = 0; i < depth; i++) {
            x ^= x << 13, x ^= x >> 7, x ^= x << 17;
            strcat(p, "/");
            strcat(p, segs[x % (sizeof segs / sizeof segs[0])]);
        }
        strcat(p, queries[(x >> 20) % (sizeof queries / sizeof queries[0])]);
        const char *verb = verbs[(x >> 30) % (sizeof verbs / sizeof verbs[0])];
        char body[64];
        for (size_t i = 0; i < sizeof body; i++)
            body[i] = (char)(x >> (i % 56));
        int with_token = (x >> 40) & 1;
        r = http(&s, verb, p, with_token ? s.token : NULL, strcmp(verb, "GET") ? body : NULL, sizeof body);
        if (!(r.code >= 200 && r.code < 500))
            fail_msg("%s %s: %ld %s", verb, p, r.code, r.body ? r.body : "");
        free(r.body);
    }
    json_decref(expect(http(&s, "GET", "/api/v1/status", NULL, NULL, 0), 200, "status after the noise"));
    stop_server(&s);
    /* reads can be made to need the token */
    assert_int_equal(start_server(&s, "off", 1), 0);
    expect_error(http(&s, "GET", "/api/v1/status", NULL, NULL, 0), 401, "read without the token");
    expect_error(http(&s, "GET", "/api/v1/scans/1/curves", NULL, NULL, 0), 401, "curves without the token");
    json_decref(expect(http(&s, "GET", "/api/v1/status", s.token, NULL, 0), 200, "read with the token"));
    /* but the page, which holds no data, opens without it: a browser sends
     * no header on a navigation, and the page then reads with the token
     * pasted into it */
    r = http(&s, "GET", "/", NULL, NULL, 0);
    assert_int_equal(r.code, 200);
    free(r.body);
    stop_server(&s);
}

/* Every line is a comment (# HELP / # TYPE name type) or a sample of a
 * family declared before it: name{label="v",...} number. */
static void check_prometheus(const char *text)
{
    char families[64][64];
    int nf = 0, samples = 0;
    const char *p = text;
    while (*p) {
        const char *e = strchr(p, '\n');
        if (!e)
            fail_msg("metrics: the last line has no newline");
        char line[512];
        snprintf(line, sizeof line, "%.*s", (int)(e - p), p);
        p = e + 1;
        char name[64], type[32];
        if (!strncmp(line, "# HELP ", 7))
            continue;
        if (!strncmp(line, "# TYPE ", 7)) {
            if (sscanf(line + 7, "%63s %31s", name, type) != 2 ||
                (strcmp(type, "gauge") && strcmp(type, "counter")))
                fail_msg("metrics: bad TYPE line '%s'", line);
            snprintf(families[nf++], 64, "%s", name);
            continue;
        }
        size_t k = 0;
        while (isalnum((unsigned char)line[k]) || line[k] == '_' || line[k] == ':')
            k++;
        snprintf(name, sizeof name, "%.*s", (int)k, line);
        int declared = 0;
        for (int i = 0; i < nf; i++)
            declared |= !strcmp(families[i], name);
        if (!k || !declared)
            fail_msg("metrics: '%s' is not a sample of a declared family", line);
        const char *v = line + k;
        if (*v == '{') {
            const char *close = strchr(v, '}');
            if (!close || !strstr(v, "=\""))
                fail_msg("metrics: bad labels in '%s'", line);
            v = close + 1;
        }
        char *end;
        if (*v != ' ' || (strtod(v + 1, &end), *end) || end == v + 1)
            fail_msg("metrics: bad value in '%s'", line);
        samples++;
    }
    assert_true(samples > 20);
}

static double metric(const char *text, const char *sample)
{
    char line[160];
    snprintf(line, sizeof line, "\n%s ", sample); /* a sample line, not its HELP */
    const char *p = strstr(text, line);
    if (!p)
        fail_msg("metrics: no %s", sample);
    return atof(p + strlen(line));
}

/* The scan's stored points, as text, for a bit-for-bit comparison. */
static void points_of(const char *db, char **out)
{
    gd_store *st;
    char err[GD_ERRLEN];
    json_t *o;
    if (gd_store_open(&st, db, err, sizeof err) || gd_store_points_json(st, 1, &o, err, sizeof err))
        fail_msg("%s", err);
    gd_store_close(st);
    json_t *a = json_object_get(o, "points"), *p;
    size_t i;
    json_array_foreach(a, i, p) json_object_del(p, "time"); /* only the clock may differ */
    *out = json_dumps(a, JSON_COMPACT);
    json_decref(o);
}

/* How many points of scan id's curves carry the running estimate's value
 * now (each curve's "running" as long as its theta_s). */
static long running_values(const server *s, long id)
{
    char path[64];
    snprintf(path, sizeof path, "/api/v1/scans/%ld/curves", id);
    json_t *o = expect(http(s, "GET", path, NULL, NULL, 0), 200, "curves while measuring"), *c;
    long n = 0;
    size_t i;
    json_array_foreach(json_object_get(o, "curves"), i, c)
    {
        json_t *run = json_object_get(c, "running");
        assert_int_equal(json_array_size(run), json_array_size(json_object_get(c, "theta_s")));
        assert_int_equal(json_array_size(json_object_get(c, "why")), json_array_size(run));
        for (size_t k = 0; k < json_array_size(run); k++)
            if (json_is_number(json_array_get(run, k))) {
                assert_true(json_number_value(json_array_get(run, k)) >= 0);
                n++;
            }
    }
    json_decref(o);
    return n;
}

/* The angle (deg) where a curve of the face's in-plane BSDF peaks. */
static double peak_at(json_t *theta, json_t *v)
{
    size_t best = 0;
    for (size_t k = 1; k < json_array_size(v); k++)
        if (json_number_value(json_array_get(v, k)) > json_number_value(json_array_get(v, best)))
            best = k;
    return json_number_value(json_array_get(theta, best));
}

/* /face against closed forms: the density is normalised (2 pi times the
 * integral of D cos sin over the tilt is 1), a lossless interface at
 * normal incidence from the air reflects Fresnel's 4 % and scatters at
 * most all of the light, and the in-plane lobes peak in the mirror and
 * Snell directions (a scan without a fit: a_scan_over_http). */
static void face_over_http(const server *s, long id)
{
    char path[64];
    snprintf(path, sizeof path, "/api/v1/scans/%ld/face", id);
    json_t *o = expect(http(s, "GET", path, NULL, NULL, 0), 200, "face");
    json_t *d = json_object_get(o, "density"), *t = json_object_get(d, "tilt_deg"), *v = json_object_get(d, "D");
    double norm = 0;
    for (size_t k = 1; k < json_array_size(t); k++) { /* trapezoids */
        double a = json_number_value(json_array_get(t, k - 1)) * M_PI / 180, b = json_number_value(json_array_get(t, k)) * M_PI / 180;
        double fa = json_number_value(json_array_get(v, k - 1)) * cos(a) * sin(a),
               fb = json_number_value(json_array_get(v, k)) * cos(b) * sin(b);
        norm += 0.5 * (b - a) * (fa + fb);
    }
    print_message("face: 2 pi int D cos sin = %.5f; nodes %zu\n", 2 * M_PI * norm,
                  json_array_size(json_object_get(d, "nodes")));
    assert_true(fabs(2 * M_PI * norm - 1) < 2e-3);
    json_t *tis = json_object_get(o, "tis"), *air = json_object_get(tis, "air-glass");
    assert_true(json_number_value(json_array_get(json_object_get(tis, "theta_i"), 0)) == 0);
    double r0 = json_number_value(json_array_get(json_object_get(air, "brdf"), 0)),
           t0 = json_number_value(json_array_get(json_object_get(air, "btdf"), 0)), f0 = 0.04; /* ((n-1)/(n+1))^2 */
    print_message("face TIS at normal from the air: R %.5f (Fresnel %.3f), T %.5f, R + T %.5f\n", r0, f0, t0, r0 + t0);
    assert_true(fabs(r0 - f0) < 0.004 && r0 + t0 <= 1.0 + 1e-6 && r0 + t0 > 0.95);
    /* at 30 deg from the air: in the mirror direction the half vector is
     * the normal, so the BRDF is D(0) F(30) G1^2 / (4 cos^2 30) (G1 within
     * 1e-4 of 1 for sigma 10 at 30 deg); the lobe peaks at or beyond the
     * mirror (1 / cos o), and the BTDF near Snell's direction */
    json_t *in = json_object_get(o, "inplane"), *theta = json_object_get(in, "theta_deg");
    json_t *c30 = json_array_get(json_object_get(json_object_get(in, "curves"), "air-glass"), 1);
    assert_true(json_number_value(json_object_get(c30, "theta_i")) == 30);
    size_t at = 0;
    while (at < json_array_size(theta) && json_number_value(json_array_get(theta, at)) != -30)
        at++;
    double ci = cos(30 * M_PI / 180), ct = sqrt(1 - pow(sin(30 * M_PI / 180) / 1.5, 2));
    double rs = (ci - 1.5 * ct) / (ci + 1.5 * ct), rp = (1.5 * ci - ct) / (1.5 * ci + ct), fr = (rs * rs + rp * rp) / 2;
    double closed = json_number_value(json_array_get(v, 0)) * fr / (4 * ci * ci),
           got = json_number_value(json_array_get(json_object_get(c30, "air"), at));
    double mirror = peak_at(theta, json_object_get(c30, "air")), snell = peak_at(theta, json_object_get(c30, "glass"));
    double want = -asin(sin(30 * M_PI / 180) / 1.5) * 180 / M_PI;
    print_message("face in-plane at 30 deg from the air: BRDF at the mirror %.5g (closed form %.5g), peaks at %.1f; "
                  "BTDF peaks at %.1f (Snell %.2f)\n", got, closed, mirror, snell, want);
    assert_true(fabs(got / closed - 1) < 1e-3);
    assert_true(mirror <= -30 && mirror > -50 && fabs(snell - want) <= 2);
    json_decref(o);
}

/* /defaults: the config's [scan] defaults as a request without a sample. */
static void defaults_over_http(const server *s)
{
    json_t *o = expect(http(s, "GET", "/api/v1/defaults", NULL, NULL, 0), 200, "defaults");
    json_t *r = json_object_get(o, "request"), *inc = json_object_get(r, "incidences");
    assert_null(json_object_get(r, "sample"));
    assert_int_equal(json_array_size(inc), s->cfg.scan.n_incidence);
    for (int k = 0; k < s->cfg.scan.n_incidence; k++)
        assert_true(json_number_value(json_array_get(inc, (size_t)k)) == s->cfg.scan.incidence[k]);
    assert_int_equal(json_integer_value(json_object_get(r, "averaging")), s->cfg.scan.averaging);
    json_decref(o);
}

static void a_scan_over_http(void **st)
{
    (void)st;
    server s;
    assert_int_equal(start_server(&s, "gauss", 0), 0);
    json_t *o = expect(http(&s, "POST", "/api/v1/scans", s.token, request, -1), 202, "start");
    long id = (long)json_integer_value(json_object_get(o, "id"));
    json_decref(o);
    char state[16], path[200];
    /* no face before a fit, nor of a scan that is not there: 404s that say which */
    snprintf(path, sizeof path, "/api/v1/scans/%ld/face", id);
    response nf = http(&s, "GET", path, NULL, NULL, 0);
    assert_int_equal(nf.code, 404);
    assert_non_null(strstr(nf.body, "has no fit yet"));
    free(nf.body);
    nf = http(&s, "GET", "/api/v1/scans/99/face", NULL, NULL, 0);
    assert_int_equal(nf.code, 404);
    assert_non_null(strstr(nf.body, "no scan 99"));
    free(nf.body);
    long seen = -1, advanced = 0, iteration = 0, running = 0, polls = 0;
    double end = drv_now() + 600;
    for (;;) { /* poll as a client would */
        long done = status_done(&s, state);
        advanced += done > seen && seen >= 0;
        seen = done;
        fit_and_state_agree(&s, id, &iteration);
        if (!strcmp(state, "measuring") && polls++ % 5 == 0)
            running += running_values(&s, id);
        if (!strcmp(state, "done") || !strcmp(state, "failed") || drv_now() > end)
            break;
        drv_sleep(0.05);
    }
    assert_string_equal(state, "done");
    assert_true(advanced >= 3); /* progress moved while it ran */
    print_message("the running estimate's values on /curves while measuring: %ld\n", running);
    assert_true(running > 0);
    gd_daemon_wait_idle(s.d, 600);
    /* the fit */
    snprintf(path, sizeof path, "/api/v1/scans/%ld/fit", id);
    o = expect(http(&s, "GET", path, NULL, NULL, 0), 200, "fit");
    double sigma = json_number_value(json_object_get(json_object_get(json_object_get(o, "params"), "sigma"), "value"));
    print_message("fit over HTTP: sigma %.4f (true 10), status %s\n", sigma,
                  json_string_value(json_object_get(o, "status")));
    assert_true(fabs(sigma - 10) < 0.1);
    assert_int_equal(json_array_size(json_object_get(o, "files")), 6);
    /* the stored result says how far off the engine is on this scene
     * (fit_engine_check's default) */
    json_t *ee = json_object_get(json_object_get(json_object_get(json_object_get(o, "result"), "selection"), "engine"),
                                 "error_vs_x2");
    assert_true(json_is_number(ee));
    print_message("engine error on the fit: %.4f %% of peak\n", 100 * json_number_value(ee));
    assert_true(json_number_value(ee) > 0.0 && json_number_value(ee) < 0.01);
    /* the status ends on the result's iterations */
    long iterations = (long)json_integer_value(json_object_get(json_object_get(o, "result"), "iterations"));
    json_decref(o);
    o = expect(http(&s, "GET", "/api/v1/status", NULL, NULL, 0), 200, "status after the fit");
    assert_true(json_is_null(json_object_get(o, "adaptive"))); /* a fixed grid */
    print_message("fit: %ld iterations; the status saw %ld while it ran\n", iterations, iteration);
    assert_true(iterations > 0 && iteration <= iterations);
    assert_int_equal(json_integer_value(json_object_get(json_object_get(o, "fit"), "iteration")), iterations);
    json_decref(o);
    /* points: JSON and CSV agree, and gonio fit's reader takes the CSV */
    snprintf(path, sizeof path, "/api/v1/scans/%ld/points", id);
    o = expect(http(&s, "GET", path, NULL, NULL, 0), 200, "points");
    size_t n_json = json_array_size(json_object_get(o, "points"));
    json_decref(o);
    snprintf(path, sizeof path, "/api/v1/scans/%ld/points?format=csv", id);
    response r = http(&s, "GET", path, NULL, NULL, 0);
    assert_int_equal(r.code, 200);
    assert_non_null(strstr(r.disposition, "scan1-points.csv"));
    char csv[128];
    snprintf(csv, sizeof csv, "%s/points.csv", dir);
    FILE *f = fopen(csv, "w");
    fwrite(r.body, 1, r.len, f);
    fclose(f);
    free(r.body);
    fit_obs *obs;
    size_t n;
    char err[GD_ERRLEN];
    if (measure_csv_read(csv, "T,R", &obs, &n, err, sizeof err))
        fail_msg("the points CSV does not read back: %s", err);
    assert_int_equal(n, n_json);
    free(obs);
    /* the BSDF files */
    static const char *const files[][2] = {{"format=ssdd&dir=air-glass", "VERSION 0.2"},
                                           {"format=ssdd&dir=glass-air", "VERSION 0.2"},
                                           {"format=zemax&dir=air-glass&type=brdf", "Source"},
                                           {"format=zemax&dir=glass-air&type=btdf", "Source"}};
    for (int k = 0; k < 4; k++) {
        snprintf(path, sizeof path, "/api/v1/scans/%ld/bsdf?%s", id, files[k][0]);
        r = http(&s, "GET", path, NULL, NULL, 0);
        assert_int_equal(r.code, 200);
        assert_non_null(strstr(r.disposition, "attachment; filename=\"scan1-http_plate-"));
        if (!strstr(r.body, files[k][1]))
            fail_msg("%s: no '%s'", files[k][0], files[k][1]);
        free(r.body);
    }
    /* curves: measured and simulated per incidence and side */
    snprintf(path, sizeof path, "/api/v1/scans/%ld/curves", id);
    o = expect(http(&s, "GET", path, NULL, NULL, 0), 200, "curves");
    json_t *curves = json_object_get(o, "curves"), *c;
    assert_int_equal(json_array_size(curves), 4);
    size_t i, total = 0;
    json_array_foreach(curves, i, c)
    {
        json_t *meas = json_object_get(c, "measured"), *sim = json_object_get(c, "simulated");
        assert_int_equal(json_array_size(meas), json_array_size(sim));
        total += json_array_size(meas);
        for (size_t k = 0; k < json_array_size(sim); k++)
            assert_true(json_is_number(json_array_get(sim, k)));
    }
    assert_int_equal(total, n_json);
    json_decref(o);
    face_over_http(&s, id);
    defaults_over_http(&s);
    /* scans list (with the fit's status, model and rms) and one scan */
    o = expect(http(&s, "GET", "/api/v1/scans?limit=5", NULL, NULL, 0), 200, "scans");
    assert_int_equal(json_integer_value(json_object_get(o, "total")), 1);
    json_t *row = json_array_get(json_object_get(o, "scans"), 0);
    assert_string_equal(json_string_value(json_object_get(row, "fit_model")), "gauss");
    assert_true(json_number_value(json_object_get(row, "fit_rms")) > 0.5 &&
                json_number_value(json_object_get(row, "fit_rms")) < 2);
    json_decref(o);
    snprintf(path, sizeof path, "/api/v1/scans/%ld", id);
    o = expect(http(&s, "GET", path, NULL, NULL, 0), 200, "scan");
    assert_string_equal(json_string_value(json_object_get(o, "state")), "done");
    assert_int_equal(json_array_size(json_object_get(o, "readings")), 2);
    assert_true(json_is_object(json_object_get(o, "request")));
    json_decref(o);
    /* metrics */
    r = http(&s, "GET", "/metrics", NULL, NULL, 0);
    assert_int_equal(r.code, 200);
    assert_non_null(strstr(r.type, "text/plain; version=0.0.4"));
    check_prometheus(r.body);
    assert_true(metric(r.body, "goniolab_scan_state{state=\"done\"}") == 1);
    assert_true(metric(r.body, "goniolab_points_measured_total") == (double)n_json);
    assert_true(metric(r.body, "goniolab_fit_rms") > 0);
    assert_true(metric(r.body, "goniolab_fit_iterations") > 0);
    assert_true(metric(r.body, "goniolab_http_requests_total{code=\"200\"}") > 10);
    free(r.body);
    stop_server(&s);
}

/* An adaptive scan as a client sees it: the status's adaptive object while
 * it runs and once it stopped (null for a fixed grid: a_scan_over_http),
 * the same on /metrics, the ETA's basis, and the points saying why each
 * was measured, their rounds those the status counted. */
static void an_adaptive_scan_over_http(void **st)
{
    (void)st;
    server s;
    assert_int_equal(start_server(&s, "gauss", 0), 0);
    static const char req[] =
        "{\"sample\": {\"name\": \"adaptive plate\", \"n\": 1.5, \"thickness_mm\": 2}, \"incidences\": [0, 45],"
        " \"averaging\": 4, \"grid\": {\"from_deg\": -80, \"to_deg\": 80, \"near_step_deg\": 1, \"far_step_deg\": 5,"
        " \"near_width_deg\": 12, \"mode\": \"adaptive\", \"target_rel_std\": 0.00015, \"max_points\": 150}}";
    json_t *o = expect(http(&s, "POST", "/api/v1/scans", s.token, req, -1), 202, "start");
    long id = (long)json_integer_value(json_object_get(o, "id"));
    json_decref(o);
    int seen_running = 0, seen_basis = 0;
    double end = drv_now() + 600;
    for (;;) {
        o = expect(http(&s, "GET", "/api/v1/status", NULL, NULL, 0), 200, "status");
        const char *state = json_string_value(json_object_get(json_object_get(o, "scan"), "state"));
        json_t *a = json_object_get(o, "adaptive");
        int scanning = state && !strcmp(state, "measuring");
        if (scanning && json_is_object(a)) {
            seen_running = 1;
            assert_true(json_number_value(json_object_get(a, "target_rel_std")) == 0.00015);
            assert_int_equal(json_integer_value(json_object_get(a, "max_points")), 150);
            assert_true(json_is_boolean(json_object_get(a, "choosing")));
        }
        const char *basis = json_string_value(json_object_get(json_object_get(o, "progress"), "eta_basis"));
        seen_basis |= scanning && basis && strlen(basis) > 0;
        int over = state && (!strcmp(state, "done") || !strcmp(state, "failed"));
        json_decref(o);
        if (over || drv_now() > end)
            break;
        drv_sleep(0.05);
    }
    gd_daemon_wait_idle(s.d, 600);
    assert_true(seen_running && seen_basis);
    o = expect(http(&s, "GET", "/api/v1/status", NULL, NULL, 0), 200, "status after");
    json_t *a = json_object_get(o, "adaptive");
    assert_true(json_is_object(a));
    const char *reason = json_string_value(json_object_get(a, "reason"));
    long rounds = (long)json_integer_value(json_object_get(a, "rounds"));
    print_message("adaptive over HTTP: %ld rounds, %s\n", rounds, reason);
    assert_true(json_is_true(json_object_get(a, "stopped")));
    assert_true(json_is_false(json_object_get(a, "fallback")));
    assert_true(strstr(reason, "target met") || strstr(reason, "cap reached"));
    assert_true(rounds >= 1);
    double worst = json_number_value(json_object_get(a, "worst_rel_std"));
    if (strstr(reason, "target met"))
        assert_true(worst > 0 && worst <= 0.00015);
    json_decref(o);
    /* /metrics says the same */
    response r = http(&s, "GET", "/metrics", NULL, NULL, 0);
    assert_int_equal(r.code, 200);
    check_prometheus(r.body);
    assert_true(metric(r.body, "goniolab_adaptive_rounds") == (double)rounds);
    assert_true(metric(r.body, "goniolab_adaptive_stopped") == 1);
    assert_true(metric(r.body, "goniolab_adaptive_fallback") == 0);
    assert_true(fabs(metric(r.body, "goniolab_adaptive_worst_rel_std") - worst) <= 1e-9 * worst);
    free(r.body);
    /* every point says why: the coarse pass, then the rounds the status counted */
    char path[96];
    snprintf(path, sizeof path, "/api/v1/scans/%ld/points", id);
    o = expect(http(&s, "GET", path, NULL, NULL, 0), 200, "points");
    json_t *pts = json_object_get(o, "points"), *p;
    size_t i, coarse = 0, chosen = 0;
    long last = 0;
    json_array_foreach(pts, i, p)
    {
        const char *why = json_string_value(json_object_get(p, "why"));
        long round = (long)json_integer_value(json_object_get(p, "round"));
        assert_non_null(why);
        if (!strcmp(why, "coarse")) {
            assert_int_equal(round, 0);
            coarse++;
        } else {
            assert_string_equal(why, "adaptive");
            assert_true(round >= 1 && json_number_value(json_object_get(p, "gain")) > 0);
            chosen++;
        }
        last = round > last ? round : last;
    }
    print_message("points: %zu coarse, %zu chosen\n", coarse, chosen);
    assert_true(coarse > 0 && chosen > 0 && last == rounds);
    json_decref(o);
    stop_server(&s);
}

static int run_ab(const char *url, int n)
{
    char num[16];
    snprintf(num, sizeof num, "%d", n);
    pid_t pid = fork();
    if (pid == 0) {
        int null = open("/dev/null", 1);
        dup2(null, 1);
        execlp("ab", "ab", "-q", "-n", num, "-c", "4", "-s", "10", url, (char *)NULL);
        _exit(127);
    }
    int status;
    waitpid(pid, &status, 0);
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

static void load_during_a_scan_changes_nothing(void **st)
{
    (void)st;
    char *quiet, *loaded;
    for (int pass = 0; pass < 2; pass++) {
        server s;
        assert_int_equal(start_server(&s, "off", 0), 0);
        json_decref(expect(http(&s, "POST", "/api/v1/scans", s.token, request, -1), 202, "start"));
        if (pass == 1) {
            char url[128];
            snprintf(url, sizeof url, "%s/api/v1/status", s.base);
            int rc = run_ab(url, 3000);
            if (rc == 127)
                fail_msg("ab (apache2-utils) is not installed: scripts/deps.sh installs it");
            assert_int_equal(rc, 0);
            char state[16];
            status_done(&s, state);
            print_message("after 3000 status requests the scan is %s\n", state);
        }
        assert_int_equal(gd_daemon_wait_idle(s.d, 600), 0);
        points_of(s.db, pass ? &loaded : &quiet);
        stop_server(&s);
    }
    /* the mock's noise is seeded: the same readings, in the same order */
    assert_true(strlen(quiet) > 1000);
    assert_string_equal(quiet, loaded);
    free(quiet);
    free(loaded);
}

int main(void)
{
    if (td_make(dir, sizeof dir, "goniod-http"))
        return 1;
    curl_global_init(CURL_GLOBAL_DEFAULT);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(bad_requests_get_4xx_with_json),
        cmocka_unit_test(a_scan_over_http),
        cmocka_unit_test(an_adaptive_scan_over_http),
        cmocka_unit_test(load_during_a_scan_changes_nothing),
    };
    int rc = cmocka_run_group_tests(tests, NULL, NULL);
    curl_global_cleanup();
    td_remove(dir);
    return rc;
}
