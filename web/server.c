/* server.c - libmicrohttpd around the routes: a pool of two threads,
 * limits on connections (in all and per client address) with a deadline
 * for each request (guard.c), a body limit (413 beyond it), the bearer
 * token checked in constant time, and every reply counted by status code
 * for /metrics. What can be refused from the headers alone is refused
 * before any body is read (and before a 100 Continue); bodies are
 * collected per request in the connection's context. */
#include <arpa/inet.h>
#include <netinet/in.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "log.h"
#include "web_int.h"

typedef struct {
    char *data;
    size_t len;
    int too_big;
    int authorized; /* a valid token came with the headers */
    int answered;   /* a reply is queued */
} body;

void gd_reply_bytes(gd_reply *r, int code, const char *type, char *data, size_t len)
{
    free(r->body);
    r->code = code;
    r->type = type;
    r->body = data;
    r->len = len;
}

/* A 500 of a constant body (NULL body when even that cannot be had). */
static void fixed(gd_reply *r, const char *json)
{
    char *s = strdup(json);
    gd_reply_bytes(r, 500, "application/json", s, s ? strlen(s) : 0);
}

void gd_reply_json(gd_reply *r, int code, json_t *o)
{
    if (!o) { /* a build that failed: our bug or no memory; never the client's bytes (gd_echo) */
        gd_log(GD_LOG_WARNING, "http: a JSON reply could not be built (for a %d)", code);
        fixed(r, "{\"error\":\"internal error: no reply could be built\"}");
        return;
    }
    char *s = json_dumps(o, JSON_COMPACT);
    json_decref(o);
    if (!s) {
        fixed(r, "{\"error\":\"out of memory\"}");
        return;
    }
    gd_reply_bytes(r, code, "application/json", s, strlen(s));
}

/* The length of the valid UTF-8 character at p (1 to 4), 0 if none:
 * what jansson accepts (no overlong forms, surrogates or beyond U+10FFFF). */
static size_t utf8_len(const unsigned char *p)
{
    unsigned v, min;
    size_t n;
    if (p[0] < 0x80)
        return 1;
    if ((p[0] & 0xe0) == 0xc0)
        n = 2, v = p[0] & 0x1fu, min = 0x80;
    else if ((p[0] & 0xf0) == 0xe0)
        n = 3, v = p[0] & 0x0fu, min = 0x800;
    else if ((p[0] & 0xf8) == 0xf0)
        n = 4, v = p[0] & 0x07u, min = 0x10000;
    else
        return 0;
    for (size_t i = 1; i < n; i++) {
        if ((p[i] & 0xc0) != 0x80) /* a NUL ends it here too */
            return 0;
        v = v << 6 | (p[i] & 0x3fu);
    }
    return v < min || v > 0x10ffff || (v >= 0xd800 && v <= 0xdfff) ? 0 : n;
}

const char *gd_echo(char *dst, size_t cap, const char *s, size_t max)
{
    size_t o = 0;
    if (max + 4 > cap)
        max = cap > 4 ? cap - 4 : 0;
    for (const unsigned char *p = (const unsigned char *)s; *p;) {
        size_t n = utf8_len(p);
        int plain = n > 1 || (n == 1 && *p >= 0x20 && *p < 0x7f);
        size_t w = plain ? n : 4;
        if (o + w > max) {
            memcpy(dst + o, "...", 3);
            o += 3;
            break;
        }
        if (plain)
            memcpy(dst + o, p, n);
        else
            snprintf(dst + o, 5, "\\x%02x", *p);
        o += w;
        p += plain ? n : 1;
    }
    dst[o] = '\0';
    return dst;
}

void gd_reply_error(gd_reply *r, int code, const char *fmt, ...)
{
    char msg[GD_ERRLEN], clean[GD_ERRLEN * 4 + 4];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    /* the callers echo client text through gd_echo; this is in case one does not */
    gd_reply_json(r, code, json_pack("{s:s}", "error", gd_echo(clean, sizeof clean, msg, sizeof clean - 4)));
}

/* Equal in time independent of where they differ. */
static int same_token(const char *a, const char *b)
{
    size_t la = strlen(a), lb = strlen(b);
    unsigned char d = (unsigned char)(la != lb);
    for (size_t i = 0; i < la && i < lb; i++)
        d |= (unsigned char)(a[i] ^ b[i]);
    return d == 0;
}

static int authorized(gd_http *h, struct MHD_Connection *c)
{
    const char *v = MHD_lookup_connection_value(c, MHD_HEADER_KIND, MHD_HTTP_HEADER_AUTHORIZATION);
    return v && !strncmp(v, "Bearer ", 7) && same_token(v + 7, h->token);
}

