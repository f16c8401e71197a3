/* test_http_hostile.c - goniod's HTTP server under hostile clients, in
 * process on loopback (the daemon on the mock lab, libcurl and raw
 * sockets as clients, written from the README's HTTP section):
 * - 300 sockets from 127.0.0.1 sending a header byte every 0.1 s do not
 *   keep a client from 127.0.0.2 from its status (13 tries, each within
 *   1 s), are cut at the request deadline, and a client from their own
 *   address gets through after that;
 * - garbage in paths and queries (invalid UTF-8, long runs of "é") gets a
 *   4xx with a JSON error that jansson reads, and no 5xx is counted;
 * - tokenless reads with a foreign Host are refused (DNS rebinding) while
 *   localhost, the listening address and [http] allowed_hosts pass;
 * - libmicrohttpd's own refusals are counted in /metrics and logged as
 *   goniod's lines, ours as JSON;
 * - "Expect: 100-continue" on a control request without the token gets
 *   401 before any 100 Continue. */
#include <arpa/inet.h>
#include <curl/curl.h>
#include <errno.h>
#include <fcntl.h>
#include <jansson.h>
#include <netinet/in.h>
#include <poll.h>
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cmocka.h>

#include "tmpdir.h"

#include "daemon.h"
#include "http.h"

static char dir[64];

typedef struct {
    gd_config cfg;
    gd_daemon *d;
    gd_http *h;
    int port;
    char address[32], token[128];
} server;

/* A server on the mock lab at address (a loopback address), the lines
 * in http_extra added to its [http] section. */
static int start(server *s, const char *address, const char *http_extra)
{
    static int k;
    char text[4096], err[GD_ERRLEN];
    snprintf(text, sizeof text,
             "[daemon]\ndatabase = %s/h%d.db\nlog_level = 1\nfit_model = off\n"
             "[http]\naddress = %s\nport = 0\ntoken_file = %s/token%d\n%s"
             "[stage.sample]\ndriver = mock\nspeed = 5000\naccel = 50000\ntime_scale = 100\nsettle_s = 0\n"
             "[stage.detector]\ndriver = mock\nmin_deg = -175\nmax_deg = 175\nspeed = 5000\naccel = 50000\n"
             "time_scale = 100\nsettle_s = 0\n"
             "[detector]\ndriver = mock\n[io]\ndriver = mock\n",
             dir, k, address, dir, k, http_extra);
    k++;
    snprintf(s->address, sizeof s->address, "%s", address);
    if (gd_config_load(&s->cfg, "http.ini", text, err, sizeof err) || gd_daemon_open(&s->d, &s->cfg, err, sizeof err) ||
        gd_http_start(&s->h, s->d, &s->cfg, err, sizeof err)) {
        print_error("%s\n", err);
        return -1;
    }
    s->port = gd_http_port(s->h);
    int shared;
    return gd_token_read(s->cfg.token_file, s->token, sizeof s->token, &shared, err, sizeof err);
}

static void stop(server *s)
{
    gd_http_stop(s->h);
    gd_daemon_wait_idle(s->d, 60);
    assert_int_equal(gd_daemon_close(s->d, 60), 0);
    gd_config_free(&s->cfg);
}

typedef struct {
    long code; /* 0: no HTTP answer */
    char *body;
    size_t len;
    char type[128];
    double secs;
} answer;

static size_t on_body(char *p, size_t size, size_t n, void *ctx)
{
    answer *a = ctx;
    char *q = realloc(a->body, a->len + size * n + 1);
    if (!q)
        return 0;
    memcpy(q + a->len, p, size * n);
    a->body = q;
    a->len += size * n;
    a->body[a->len] = '\0';
    return size * n;
}

static size_t on_header(char *p, size_t size, size_t n, void *ctx)
{
    answer *a = ctx;
    if (size * n > 13 && !strncasecmp(p, "content-type:", 13)) {
        snprintf(a->type, sizeof a->type, "%.*s", (int)(size * n - 13), p + 13);
        a->type[strcspn(a->type, "\r\n")] = '\0';
    }
    return size * n;
}

/* GET path from the loopback address `from` (NULL: any), with Host
 * `host` (NULL: curl's own) and the token or none, given timeout_ms. */
