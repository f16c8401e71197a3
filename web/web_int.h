/* web_int.h - what the HTTP server's files share: a request as the routes
 * see it, the reply they fill, the server's counters. Internal to web/. */
#ifndef GD_WEB_INT_H
#define GD_WEB_INT_H

#include <jansson.h>
#include <microhttpd.h>
#include <stdatomic.h>

#include "http.h"

#define GD_BODY_MAX 65536

typedef struct {
    const char *method, *path;
    struct MHD_Connection *conn;
    const char *body;
    size_t body_len;
    int authorized; /* a valid bearer token came with it */
    int loopback;   /* the client is on 127.0.0.0/8 or ::1 */
} gd_req;

typedef struct {
    int code;
    char *body;           /* malloc'd */
    size_t len;
    const char *type;     /* Content-Type */
    char filename[192];   /* set: a download (Content-Disposition) */
    const char *allow;    /* set: the Allow header of a 405 */
} gd_reply;

struct gd_http {
    struct MHD_Daemon *mhd;
    gd_daemon *d;
    const gd_config *cfg;
    char token[128];
    int port;
    atomic_long by_code[600]; /* responses sent, by status code */
};

/* A JSON reply (takes o). */
void gd_reply_json(gd_reply *r, int code, json_t *o);

/* {"error": message} with code. */
void gd_reply_error(gd_reply *r, int code, const char *fmt, ...) __attribute__((format(printf, 3, 4)));

/* A reply of bytes (takes body). */
void gd_reply_bytes(gd_reply *r, int code, const char *type, char *body, size_t len);

/* Route a request: every path and method, bad ones included. */
void gd_route(gd_http *h, const gd_req *q, gd_reply *r);

/* GET /metrics. */
void gd_metrics(gd_http *h, gd_reply *r);

/* The page at / (web/page.html, compiled in). */
extern const char gd_page_html[];

#endif
