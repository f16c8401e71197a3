/* cmd_scan.c - `gonio scan start|status|pause|resume|abort|fit|list|export`: a
 * client of goniod's HTTP API (libcurl), with the bearer token read from
 * goniod's token file. Exit 0 done, 1 the request failed (the daemon's
 * message is printed), 2 bad usage. */
#include <curl/curl.h>
#include <jansson.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "commands.h"
#include "family.h"
#include "token.h"

/* %s: the family table's names (sim/family.h), joined by |; usage below
 * is this with them filled in (cmd_scan does it first) */
static const char usage_fmt[] =
    "usage: gonio scan [--url URL] [--token-file FILE] COMMAND\n"
    "  start REQUEST.json     start a scan (prints its id)\n"
    "  status [--json]        the daemon's state and progress\n"
    "  pause ID | resume ID | abort ID\n"
    "  fit ID [--model auto|%s] [--hybrid auto|off|2|4|8]\n"
    "                         fit a done scan again (default: the daemon's fit_model, fit_hybrid)\n"
    "  list [--limit N] [--offset N]\n"
    "  show ID                a scan and its fit (with the virtual sample's truth on a mock lab)\n"
    "  export ID [--format csv|ssdd|zemax] [--dir air-glass|glass-air] [--type brdf|btdf] [-o FILE]\n"
    "URL defaults to $GONIOD_URL or http://127.0.0.1:8750, the token file to $GONIOD_TOKEN_FILE or\n"
    "/var/lib/goniolab/token.\n";
static char usage[sizeof usage_fmt + 128];

typedef struct {
    char *data;
    size_t len;
} buffer;

static size_t collect(char *p, size_t size, size_t n, void *ctx)
{
    buffer *b = ctx;
    char *q = realloc(b->data, b->len + size * n + 1);
    if (!q)
        return 0;
    memcpy(q + b->len, p, size * n);
    b->data = q;
    b->len += size * n;
    b->data[b->len] = '\0';
    return size * n;
}

typedef struct {
    const char *url, *token_file;
    char token[128];
} client;

/* One request; *code is the HTTP status. 0, or -1 (no answer) with err. */
static int request(client *c, const char *method, const char *path, const char *body, buffer *out, long *code,
                   char *err, size_t errlen)
{
    CURL *h = curl_easy_init();
    if (!h) {
        snprintf(err, errlen, "curl: cannot start");
        return -1;
    }
    char url[1024], auth[200];
    snprintf(url, sizeof url, "%s%s", c->url, path);
    struct curl_slist *hdr = NULL;
    if (c->token[0]) {
        snprintf(auth, sizeof auth, "Authorization: Bearer %s", c->token);
        hdr = curl_slist_append(hdr, auth);
    }
    hdr = curl_slist_append(hdr, "Content-Type: application/json");
    curl_easy_setopt(h, CURLOPT_URL, url);
    curl_easy_setopt(h, CURLOPT_HTTPHEADER, hdr);
    curl_easy_setopt(h, CURLOPT_WRITEFUNCTION, collect);
    curl_easy_setopt(h, CURLOPT_WRITEDATA, out);
    curl_easy_setopt(h, CURLOPT_TIMEOUT, 30L);
    curl_easy_setopt(h, CURLOPT_NOSIGNAL, 1L);
    if (!strcmp(method, "POST")) {
        curl_easy_setopt(h, CURLOPT_POST, 1L);
        curl_easy_setopt(h, CURLOPT_POSTFIELDS, body ? body : "");
    }
    CURLcode rc = curl_easy_perform(h);
    if (rc == CURLE_OK)
        curl_easy_getinfo(h, CURLINFO_RESPONSE_CODE, code);
    else
        snprintf(err, errlen, "%s: %s", url, curl_easy_strerror(rc));
    curl_slist_free_all(hdr);
    curl_easy_cleanup(h);
    return rc == CURLE_OK ? 0 : -1;
}