static answer get(const server *s, const char *path, const char *from, const char *host, const char *token,
                  long timeout_ms)
{
    answer a = {0};
    CURL *c = curl_easy_init();
    char url[4096], iface[64], h1[256], h2[256];
    struct curl_slist *hdr = NULL;
    snprintf(url, sizeof url, "http://%s:%d%s", s->address, s->port, path);
    if (host) {
        snprintf(h1, sizeof h1, "Host: %s", host);
        hdr = curl_slist_append(hdr, h1);
    }
    if (token) {
        snprintf(h2, sizeof h2, "Authorization: Bearer %s", token);
        hdr = curl_slist_append(hdr, h2);
    }
    if (from) {
        snprintf(iface, sizeof iface, "host!%s", from);
        curl_easy_setopt(c, CURLOPT_INTERFACE, iface);
    }
    curl_easy_setopt(c, CURLOPT_URL, url);
    curl_easy_setopt(c, CURLOPT_HTTPHEADER, hdr);
    curl_easy_setopt(c, CURLOPT_WRITEFUNCTION, on_body);
    curl_easy_setopt(c, CURLOPT_WRITEDATA, &a);
    curl_easy_setopt(c, CURLOPT_HEADERFUNCTION, on_header);
    curl_easy_setopt(c, CURLOPT_HEADERDATA, &a);
    curl_easy_setopt(c, CURLOPT_TIMEOUT_MS, timeout_ms);
    curl_easy_setopt(c, CURLOPT_PATH_AS_IS, 1L);
    double t0 = drv_now();
    if (curl_easy_perform(c) == CURLE_OK)
        curl_easy_getinfo(c, CURLINFO_RESPONSE_CODE, &a.code);
    a.secs = drv_now() - t0;
    curl_slist_free_all(hdr);
    curl_easy_cleanup(c);
    return a;
}

/* The answer is code with {"error": "..."} (JSON that jansson reads);
 * returns the message (caller frees) for a look at it. */
static char *expect_error(answer a, long code, const char *what)
{
    if (a.code != code)
        fail_msg("%s: %ld (want %ld): %s", what, a.code, code, a.body ? a.body : "");
    if (!strstr(a.type, "application/json"))
        fail_msg("%s: Content-Type '%s', not JSON", what, a.type);
    json_error_t e;
    json_t *o = a.body ? json_loads(a.body, 0, &e) : NULL;
    const char *m = json_string_value(json_object_get(o, "error"));
    if (!m)
        fail_msg("%s: no {\"error\": ...} in '%s'", what, a.body ? a.body : "");
    char *msg = strdup(m);
    json_decref(o);
    free(a.body);
    return msg;
}

static void expect_ok(answer a, const char *what)
{
    if (a.code != 200)
        fail_msg("%s: %ld (want 200): %s", what, a.code, a.body ? a.body : "");
    free(a.body);
}

/* The value of one sample of /metrics, -1 when it is not there. */
static double metric(const server *s, const char *sample)
{
    answer a = get(s, "/metrics", NULL, NULL, s->token, 10000);
    assert_int_equal(a.code, 200);
    char line[200];
    snprintf(line, sizeof line, "\n%s ", sample);
    const char *p = strstr(a.body, line);
    double v = p ? atof(p + strlen(line)) : -1;
    free(a.body);
    return v;
}

/* A TCP connection from loopback address `from` to the server, -1 when
 * none. */
static int dial(const server *s, const char *from)
{
    int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    struct sockaddr_in a = {.sin_family = AF_INET};
    if (fd < 0)
        return -1;
    inet_pton(AF_INET, from, &a.sin_addr);
    if (bind(fd, (struct sockaddr *)&a, sizeof a)) {
        close(fd);
        return -1;
    }
    a.sin_port = htons((uint16_t)s->port);
    inet_pton(AF_INET, s->address, &a.sin_addr);
    if (connect(fd, (struct sockaddr *)&a, sizeof a)) {
        close(fd);
        return -1;
    }
    return fd;
}

static void send_all(int fd, const char *p, size_t n)
{
    while (n) {
        ssize_t k = send(fd, p, n, MSG_NOSIGNAL);
        if (k <= 0)
            fail_msg("send: %s", strerror(errno));
        p += k;
        n -= (size_t)k;
    }
}

