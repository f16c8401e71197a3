/* guard.c - what keeps slow or hostile clients from holding the server.
 *
 * libmicrohttpd's own timeout is an idle timeout: every byte restarts it,
 * so a client sending one header byte a second keeps its connection for
 * ever. Here every connection is tracked from accept to close with the
 * time its current request began; a watchdog thread shuts down (shutdown(2),
 * which libmicrohttpd then sees as the client leaving) every connection
 * that has not delivered a whole request within [http] request_timeout_s.
 * libmicrohttpd's notice of a close comes before it closes the socket, and
 * both that notice and the watchdog hold the same lock, so the watchdog
 * never touches a descriptor already given back to the system.
 *
 * libmicrohttpd's log messages come here too: they become gd_log lines,
 * at most one a second of each kind, and the answers it sends by itself
 * (malformed requests) and the connections it refuses (over the limits)
 * are counted for /metrics. Those are recognised by the text of the
 * library's messages (0.9.75); tests/test_http_hostile.c checks it. */
#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>

#include "log.h"
#include "web_int.h"

struct gd_conn {
    gd_conn *prev, *next;
    int fd;
    double since;  /* when the current request began to come in */
    int receiving; /* until the request is whole */
    int cut;       /* the watchdog shut it down */
    char peer[64];
};