static int on_loopback(struct MHD_Connection *c)
{
    const union MHD_ConnectionInfo *ci = MHD_get_connection_info(c, MHD_CONNECTION_INFO_CLIENT_ADDRESS);
    if (!ci || !ci->client_addr)
        return 0;
    const struct sockaddr *sa = ci->client_addr;
    if (sa->sa_family == AF_INET)
        return (ntohl(((const struct sockaddr_in *)sa)->sin_addr.s_addr) >> 24) == 127;
    if (sa->sa_family == AF_INET6) {
        const struct in6_addr *a = &((const struct sockaddr_in6 *)sa)->sin6_addr;
        return IN6_IS_ADDR_LOOPBACK(a) ||
               (IN6_IS_ADDR_V4MAPPED(a) && a->s6_addr[12] == 127);
    }
    return 0;
}

static enum MHD_Result send_reply(gd_http *h, struct MHD_Connection *c, gd_reply *r)
{
    if (!r->body || r->code < 100 || r->code > 599) /* a route that left no reply is our bug: say so */
        gd_reply_error(r, 500, "no reply was made for this request");
    if (!r->body)
        return MHD_NO; /* out of memory even for that: drop the connection */
    struct MHD_Response *resp = MHD_create_response_from_buffer(r->len, r->body, MHD_RESPMEM_MUST_FREE);
    if (!resp) {
        free(r->body);
        return MHD_NO;
    }
    r->body = NULL; /* the response owns it now */
    MHD_add_response_header(resp, MHD_HTTP_HEADER_CONTENT_TYPE, r->type ? r->type : "application/json");
    MHD_add_response_header(resp, "X-Content-Type-Options", "nosniff");
    MHD_add_response_header(resp, MHD_HTTP_HEADER_CACHE_CONTROL, "no-store");
    if (r->filename[0]) {
        char cd[256];
        snprintf(cd, sizeof cd, "attachment; filename=\"%s\"", r->filename);
        MHD_add_response_header(resp, MHD_HTTP_HEADER_CONTENT_DISPOSITION, cd);
    }
    if (r->allow)
        MHD_add_response_header(resp, MHD_HTTP_HEADER_ALLOW, r->allow);
    if (r->code == 401)
        MHD_add_response_header(resp, MHD_HTTP_HEADER_WWW_AUTHENTICATE, "Bearer realm=\"goniod\"");
    if (r->code >= 100 && r->code < 600)
        atomic_fetch_add(&h->by_code[r->code], 1);
    gd_guard_answered(h, c);
    enum MHD_Result rc = MHD_queue_response(c, (unsigned)r->code, resp);
    MHD_destroy_response(resp);
    return rc;
}

typedef struct {
    const char *name;
    int n;
} header_count;

static enum MHD_Result count_one(void *cls, enum MHD_ValueKind kind, const char *key, const char *value)
{
    header_count *hc = cls;
    (void)kind;
    (void)value;
    hc->n += key && !strcasecmp(key, hc->name);
    return MHD_YES;
}

/* How many headers named name came. */
static int count_headers(struct MHD_Connection *c, const char *name)
{
    header_count hc = {name, 0};
    MHD_get_connection_values(c, MHD_HEADER_KIND, count_one, &hc);
    return hc.n;
}

/* What is wrong with a request from its headers alone: 400 (Host
 * missing on HTTP/1.1, or twice), 414, 431, 413 (declared body too big).
 * 1 and r set, or 0. */
static int refuse_headers(struct MHD_Connection *c, const char *url, const char *version, gd_reply *r)
{
    int hosts = count_headers(c, MHD_HTTP_HEADER_HOST);
    if (hosts > 1 || (!hosts && strcmp(version, MHD_HTTP_VERSION_1_0))) {
        gd_reply_error(r, 400, "%s", hosts ? "more than one Host header" : "an HTTP/1.1 request needs a Host header");
        return 1;
    }
    if (strlen(url) > GD_URL_MAX) {
        gd_reply_error(r, 414, "the path is over %d bytes", GD_URL_MAX);
        return 1;
    }
    const union MHD_ConnectionInfo *ci = MHD_get_connection_info(c, MHD_CONNECTION_INFO_REQUEST_HEADER_SIZE);
    if (ci && ci->header_size > GD_HEADER_MAX) {
        gd_reply_error(r, 431, "the request line and headers are over %d bytes", GD_HEADER_MAX);
        return 1;
    }
    const char *cl = MHD_lookup_connection_value(c, MHD_HEADER_KIND, MHD_HTTP_HEADER_CONTENT_LENGTH);
    if (cl && strtoull(cl, NULL, 10) > GD_BODY_MAX) { /* libmicrohttpd checked it is a number */
        gd_reply_error(r, 413, "request body over %d bytes", GD_BODY_MAX);
        return 1;
    }
    return 0;
}

static void route(gd_http *h, struct MHD_Connection *c, const char *url, const char *method, const body *b,
                  gd_reply *r)
{
    const char *host = MHD_lookup_connection_value(c, MHD_HEADER_KIND, MHD_HTTP_HEADER_HOST);
    gd_req q = {method, url, c, b->data ? b->data : "", b->len, b->authorized, on_loopback(c),
                gd_host_allowed(h->cfg, host)};
    if (b->too_big)
        gd_reply_error(r, 413, "request body over %d bytes", GD_BODY_MAX);
    else
        gd_route(h, &q, r);
}