/* Read from fd until `until` is in what was read (NULL: until the server
 * closes) or `wait` seconds pass. The bytes, NUL-ended (caller frees). */
static char *read_until(int fd, const char *until, double wait)
{
    size_t n = 0, cap = 1 << 16;
    char *buf = malloc(cap + 1);
    buf[0] = '\0';
    double end = drv_now() + wait;
    while (n < cap && !(until && strstr(buf, until))) {
        struct pollfd p = {fd, POLLIN, 0};
        int ms = (int)((end - drv_now()) * 1000);
        if (ms <= 0 || poll(&p, 1, ms) <= 0)
            break;
        ssize_t k = recv(fd, buf + n, cap - n, 0);
        if (k <= 0)
            break;
        n += (size_t)k;
        buf[n] = '\0';
    }
    return buf;
}

/* A request on a fresh connection from 127.0.0.1; the whole answer (the
 * server may answer and close before it has read all: sending stops). */
static char *raw(const server *s, const char *req)
{
    int fd = dial(s, "127.0.0.1");
    assert_true(fd >= 0);
    for (size_t n = strlen(req), k = 0; n; req += k, n -= k) {
        ssize_t w = send(fd, req, n, MSG_NOSIGNAL);
        if (w <= 0)
            break;
        k = (size_t)w;
    }
    char *got = read_until(fd, NULL, 10);
    close(fd);
    return got;
}

/* ---- slow sockets ---- */

#define SLOW 300

typedef struct {
    const server *s;
    int fd[SLOW];
    double died[SLOW]; /* when the server closed it (0: open) */
    int open;
    int stop;
    pthread_mutex_t lock;
} attack;

/* A byte every 0.1 s on every open socket: each restarts libmicrohttpd's
 * idle timeout; a socket the server closed is noted and not reopened. */
static void *drip(void *arg)
{
    attack *a = arg;
    for (;;) {
        pthread_mutex_lock(&a->lock);
        int stop = a->stop || !a->open;
        for (int i = 0; i < SLOW && !stop; i++) {
            if (a->fd[i] < 0)
                continue;
            char c;
            ssize_t k = recv(a->fd[i], &c, 1, MSG_DONTWAIT);
            int gone = k == 0 || (k < 0 && errno != EAGAIN && errno != EWOULDBLOCK) || k > 0;
            if (!gone && send(a->fd[i], "a", 1, MSG_NOSIGNAL | MSG_DONTWAIT) < 0 && errno != EAGAIN)
                gone = 1;
            if (gone) {
                close(a->fd[i]);
                a->fd[i] = -1;
                a->died[i] = drv_now();
                a->open--;
            }
        }
        pthread_mutex_unlock(&a->lock);
        if (stop)
            return NULL;
        drv_sleep(0.1);
    }
}

static int still_open(attack *a)
{
    pthread_mutex_lock(&a->lock);
    int n = a->open;
    pthread_mutex_unlock(&a->lock);
    return n;
}