static double now_mono(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* The count of lines of a kind held back. */
static void summary(int kind, long n)
{
    static const char *const what[GD_LOG_KINDS] = {
        "malformed requests refused by libmicrohttpd", "connections refused over the limits",
        "connections closed for no whole request in time", "messages of libmicrohttpd"};
    if (n > 0)
        gd_log(kind == GD_LOG_KIND_OTHER ? GD_LOG_INFO : GD_LOG_WARNING,
               "http: %ld more %s within a second (not logged one by one)", n, what[kind]);
}

void gd_guard_warn(gd_http *h, int kind, const char *fmt, ...)
{
    char msg[GD_ERRLEN];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    double t = now_mono();
    pthread_mutex_lock(&h->log_lock);
    long skipped = -1;
    if (h->log_last[kind] == 0 || t - h->log_last[kind] >= 1) {
        skipped = h->log_skipped[kind];
        h->log_skipped[kind] = 0;
        h->log_last[kind] = t;
    } else
        h->log_skipped[kind]++;
    pthread_mutex_unlock(&h->log_lock);
    summary(kind, skipped);
    if (skipped >= 0)
        gd_log(kind == GD_LOG_KIND_OTHER ? GD_LOG_INFO : GD_LOG_WARNING, "%s", msg);
}

/* The lines held back in a second gone by, as one line per kind. */
static void flush_skipped(gd_http *h, double t)
{
    for (int k = 0; k < GD_LOG_KINDS; k++) {
        pthread_mutex_lock(&h->log_lock);
        long n = t - h->log_last[k] >= 1 ? h->log_skipped[k] : 0;
        if (n) {
            h->log_skipped[k] = 0;
            h->log_last[k] = t;
        }
        pthread_mutex_unlock(&h->log_lock);
        summary(k, n);
    }
}

static void peer_of(struct MHD_Connection *c, char *out, size_t cap)
{
    const union MHD_ConnectionInfo *ci = MHD_get_connection_info(c, MHD_CONNECTION_INFO_CLIENT_ADDRESS);
    const struct sockaddr *sa = ci ? ci->client_addr : NULL;
    snprintf(out, cap, "?");
    if (sa && sa->sa_family == AF_INET)
        inet_ntop(AF_INET, &((const struct sockaddr_in *)sa)->sin_addr, out, (socklen_t)cap);
    else if (sa && sa->sa_family == AF_INET6)
        inet_ntop(AF_INET6, &((const struct sockaddr_in6 *)sa)->sin6_addr, out, (socklen_t)cap);
}

/* One pass of the watchdog over the open connections (lock held). */
static void cut_late(gd_http *h, double t)
{
    double limit = h->cfg->http_request_timeout_s;
    for (gd_conn *k = h->conns; k; k = k->next) {
        if (!k->receiving || k->cut || t - k->since < limit)
            continue;
        shutdown(k->fd, SHUT_RDWR);
        k->cut = 1;
        atomic_fetch_add(&h->dropped_timeout, 1);
        gd_guard_warn(h, GD_LOG_KIND_TIMEOUT, "http: closed a connection from %s: no whole request within %g s",
                      k->peer, limit);
    }
}

static void *watchdog(void *arg)
{
    gd_http *h = arg;
    pthread_mutex_lock(&h->lock);
    while (!h->stopping) {
        double t = now_mono();
        cut_late(h, t);
        flush_skipped(h, t);
        struct timespec until;
        clock_gettime(CLOCK_MONOTONIC, &until);
        until.tv_nsec += 200000000L; /* five passes a second: deadlines hold to 0.2 s */
        if (until.tv_nsec >= 1000000000L) {
            until.tv_sec++;
            until.tv_nsec -= 1000000000L;
        }
        pthread_cond_timedwait(&h->wake, &h->lock, &until);
    }
    pthread_mutex_unlock(&h->lock);
    return NULL;
}

int gd_guard_start(gd_http *h, char *err, size_t errlen)
{
    pthread_condattr_t ca;
    if (pthread_mutex_init(&h->lock, NULL) || pthread_mutex_init(&h->log_lock, NULL) ||
        pthread_condattr_init(&ca) || pthread_condattr_setclock(&ca, CLOCK_MONOTONIC) ||
        pthread_cond_init(&h->wake, &ca)) {
        snprintf(err, errlen, "http: cannot set up the connection guard");
        return -1;
    }
    pthread_condattr_destroy(&ca);
    int rc = pthread_create(&h->watchdog, NULL, watchdog, h);
    if (rc) {
        snprintf(err, errlen, "http: cannot start the connection watchdog: %s", strerror(rc));
        return -1;
    }
    h->guard_running = 1;
    return 0;
}

void gd_guard_stop(gd_http *h)
{
    if (!h->guard_running)
        return;
    pthread_mutex_lock(&h->lock);
    h->stopping = 1;
    pthread_cond_signal(&h->wake);
    pthread_mutex_unlock(&h->lock);
    pthread_join(h->watchdog, NULL);
    h->guard_running = 0;
    for (int k = 0; k < GD_LOG_KINDS; k++) /* what the last second held back */
        summary(k, h->log_skipped[k]);
    while (h->conns) { /* none once the daemon stopped; this is only in case */
        gd_conn *k = h->conns;
        h->conns = k->next;
        free(k);
    }
    pthread_cond_destroy(&h->wake);
    pthread_mutex_destroy(&h->lock);
    pthread_mutex_destroy(&h->log_lock);
}

void gd_guard_notify(void *cls, struct MHD_Connection *c, void **socket_context,
                     enum MHD_ConnectionNotificationCode code)
{
    gd_http *h = cls;
    if (code == MHD_CONNECTION_NOTIFY_STARTED) {
        const union MHD_ConnectionInfo *ci = MHD_get_connection_info(c, MHD_CONNECTION_INFO_CONNECTION_FD);
        gd_conn *k = calloc(1, sizeof *k);
        if (!k) { /* untracked, it could outstay any deadline: do not serve it */
            if (ci)
                shutdown(ci->connect_fd, SHUT_RDWR);
            *socket_context = NULL;
            return;
        }
        k->fd = ci ? ci->connect_fd : -1;
        k->receiving = k->fd >= 0;
        k->since = now_mono();
        peer_of(c, k->peer, sizeof k->peer);
        pthread_mutex_lock(&h->lock);
        k->next = h->conns;
        if (h->conns)
            h->conns->prev = k;
        h->conns = k;
        pthread_mutex_unlock(&h->lock);
        *socket_context = k;
        return;
    }
    gd_conn *k = *socket_context;
    if (!k)
        return;
    pthread_mutex_lock(&h->lock);
    if (k->prev)
        k->prev->next = k->next;
    else
        h->conns = k->next;
    if (k->next)
        k->next->prev = k->prev;
    pthread_mutex_unlock(&h->lock);
    free(k);
    *socket_context = NULL;
}

static gd_conn *conn_of(struct MHD_Connection *c)
{
    const union MHD_ConnectionInfo *ci = MHD_get_connection_info(c, MHD_CONNECTION_INFO_SOCKET_CONTEXT);
    return ci ? ci->socket_context : NULL;
}

void gd_guard_answered(gd_http *h, struct MHD_Connection *c)
{
    gd_conn *k = conn_of(c);
    if (!k)
        return;
    pthread_mutex_lock(&h->lock);
    k->receiving = 0;
    pthread_mutex_unlock(&h->lock);
}

void gd_guard_next(gd_http *h, struct MHD_Connection *c)
{
    gd_conn *k = conn_of(c);
    if (!k)
        return;
    pthread_mutex_lock(&h->lock);
    k->receiving = k->fd >= 0;
    k->since = now_mono();
    pthread_mutex_unlock(&h->lock);
}

void gd_guard_log(void *cls, const char *fmt, va_list ap)
{
    static const char refusal[] = "Error processing request (HTTP response code is %u";
    static const char limit[] = "Server reached connection limit";
    gd_http *h = cls;
    if (!strncmp(fmt, refusal, sizeof refusal - 1)) {
        unsigned code = va_arg(ap, unsigned);
        if (code >= 100 && code < 600)
            atomic_fetch_add(&h->by_code[code], 1);
        const char *why = MHD_get_reason_phrase_for(code);
        gd_guard_warn(h, GD_LOG_KIND_REFUSAL, "http: libmicrohttpd refused a malformed request: %u %s", code,
                      why ? why : "");
        return;
    }
    if (!strncmp(fmt, limit, sizeof limit - 1)) {
        atomic_fetch_add(&h->dropped_limit, 1);
        gd_guard_warn(h, GD_LOG_KIND_LIMIT,
                      "http: refused a connection: %d open in all or %d from its address (max_connections, "
                      "connections_per_address)",
                      h->cfg->http_max_connections, h->cfg->http_per_address);
        return;
    }
    char msg[GD_ERRLEN];
    vsnprintf(msg, sizeof msg, fmt, ap);
    msg[strcspn(msg, "\r\n")] = '\0';
    gd_guard_warn(h, GD_LOG_KIND_OTHER, "http: libmicrohttpd: %s", msg);
}