/* The reply's JSON, or NULL after printing why not (a non-2xx status). */
static json_t *answer(const buffer *b, long code)
{
    json_t *o = b->data ? json_loads(b->data, 0, NULL) : NULL;
    if (code >= 200 && code < 300 && o)
        return o;
    const char *msg = json_string_value(json_object_get(o, "error"));
    fprintf(stderr, "gonio scan: %ld: %s\n", code, msg ? msg : b->data ? b->data : "(no body)");
    json_decref(o);
    return NULL;
}

/* Run one request and hand back its JSON (NULL: failed, printed). */
static json_t *call(client *c, const char *method, const char *path, const char *body)
{
    buffer b = {0};
    long code = 0;
    char err[CLI_ERRLEN];
    json_t *o = NULL;
    if (request(c, method, path, body, &b, &code, err, sizeof err))
        fprintf(stderr, "gonio scan: %s\n", err);
    else
        o = answer(&b, code);
    free(b.data);
    return o;
}

static char *read_file(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return NULL;
    buffer b = {0};
    char chunk[4096];
    size_t n;
    while ((n = fread(chunk, 1, sizeof chunk, f)) > 0)
        if (collect(chunk, 1, n, &b) != n) {
            free(b.data);
            b.data = NULL;
            break;
        }
    fclose(f);
    return b.data ? b.data : calloc(1, 1);
}

/* The running estimate of the scan (README, "The running estimate"): its
 * family and parameters with std on so many curves, or nothing before one. */
static void print_estimate(json_t *e)
{
    const char *model = json_string_value(json_object_get(e, "model"));
    if (!model) {
        if (json_is_true(json_object_get(e, "running")))
            printf("estimate    fitting the first curves\n");
        return;
    }
    printf("estimate    %s", model);
    const char *name;
    json_t *v;
    json_object_foreach(json_object_get(e, "params"), name, v) {
        json_t *sd = json_object_get(v, "std");
        printf(" %s %.6g", name, json_number_value(json_object_get(v, "value")));
        if (json_is_number(sd))
            printf(" +- %.2g", json_number_value(sd));
    }
    printf(", rms %.4g on %lld curves%s\n", json_number_value(json_object_get(e, "rms")),
           (long long)json_integer_value(json_object_get(e, "curves")),
           json_is_true(json_object_get(e, "running")) ? " (refitting)" : "");
}

/* An adaptive scan's rounds and why it stopped, with the ETA's basis. */
static void print_adaptive(json_t *a, json_t *progress)
{
    if (!json_is_object(a))
        return;
    printf("adaptive    %lld rounds", (long long)json_integer_value(json_object_get(a, "rounds")));
    if (json_is_number(json_object_get(a, "worst_rel_std")))
        printf(", worst relative std %s %.3g (target %g)", json_string_value(json_object_get(a, "worst")),
               json_number_value(json_object_get(a, "worst_rel_std")),
               json_number_value(json_object_get(a, "target_rel_std")));
    printf("; %s\n", json_string_value(json_object_get(a, "reason")));
    const char *basis = json_string_value(json_object_get(progress, "eta_basis"));
    if (basis && *basis && json_is_number(json_object_get(progress, "eta_s"))) /* not once it stopped */
        printf("eta basis   %s\n", basis);
}

static int print_status(json_t *s)
{
    json_t *scan = json_object_get(s, "scan"), *p = json_object_get(s, "progress"), *f = json_object_get(s, "fit"),
           *a = json_object_get(s, "angles");
    printf("daemon      %s\n", json_string_value(json_object_get(s, "state")));
    if (json_is_object(scan))
        printf("scan        %lld %s %s\n", (long long)json_integer_value(json_object_get(scan, "id")),
               json_string_value(json_object_get(scan, "state")), json_string_value(json_object_get(scan, "reason")));
    json_t *eta = json_object_get(p, "eta_s");
    printf("progress    %lld / %lld (%.1f %%)%s", (long long)json_integer_value(json_object_get(p, "done")),
           (long long)json_integer_value(json_object_get(p, "total")),
           json_number_value(json_object_get(p, "percent")), json_is_number(eta) ? ", ETA " : "\n");
    if (json_is_number(eta))
        printf("%.0f s\n", json_number_value(eta));
    if (json_is_number(json_object_get(a, "incidence_deg")))
        printf("angles      incidence %.2f deg, detector %.2f deg; interlock %s\n",
               json_number_value(json_object_get(a, "incidence_deg")),
               json_number_value(json_object_get(a, "detector_deg")),
               json_is_true(json_object_get(s, "interlock_closed")) ? "closed" : "open");
    else
        printf("angles      not read yet; interlock %s\n",
               json_is_true(json_object_get(s, "interlock_closed")) ? "closed" : "open");
    printf("fit         %s, iteration %lld, %lld evaluations, rms %.4g\n", json_string_value(json_object_get(f, "state")),
           (long long)json_integer_value(json_object_get(f, "iteration")),
           (long long)json_integer_value(json_object_get(f, "evaluations")), json_number_value(json_object_get(f, "rms")));
    print_estimate(json_object_get(s, "estimate"));
    print_adaptive(json_object_get(s, "adaptive"), p);
    const char *e = json_string_value(json_object_get(s, "last_error"));
    if (e && *e)
        printf("last error  %s\n", e);
    return 0;
}