static void slow_sockets_cannot_lock_out_a_client(void **st)
{
    (void)st;
    server s;
    const int deadline = 4, per_address = 16;
    assert_int_equal(start(&s, "127.0.0.1", "request_timeout_s = 4\n"), 0);
    static attack a;
    memset(&a, 0, sizeof a);
    a.s = &s;
    pthread_mutex_init(&a.lock, NULL);
    static const char head[] = "GET /api/v1/status HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ";
    double t0 = drv_now();
    for (int i = 0; i < SLOW; i++) {
        if ((a.fd[i] = dial(&s, "127.0.0.1")) < 0)
            fail_msg("slow socket %d: cannot connect: %s", i, strerror(errno));
        if (send(a.fd[i], head, sizeof head - 1, MSG_NOSIGNAL) < 0) { /* refused already */
            close(a.fd[i]);
            a.fd[i] = -1;
            a.died[i] = drv_now();
            continue;
        }
        a.open++;
    }
    pthread_t th;
    assert_int_equal(pthread_create(&th, NULL, drip, &a), 0);
    drv_sleep(0.3); /* the server has seen them all */
    /* a client from the same address is refused while they hold its slots */
    answer same = get(&s, "/api/v1/status", "127.0.0.1", NULL, NULL, 1000);
    free(same.body);
    /* a client from another address gets its status, each time within 1 s */
    int ok = 0;
    double worst = 0, sum = 0;
    for (int i = 0; i < 13; i++) {
        answer r = get(&s, "/api/v1/status", "127.0.0.2", NULL, NULL, 1000);
        ok += r.code == 200;
        sum += r.secs;
        worst = r.secs > worst ? r.secs : worst;
        free(r.body);
    }
    int held = still_open(&a);
    print_message("under %d slow sockets (%d still open): %d of 13 status requests from 127.0.0.2 answered, "
                  "mean %.1f ms, worst %.1f ms; one from 127.0.0.1 got %ld in %.1f ms\n",
                  SLOW, held, ok, sum / 13 * 1e3, worst * 1e3, same.code, same.secs * 1e3);
    assert_int_equal(ok, 13);
    assert_int_equal(same.code, 0); /* no answer: the connection was refused */
    assert_true(held >= per_address); /* measured while the attack held its slots */
    /* the deadline cuts them (the idle timeout, 30 s, never would) */
    double end = t0 + deadline + 10;
    while (still_open(&a) && drv_now() < end)
        drv_sleep(0.05);
    assert_int_equal(still_open(&a), 0);
    double last = 0;
    for (int i = 0; i < SLOW; i++)
        last = a.died[i] > last ? a.died[i] : last;
    assert_true(last - t0 >= deadline - 0.05); /* held up to the deadline, not dropped before it */
    /* and then a client from their address gets through */
    double t1 = drv_now();
    long code = 0;
    int tries = 0;
    while (code != 200 && drv_now() < t1 + 10) {
        answer r = get(&s, "/api/v1/status", "127.0.0.1", NULL, NULL, 1000);
        code = r.code;
        tries++;
        free(r.body);
    }
    print_message("the slow sockets were cut %.2f s after they connected (request_timeout_s = %d); "
                  "then 127.0.0.1 had its status after %d tries, %.1f ms\n",
                  last - t0, deadline, tries, (drv_now() - t1) * 1e3);
    assert_int_equal(code, 200);
    a.stop = 1;
    pthread_join(th, NULL);
    pthread_mutex_destroy(&a.lock);
    double limited = metric(&s, "goniolab_http_connections_dropped_total{reason=\"limit\"}"),
           late = metric(&s, "goniolab_http_connections_dropped_total{reason=\"request_timeout\"}");
    print_message("dropped: %.0f over the limits, %.0f past the deadline\n", limited, late);
    assert_true(limited >= SLOW - per_address);
    assert_true(late >= per_address);
    stop(&s);
}

/* ---- garbage ---- */

static void garbage_gets_a_4xx_in_json(void **st)
{
    (void)st;
    server s;
    assert_int_equal(start(&s, "127.0.0.1", ""), 0);
    char path[2048], *m;
    /* a byte that is no UTF-8 at all, echoed escaped */
    m = expect_error(get(&s, "/%ff", NULL, NULL, NULL, 10000), 404, "GET /%ff");
    assert_non_null(strstr(m, "\\xff"));
    free(m);
    /* 120 x "é": the echo is cut between characters */
    strcpy(path, "/");
    for (int i = 0; i < 120; i++)
        strcat(path, "%C3%A9");
    m = expect_error(get(&s, path, NULL, NULL, NULL, 10000), 404, "a path of 120 x e-acute");
    assert_non_null(strstr(m, "\xc3\xa9\xc3\xa9"));
    assert_non_null(strstr(m, "..."));
    free(m);
    /* the same raw (not percent-encoded) */
    char req[1024] = "GET /";
    for (int i = 0; i < 120; i++)
        strcat(req, "\xc3\xa9");
    strcat(req, " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n");
    char *got = raw(&s, req);
    if (strncmp(got, "HTTP/1.1 404", 12))
        fail_msg("raw 120 x e-acute: %.80s", got);
    free(got);
    /* ?limit=x and e-acutes, one and many */
    m = expect_error(get(&s, "/api/v1/scans?limit=x%C3%A9", NULL, NULL, NULL, 10000), 400, "?limit=x + e-acute");
    assert_non_null(strstr(m, "x\xc3\xa9"));
    free(m);
    strcpy(path, "/api/v1/scans?limit=x");
    for (int i = 0; i < 30; i++)
        strcat(path, "%C3%A9");
    free(expect_error(get(&s, path, NULL, NULL, NULL, 10000), 400, "?limit=x + 30 x e-acute"));
    static const char *const more[][2] = {
        {"/api/v1/scans?limit=%ff%fe", "400"},      {"/api/v1/scans/%e9%e9/points", "400"},
        {"/api/v1/scans/1/points?format=%c3", "400"}, {"/api/v1/scans?offset=%ed%a0%80", "400"},
        {"/%f4%90%80%80", "404"},                    {"/%01%7f%1b", "404"},
    };
    for (size_t i = 0; i < sizeof more / sizeof more[0]; i++)
        free(expect_error(get(&s, more[i][0], NULL, NULL, NULL, 10000), atol(more[i][1]), more[i][0]));
    /* none of it counted as a server error */
    answer a = get(&s, "/metrics", NULL, NULL, NULL, 10000);
    assert_int_equal(a.code, 200);
    if (strstr(a.body, "goniolab_http_requests_total{code=\"5"))
        fail_msg("a 5xx was counted:\n%s", strstr(a.body, "goniolab_http_requests_total{code=\"5"));
    free(a.body);
    stop(&s);
}

