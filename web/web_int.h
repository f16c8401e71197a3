/* web_int.h - what the HTTP server's files share: a request as the routes
 * see it, the reply they fill, the server's counters. Internal to web/. */
#ifndef GD_WEB_INT_H
#define GD_WEB_INT_H

#include <jansson.h>
#include <microhttpd.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdatomic.h>

#include "http.h"

#define GD_BODY_MAX 65536
/* Beyond these we answer 414 and 431 ourselves (as JSON); libmicrohttpd
 * answers (HTML) only what does not fit its 32 KiB connection memory. */
#define GD_URL_MAX 2048
#define GD_HEADER_MAX 8192

typedef struct {
    const char *method, *path;
    struct MHD_Connection *conn;
    const char *body;
    size_t body_len;
    int authorized; /* a valid bearer token came with it */
    int loopback;   /* the client is on 127.0.0.0/8 or ::1 */
    int host_ok;    /* the Host header names this server (gd_host_allowed) */
} gd_req;

typedef struct {
    int code;
    char *body;           /* malloc'd */
    size_t len;
    const char *type;     /* Content-Type */
    char filename[192];   /* set: a download (Content-Disposition) */
    const char *allow;    /* set: the Allow header of a 405 */
} gd_reply;

typedef struct gd_conn gd_conn; /* an open connection (guard.c) */

enum { GD_LOG_KIND_REFUSAL, GD_LOG_KIND_LIMIT, GD_LOG_KIND_TIMEOUT, GD_LOG_KIND_OTHER, GD_LOG_KINDS };

struct gd_http {
    struct MHD_Daemon *mhd;
    gd_daemon *d;
    const gd_config *cfg;
    char token[128];
    int port;
    atomic_long by_code[600]; /* responses sent, ours and libmicrohttpd's, by status code */
    atomic_long dropped_limit, dropped_timeout; /* connections closed without an answer */
    /* guard.c: the open connections and the watchdog of their deadline */
    pthread_mutex_t lock;
    pthread_cond_t wake;
    pthread_t watchdog;
    int guard_running, stopping;
    gd_conn *conns;
    /* guard.c: log lines of one kind at most once a second */
    pthread_mutex_t log_lock;
    double log_last[GD_LOG_KINDS];
    long log_skipped[GD_LOG_KINDS];
};

/* A JSON reply (takes o). */
void gd_reply_json(gd_reply *r, int code, json_t *o);

/* {"error": message} with code. */
void gd_reply_error(gd_reply *r, int code, const char *fmt, ...) __attribute__((format(printf, 3, 4)));

/* A reply of bytes (takes body). */
void gd_reply_bytes(gd_reply *r, int code, const char *type, char *body, size_t len);

/* Client text fit for an error message: at most max bytes of s (cap must
 * exceed max + 4), cut only between characters and then ended by "...";
 * valid UTF-8 is kept, every other byte and control characters become
 * \xNN, so jansson always takes it. Returns dst. */
const char *gd_echo(char *dst, size_t cap, const char *s, size_t max);

/* Whether a Host header value names this server: localhost, 127.0.0.1,
 * [::1], the listening address or one of [http] allowed_hosts, with any
 * port or none, letters in any case. NULL (no Host) is allowed: only
 * HTTP/1.0 gets this far without one. */
int gd_host_allowed(const gd_config *c, const char *host);

/* The guard (guard.c): start its watchdog thread before the daemon,
 * stop it after. Start: 0, or -1 with a message. */
int gd_guard_start(gd_http *h, char *err, size_t errlen);
void gd_guard_stop(gd_http *h);

/* MHD_OPTION_NOTIFY_CONNECTION: every connection is tracked from its
 * accept to its close, with the time its current request began. */
void gd_guard_notify(void *cls, struct MHD_Connection *c, void **socket_context,
                     enum MHD_ConnectionNotificationCode code);

/* The request on c is whole (an answer is queued): its deadline is off. */
void gd_guard_answered(gd_http *h, struct MHD_Connection *c);

/* The answer on c is sent and the connection stays open: the next
 * request's deadline starts now. */
void gd_guard_next(gd_http *h, struct MHD_Connection *c);

/* MHD_OPTION_EXTERNAL_LOGGER: libmicrohttpd's messages as gd_log lines,
 * at most one a second of each kind and then a count of those held back:
 * its own error answers (warnings, counted by code), its refused
 * connections (warnings, counted as dropped), anything else (info). */
void gd_guard_log(void *cls, const char *fmt, va_list ap);

/* A line of one kind, at most once a second (see gd_guard_log). */
void gd_guard_warn(gd_http *h, int kind, const char *fmt, ...) __attribute__((format(printf, 3, 4)));

/* Route a request: every path and method, bad ones included. */
void gd_route(gd_http *h, const gd_req *q, gd_reply *r);

/* GET /metrics. */
void gd_metrics(gd_http *h, gd_reply *r);

/* The page at / (web/page.html, compiled in). */
extern const char gd_page_html[];

#endif