static int print_list(json_t *o)
{
    size_t i;
    json_t *s;
    printf("%6s  %-12s %-20s %9s  %-10s %s\n", "id", "state", "sample", "points", "fit", "created");
    json_array_foreach(json_object_get(o, "scans"), i, s)
    {
        const char *fit = json_string_value(json_object_get(s, "fit_status"));
        printf("%6lld  %-12s %-20.20s %4lld/%-4lld  %-10.10s %s\n", (long long)json_integer_value(json_object_get(s, "id")),
               json_string_value(json_object_get(s, "state")), json_string_value(json_object_get(s, "sample")),
               (long long)json_integer_value(json_object_get(s, "done")),
               (long long)json_integer_value(json_object_get(s, "total")), fit ? fit : "-",
               json_string_value(json_object_get(s, "created")));
    }
    printf("(%lld scans in all)\n", (long long)json_integer_value(json_object_get(o, "total")));
    return 0;
}

static int print_show(client *c, long id, json_t *scan)
{
    printf("scan        %ld: %s, %lld of %lld points, sample '%s'\n", id, json_string_value(json_object_get(scan, "state")),
           (long long)json_integer_value(json_object_get(scan, "done")),
           (long long)json_integer_value(json_object_get(scan, "total")),
           json_string_value(json_object_get(json_object_get(scan, "sample"), "name")));
    const char *fit = json_string_value(json_object_get(scan, "fit_status"));
    if (!fit) {
        printf("fit         none yet\n");
        return 0;
    }
    char path[128];
    snprintf(path, sizeof path, "/api/v1/scans/%ld/fit", id);
    json_t *f = call(c, "GET", path, NULL), *st = call(c, "GET", "/api/v1/status", NULL);
    if (!f) {
        json_decref(st);
        return 1;
    }
    printf("fit         %s (%s), rms %.4g\n", fit, json_is_string(json_object_get(f, "model"))
                                                  ? json_string_value(json_object_get(f, "model")) : "no model",
           json_number_value(json_object_get(f, "rms")));
    const char *name;
    json_t *p;
    json_object_foreach(json_object_get(f, "params"), name, p)
    {
        printf("  fitted    %-10s %.6g +- %.2g\n", name, json_number_value(json_object_get(p, "value")),
               json_number_value(json_object_get(p, "std")));
    }
    /* what the fit modelled and why (the stored result) */
    json_t *res = json_object_get(f, "result"), *sel = json_object_get(res, "selection");
    if (json_is_string(json_object_get(res, "model_reason")))
        printf("  family    %s\n", json_string_value(json_object_get(res, "model_reason")));
    if (json_is_string(json_object_get(res, "hybrid_reason")))
        printf("  hybrid    %lld nodes: %s\n", (long long)json_integer_value(json_object_get(res, "hybrid_nodes")),
               json_string_value(json_object_get(res, "hybrid_reason")));
    json_t *ee = json_object_get(json_object_get(sel, "engine"), "error_vs_x2");
    if (json_is_number(ee))
        printf("  engine    within %.3f %% of a curve's peak (against twice its resolution)\n",
               100.0 * json_number_value(ee));
    json_t *lab = json_object_get(st, "lab");
    if (json_is_string(json_object_get(lab, "virtual_sample")))
        printf("  true      %s (the mock lab's virtual sample)\n",
               json_string_value(json_object_get(lab, "virtual_sample")));
    json_decref(f);
    json_decref(st);
    return 0;
}