/* ---- Host ---- */

static void reads_check_the_host(void **st)
{
    (void)st;
    server s;
    assert_int_equal(start(&s, "127.0.0.3", "allowed_hosts = goniometer.lab, [fd00::5]\n"), 0);
    char mine[64], evil[64];
    snprintf(mine, sizeof mine, "127.0.0.3:%d", s.port);
    snprintf(evil, sizeof evil, "rebound.example:%d", s.port);
    static const char *const reads[] = {"/api/v1/status", "/", "/metrics", "/api/v1/scans"};
    for (int i = 0; i < 4; i++) {
        free(expect_error(get(&s, reads[i], NULL, evil, NULL, 10000), 421, reads[i]));
        expect_ok(get(&s, reads[i], NULL, evil, s.token, 10000), "a foreign Host with the token");
    }
    const char *const good[] = {mine, "127.0.0.3", "localhost", "LocalHost:8750", "127.0.0.1:1", "[::1]",
                                "[::1]:8750", "goniometer.lab", "GONIOMETER.LAB:80", "[fd00::5]:8750"};
    for (size_t i = 0; i < sizeof good / sizeof good[0]; i++)
        expect_ok(get(&s, "/api/v1/status", NULL, good[i], NULL, 10000), good[i]);
    const char *const bad[] = {"127.0.0.4", "goniometer.lab.rebound.example", "localhost.rebound.example",
                               "localhost:http", "[::1", "goniometer", "127.0.0.1:99999", "fd00::5"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++)
        free(expect_error(get(&s, "/api/v1/status", NULL, bad[i], NULL, 10000), 421, bad[i]));
    /* curl's own Host (the listening address with its port) */
    expect_ok(get(&s, "/api/v1/status", NULL, NULL, NULL, 10000), "curl's Host");
    /* HTTP/1.0 needs no Host (a browser always sends one); HTTP/1.1 does */
    char *got = raw(&s, "GET /api/v1/status HTTP/1.0\r\n\r\n");
    if (strncmp(got, "HTTP/1.0 200", 12) && strncmp(got, "HTTP/1.1 200", 12))
        fail_msg("HTTP/1.0 without Host: %.80s", got);
    free(got);
    got = raw(&s, "GET /api/v1/status HTTP/1.1\r\nConnection: close\r\n\r\n");
    if (strncmp(got, "HTTP/1.1 400", 12) || !strstr(got, "{\"error\":"))
        fail_msg("HTTP/1.1 without Host: %.200s", got);
    free(got);
    got = raw(&s, "GET /api/v1/status HTTP/1.1\r\nHost: localhost\r\nHost: rebound.example\r\n"
                  "Connection: close\r\n\r\n");
    if (strncmp(got, "HTTP/1.1 400", 12) || !strstr(got, "{\"error\":"))
        fail_msg("two Host headers: %.200s", got);
    free(got);
    stop(&s);
    /* allowed_hosts is checked when the config loads */
    static const char *const lists[] = {"bad host!", "a,,b", "lab:8750", "a, b c", "[zz::1]", ","};
    for (size_t i = 0; i < sizeof lists / sizeof lists[0]; i++) {
        char text[256], err[GD_ERRLEN];
        gd_config c;
        snprintf(text, sizeof text, "[http]\nallowed_hosts = %s\n", lists[i]);
        if (gd_config_load(&c, "hosts.ini", text, err, sizeof err) == 0) {
            gd_config_free(&c);
            fail_msg("allowed_hosts = '%s' was taken", lists[i]);
        }
        if (!strstr(err, "hosts.ini:2: allowed_hosts"))
            fail_msg("allowed_hosts = '%s': %s", lists[i], err);
    }
}

