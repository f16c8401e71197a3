/* server.c - libmicrohttpd around the routes: a pool of two threads, a
 * body limit (413 beyond it), the bearer token checked in constant time,
 * and every reply counted by status code for /metrics. Bodies are
 * collected per request in the connection's context. */
#include <arpa/inet.h>
#include <netinet/in.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "log.h"
#include "web_int.h"

typedef struct {
    char *data;
    size_t len;
    int too_big;
} body;

void gd_reply_bytes(gd_reply *r, int code, const char *type, char *data, size_t len)
{
    free(r->body);
    r->code = code;
    r->type = type;
    r->body = data;
    r->len = len;
}

void gd_reply_json(gd_reply *r, int code, json_t *o)
{
    char *s = o ? json_dumps(o, JSON_COMPACT) : NULL;
    json_decref(o);
    if (!s) {
        gd_reply_bytes(r, 500, "application/json", strdup("{\"error\":\"out of memory\"}"), 25);
        return;
    }
    gd_reply_bytes(r, code, "application/json", s, strlen(s));
}

void gd_reply_error(gd_reply *r, int code, const char *fmt, ...)
{
    char msg[600];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    gd_reply_json(r, code, json_pack("{s:s}", "error", msg));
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
    enum MHD_Result rc = MHD_queue_response(c, (unsigned)r->code, resp);
    MHD_destroy_response(resp);
    return rc;
}

static enum MHD_Result on_request(void *cls, struct MHD_Connection *c, const char *url, const char *method,
                                  const char *version, const char *upload, size_t *upload_size, void **ctx)
{
    (void)version;
    gd_http *h = cls;
    body *b = *ctx;
    if (!b) { /* the headers: set up the body */
        b = calloc(1, sizeof *b);
        if (!b)
            return MHD_NO;
        *ctx = b;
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
    gd_reply r = {0};
    gd_req q = {method, url, c, b->data ? b->data : "", b->len, authorized(h, c), on_loopback(c)};
    if (b->too_big)
        gd_reply_error(&r, 413, "request body over %d bytes", GD_BODY_MAX);
    else
        gd_route(h, &q, &r);
    return send_reply(h, c, &r);
}

static void on_completed(void *cls, struct MHD_Connection *c, void **ctx, enum MHD_RequestTerminationCode why)
{
    (void)cls;
    (void)c;
    (void)why;
    body *b = *ctx;
    if (b) {
        free(b->data);
        free(b);
        *ctx = NULL;
    }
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
    h->mhd = MHD_start_daemon(flags, (uint16_t)c->http_port, NULL, NULL, on_request, h, MHD_OPTION_SOCK_ADDR, &ss,
                              MHD_OPTION_THREAD_POOL_SIZE, (unsigned)2, MHD_OPTION_CONNECTION_TIMEOUT,
                              (unsigned)30, MHD_OPTION_CONNECTION_LIMIT, (unsigned)64,
                              MHD_OPTION_NOTIFY_COMPLETED, on_completed, h, MHD_OPTION_END);
    if (!h->mhd) {
        snprintf(err, errlen, "http: cannot listen on %s:%d (in use, or not an address of this machine)",
                 c->http_address, c->http_port);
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
    MHD_stop_daemon(h->mhd);
    free(h);
}