static int positive_id(const char *s, long *id)
{
    char *end;
    *id = s ? strtol(s, &end, 10) : 0;
    if (!s || *end || *id <= 0) {
        fprintf(stderr, "gonio scan: '%s' is not a scan id\n%s", s ? s : "", usage);
        return -1;
    }
    return 0;
}

/* export: a file of the scan (points CSV or a fitted BSDF) to -o or stdout. */
static int export(client *c, int argc, char **argv)
{
    long id;
    if (argc < 1 || positive_id(argv[0], &id))
        return 2;
    const char *fmt = "csv", *dir = "air-glass", *type = "brdf", *out = NULL;
    for (int i = 1; i < argc; i++) {
        const char **slot = !strcmp(argv[i], "--format") ? &fmt
                            : !strcmp(argv[i], "--dir")  ? &dir
                            : !strcmp(argv[i], "--type") ? &type
                            : !strcmp(argv[i], "-o")     ? &out
                                                         : NULL;
        if (!slot || i + 1 >= argc) {
            fprintf(stderr, "gonio scan export: bad option '%s'\n%s", argv[i], usage);
            return 2;
        }
        *slot = argv[++i];
    }
    char path[256];
    if (!strcmp(fmt, "csv"))
        snprintf(path, sizeof path, "/api/v1/scans/%ld/points?format=csv", id);
    else
        snprintf(path, sizeof path, "/api/v1/scans/%ld/bsdf?format=%.10s&dir=%.12s&type=%.6s", id, fmt, dir, type);
    buffer b = {0};
    long code = 0;
    char err[CLI_ERRLEN];
    int rc = 1;
    if (request(c, "GET", path, NULL, &b, &code, err, sizeof err))
        fprintf(stderr, "gonio scan: %s\n", err);
    else if (code != 200)
        json_decref(answer(&b, code));
    else {
        FILE *f = out ? fopen(out, "wb") : stdout;
        if (f && fwrite(b.data, 1, b.len, f) == b.len && (f == stdout || fclose(f) == 0))
            rc = 0;
        else
            fprintf(stderr, "gonio scan export: cannot write %s\n", out ? out : "stdout");
    }
    free(b.data);
    return rc;
}

/* fit: POST /scans/{id}/fit with the model asked for. */
static json_t *refit(client *c, int argc, char **argv, long *id, int *usage_error)
{
    *usage_error = 1;
    if (argc < 1 || positive_id(argv[0], id))
        return NULL;
    json_t *body = json_object();
    for (int i = 1; i < argc; i += 2) {
        const char *key = !strcmp(argv[i], "--model") ? "model" : !strcmp(argv[i], "--hybrid") ? "hybrid" : NULL;
        if (!key || i + 1 >= argc) {
            fprintf(stderr, "gonio scan fit: bad option '%s'\n%s", argv[i], usage);
            json_decref(body);
            return NULL;
        }
        json_object_set_new(body, key, json_string(argv[i + 1]));
    }
    *usage_error = 0;
    char path[64], *text = json_dumps(body, JSON_COMPACT);
    json_decref(body);
    snprintf(path, sizeof path, "/api/v1/scans/%ld/fit", *id);
    json_t *o = text ? call(c, "POST", path, text) : NULL;
    free(text);
    return o;
}