/* ---- libmicrohttpd's own refusals ---- */

/* Every line is goniod's: "<N>level: " under systemd, else the UTC time
 * then "level: ". */
static void check_log_lines(const char *text)
{
    for (const char *p = text; *p;) {
        size_t n = strcspn(p, "\n");
        char line[512];
        snprintf(line, sizeof line, "%.*s", (int)n, p);
        p += n + (p[n] == '\n');
        int y, mo, d, h, mi, sec, off = 0;
        char level[16];
        if (line[0] == '<')
            sscanf(line, "<%*d>%n", &off);
        else if (sscanf(line, "%4d-%2d-%2dT%2d:%2d:%2dZ %n", &y, &mo, &d, &h, &mi, &sec, &off) != 6)
            off = 0;
        if (!off || sscanf(line + off, "%15[a-z]: ", level) != 1 ||
            (strcmp(level, "error") && strcmp(level, "warning") && strcmp(level, "info") && strcmp(level, "debug")))
            fail_msg("not a line of goniod's log: '%s'", line);
    }
}

static void library_refusals_are_counted_and_logged(void **st)
{
    (void)st;
    server s;
    assert_int_equal(start(&s, "127.0.0.1", ""), 0);
    char log_path[128];
    snprintf(log_path, sizeof log_path, "%s/stderr.log", dir);
    fflush(stderr);
    int saved = dup(2), logf = open(log_path, O_WRONLY | O_CREAT | O_TRUNC, 0600);
    assert_true(saved >= 0 && logf >= 0);
    dup2(logf, 2);
    /* answered by libmicrohttpd before any handler */
    char *v = raw(&s, "GET / HTTP/3.0\r\nHost: 127.0.0.1\r\n\r\n");
    char *colon = raw(&s, "GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nno colon here\r\n\r\n");
    size_t big = 40000;
    char *req = malloc(big + 200);
    int n = snprintf(req, 200, "GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\nX-Big: ");
    memset(req + n, 'b', big);
    strcpy(req + n + big, "\r\n\r\n");
    char *huge = raw(&s, req);
    /* answered by us, as JSON: headers or path too long for us but not for the library */
    memset(req + n, 'b', 10000);
    strcpy(req + n + 10000, "\r\n\r\n");
    char *ours431 = raw(&s, req);
    strcpy(req, "GET /");
    memset(req + 5, 'p', 3000);
    strcpy(req + 3005, " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n");
    char *ours414 = raw(&s, req);
    free(req);
    char *ours413 = raw(&s, "POST /api/v1/scans HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 100000\r\n\r\n");
    fflush(stderr);
    dup2(saved, 2);
    close(saved);
    close(logf);
    FILE *f = fopen(log_path, "r");
    char text[8192] = "";
    size_t got = f ? fread(text, 1, sizeof text - 1, f) : 0;
    text[got] = '\0';
    if (f)
        fclose(f);
    print_message("goniod's log of the refusals:\n%s", text);
    struct {
        const char *what;
        char *answer;
        const char *first;
        int json;
    } seen[] = {{"HTTP/3.0", v, "HTTP/1.1 505", 0},          {"a header without colon", colon, "HTTP/1.1 400", 0},
                {"40 kB of headers", huge, "HTTP/1.1 431", 0}, {"10 kB of headers", ours431, "HTTP/1.1 431", 1},
                {"a 3 kB path", ours414, "HTTP/1.1 414", 1},   {"Content-Length 100000", ours413, "HTTP/1.1 413", 1}};
    for (size_t i = 0; i < sizeof seen / sizeof seen[0]; i++) {
        if (strncmp(seen[i].answer, seen[i].first, 12))
            fail_msg("%s: '%.60s' (want %s)", seen[i].what, seen[i].answer, seen[i].first);
        if (seen[i].json && !strstr(seen[i].answer, "\r\n\r\n{\"error\":"))
            fail_msg("%s: not a JSON error: %.300s", seen[i].what, seen[i].answer);
        free(seen[i].answer);
    }
    check_log_lines(text);
    assert_non_null(strstr(text, "warning: http: libmicrohttpd refused a malformed request: 505"));
    /* counted with ours, by code */
    assert_true(metric(&s, "goniolab_http_requests_total{code=\"505\"}") == 1);
    assert_true(metric(&s, "goniolab_http_requests_total{code=\"400\"}") == 1);
    assert_true(metric(&s, "goniolab_http_requests_total{code=\"431\"}") == 2);
    assert_true(metric(&s, "goniolab_http_requests_total{code=\"414\"}") == 1);
    assert_true(metric(&s, "goniolab_http_requests_total{code=\"413\"}") == 1);
    stop(&s);
}