static enum MHD_Result on_request(void *cls, struct MHD_Connection *c, const char *url, const char *method,
                                  const char *version, const char *upload, size_t *upload_size, void **ctx)
{
    gd_http *h = cls;
    body *b = *ctx;
    gd_reply r = {0};
    if (!b) { /* the headers: answer now unless a body is needed (an authorized POST) */
        b = calloc(1, sizeof *b);
        if (!b)
            return MHD_NO;
        *ctx = b;
        b->authorized = authorized(h, c);
        if (!refuse_headers(c, url, version, &r) && strcmp(method, "POST") == 0 && b->authorized)
            return MHD_YES; /* a 100 Continue may go out now, then the body comes */
        if (!r.body)
            route(h, c, url, method, b, &r);
        b->answered = 1;
        return send_reply(h, c, &r);
    }
    if (b->answered) { /* the rest of a body refused early */
        *upload_size = 0;
        return MHD_YES;
    }
    if (*upload_size) { /* a piece of the body */
        if (!b->too_big && b->len + *upload_size <= GD_BODY_MAX) {
            char *p = realloc(b->data, b->len + *upload_size + 1);
            if (!p)
                return MHD_NO;
            memcpy(p + b->len, upload, *upload_size);
            b->data = p;
            b->len += *upload_size;
            b->data[b->len] = '\0';
        } else
            b->too_big = 1;
        *upload_size = 0;
        return MHD_YES;
    }
    route(h, c, url, method, b, &r);
    b->answered = 1;
    return send_reply(h, c, &r);
}

static void on_completed(void *cls, struct MHD_Connection *c, void **ctx, enum MHD_RequestTerminationCode why)
{
    gd_http *h = cls;
    body *b = *ctx;
    if (b) {
        free(b->data);
        free(b);
        *ctx = NULL;
    }
    if (why == MHD_REQUEST_TERMINATED_COMPLETED_OK)
        gd_guard_next(h, c);
}

int gd_http_start(gd_http **out, gd_daemon *d, const gd_config *c, char *err, size_t errlen)
{
    gd_http *h = calloc(1, sizeof *h);
    if (!h) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    h->d = d;
    h->cfg = c;
    if (gd_token_load(c->token_file, h->token, sizeof h->token, err, errlen)) {
        free(h);
        return -1;
    }
    struct sockaddr_storage ss;
    memset(&ss, 0, sizeof ss);
    struct sockaddr_in *v4 = (struct sockaddr_in *)&ss;
    struct sockaddr_in6 *v6 = (struct sockaddr_in6 *)&ss;
    unsigned flags = MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_POLL | MHD_USE_ERROR_LOG;
    if (inet_pton(AF_INET, c->http_address, &v4->sin_addr) == 1) {
        v4->sin_family = AF_INET;
        v4->sin_port = htons((uint16_t)c->http_port);
    } else if (inet_pton(AF_INET6, c->http_address, &v6->sin6_addr) == 1) {
        v6->sin6_family = AF_INET6;
        v6->sin6_port = htons((uint16_t)c->http_port);
        flags |= MHD_USE_IPv6;
    } else {
        snprintf(err, errlen, "[http] address = '%s' is not an IPv4 or IPv6 address", c->http_address);
        free(h);
        return -1;
    }
    if (gd_guard_start(h, err, errlen)) {
        free(h);
        return -1;
    }
    /* the idle timeout (30 s, restarted by every byte) still bounds a
     * client that stops reading an answer; the guard bounds requests */
    h->mhd = MHD_start_daemon(
        flags, (uint16_t)c->http_port, NULL, NULL, on_request, h, MHD_OPTION_EXTERNAL_LOGGER, gd_guard_log, h,
        MHD_OPTION_SOCK_ADDR, &ss, MHD_OPTION_THREAD_POOL_SIZE, (unsigned)2, MHD_OPTION_CONNECTION_TIMEOUT,
        (unsigned)30, MHD_OPTION_CONNECTION_LIMIT, (unsigned)c->http_max_connections,
        MHD_OPTION_PER_IP_CONNECTION_LIMIT, (unsigned)c->http_per_address, MHD_OPTION_NOTIFY_COMPLETED,
        on_completed, h, MHD_OPTION_NOTIFY_CONNECTION, gd_guard_notify, h, MHD_OPTION_END);
    if (!h->mhd) {
        snprintf(err, errlen, "http: cannot listen on %s:%d (in use, or not an address of this machine)",
                 c->http_address, c->http_port);
        gd_guard_stop(h);
        free(h);
        return -1;
    }
    const union MHD_DaemonInfo *info = MHD_get_daemon_info(h->mhd, MHD_DAEMON_INFO_BIND_PORT);
    h->port = info ? info->port : c->http_port;
    *out = h;
    return 0;
}

int gd_http_port(const gd_http *h)
{
    return h->port;
}

void gd_http_stop(gd_http *h)
{
    if (!h)
        return;
    MHD_stop_daemon(h->mhd); /* every connection closed: the guard has none left */
    gd_guard_stop(h);
    free(h);
}