static int run(client *c, int argc, char **argv)
{
    const char *cmd = argv[0];
    char path[256];
    long id;
    json_t *o = NULL;
    if (!strcmp(cmd, "export"))
        return export(c, argc - 1, argv + 1);
    if (!strcmp(cmd, "start")) {
        char *body = argc == 2 ? read_file(argv[1]) : NULL;
        if (!body) {
            fprintf(stderr, "gonio scan start: %s\n%s", argc == 2 ? "cannot read the request file" : "needs REQUEST.json",
                    usage);
            return 2;
        }
        o = call(c, "POST", "/api/v1/scans", body);
        free(body);
        if (o)
            printf("%lld\n", (long long)json_integer_value(json_object_get(o, "id")));
    } else if (!strcmp(cmd, "status")) {
        int as_json = argc == 2 && !strcmp(argv[1], "--json");
        if (argc > 2 || (argc == 2 && !as_json)) {
            fputs(usage, stderr);
            return 2;
        }
        if ((o = call(c, "GET", "/api/v1/status", NULL))) {
            if (as_json) {
                char *s = json_dumps(o, JSON_INDENT(2));
                puts(s ? s : "");
                free(s);
            } else
                print_status(o);
        }
    } else if (!strcmp(cmd, "pause") || !strcmp(cmd, "resume") || !strcmp(cmd, "abort")) {
        if (argc != 2 || positive_id(argv[1], &id))
            return 2;
        snprintf(path, sizeof path, "/api/v1/scans/%ld/%s", id, cmd);
        if ((o = call(c, "POST", path, "")))
            printf("scan %ld: %s accepted\n", id, cmd);
    } else if (!strcmp(cmd, "fit")) {
        int bad;
        if (!(o = refit(c, argc - 1, argv + 1, &id, &bad)) && bad)
            return 2;
        if (o)
            printf("scan %ld: fit accepted (gonio scan status shows it)\n", id);
    } else if (!strcmp(cmd, "show")) {
        if (argc != 2 || positive_id(argv[1], &id))
            return 2;
        snprintf(path, sizeof path, "/api/v1/scans/%ld", id);
        if ((o = call(c, "GET", path, NULL)) && print_show(c, id, o)) {
            json_decref(o);
            return 1;
        }
    } else if (!strcmp(cmd, "list")) {
        long limit = 20, offset = 0;
        for (int i = 1; i < argc; i += 2) {
            long *slot = !strcmp(argv[i], "--limit") ? &limit : !strcmp(argv[i], "--offset") ? &offset : NULL;
            if (!slot || i + 1 >= argc) {
                fprintf(stderr, "gonio scan list: bad option '%s'\n%s", argv[i], usage);
                return 2;
            }
            *slot = atol(argv[i + 1]);
        }
        snprintf(path, sizeof path, "/api/v1/scans?limit=%ld&offset=%ld", limit, offset);
        if ((o = call(c, "GET", path, NULL)))
            print_list(o);
    } else {
        fprintf(stderr, "gonio scan: unknown command '%s'\n%s", cmd, usage);
        return 2;
    }
    int rc = o ? 0 : 1;
    json_decref(o);
    return rc;
}

int cmd_scan(int argc, char **argv)
{
    char families[128];
    snprintf(usage, sizeof usage, usage_fmt, sim_family_list(families, sizeof families, "|"));
    client c = {getenv("GONIOD_URL"), getenv("GONIOD_TOKEN_FILE"), ""};
    if (!c.url)
        c.url = "http://127.0.0.1:8750";
    if (!c.token_file)
        c.token_file = "/var/lib/goniolab/token";
    int i = 0;
    for (; i + 1 < argc && argv[i][0] == '-'; i += 2) {
        if (!strcmp(argv[i], "--url"))
            c.url = argv[i + 1];
        else if (!strcmp(argv[i], "--token-file"))
            c.token_file = argv[i + 1];
        else
            break;
    }
    if (i >= argc || !strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
        fputs(usage, i >= argc ? stderr : stdout);
        return i >= argc ? 2 : 0;
    }
    char err[CLI_ERRLEN];
    /* reads work without a token on loopback; control needs it */
    int shared;
    if (gd_token_read(c.token_file, c.token, sizeof c.token, &shared, err, sizeof err) &&
        strcmp(argv[i], "status") && strcmp(argv[i], "list") && strcmp(argv[i], "export"))
        fprintf(stderr, "gonio scan: %s (control requests will be refused)\n", err);
    curl_global_init(CURL_GLOBAL_DEFAULT);
    int rc = run(&c, argc - i, argv + i);
    curl_global_cleanup();
    return rc;
}