/* ---- Expect: 100-continue ---- */

/* The headers of a POST with Expect, then the first answer's status line. */
static char *expect_continue(const server *s, int fd, const char *token, long length)
{
    char req[512], auth[200] = "";
    if (token)
        snprintf(auth, sizeof auth, "Authorization: Bearer %s\r\n", token);
    int n = snprintf(req, sizeof req,
                     "POST /api/v1/scans HTTP/1.1\r\nHost: 127.0.0.1\r\n%sContent-Type: application/json\r\n"
                     "Content-Length: %ld\r\nExpect: 100-continue\r\n\r\n",
                     auth, length);
    (void)s;
    send_all(fd, req, (size_t)n);
    return read_until(fd, "\r\n\r\n", 10);
}

static void expect_100_needs_the_token(void **st)
{
    (void)st;
    server s;
    assert_int_equal(start(&s, "127.0.0.1", ""), 0);
    const char *const tokens[] = {NULL, "not-the-token"};
    for (int i = 0; i < 2; i++) {
        int fd = dial(&s, "127.0.0.1");
        char *got = expect_continue(&s, fd, tokens[i], 2);
        if (strncmp(got, "HTTP/1.1 401", 12))
            fail_msg("Expect: 100-continue %s: the first line back is '%.40s'",
                     i ? "with a wrong token" : "without a token", got);
        free(got);
        close(fd);
    }
    /* with the token: 100, then the body, then its answer */
    int fd = dial(&s, "127.0.0.1");
    char *got = expect_continue(&s, fd, s.token, 2);
    if (strncmp(got, "HTTP/1.1 100", 12))
        fail_msg("Expect: 100-continue with the token: '%.40s'", got);
    free(got);
    send_all(fd, "{}", 2);
    got = read_until(fd, "\r\n\r\n", 10);
    if (strncmp(got, "HTTP/1.1 400", 12))
        fail_msg("the body after 100 Continue: '%.40s'", got);
    free(got);
    close(fd);
    /* a declared body over the limit is refused before a 100 too */
    fd = dial(&s, "127.0.0.1");
    got = expect_continue(&s, fd, s.token, 100000);
    if (strncmp(got, "HTTP/1.1 413", 12))
        fail_msg("Expect with Content-Length 100000: '%.40s'", got);
    free(got);
    close(fd);
    stop(&s);
}

int main(void)
{
    if (td_make(dir, sizeof dir, "goniod-hostile"))
        return 1;
    curl_global_init(CURL_GLOBAL_DEFAULT);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(garbage_gets_a_4xx_in_json),
        cmocka_unit_test(reads_check_the_host),
        cmocka_unit_test(library_refusals_are_counted_and_logged),
        cmocka_unit_test(expect_100_needs_the_token),
        cmocka_unit_test(slow_sockets_cannot_lock_out_a_client),
    };
    int rc = cmocka_run_group_tests(tests, NULL, NULL);
    curl_global_cleanup();
    td_remove(dir);
    return rc;
}
