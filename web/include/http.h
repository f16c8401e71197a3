/* http.h - goniod's HTTP endpoint (libmicrohttpd): the JSON API under
 * /api/v1, /metrics for Prometheus, and the page at / (compiled in).
 *
 * Reads never touch the instrument: status is the daemon's snapshot, the
 * rest comes from the store (each request its own SQLite connection, so a
 * reader never blocks the scan's writes in WAL mode). Control requests
 * need "Authorization: Bearer TOKEN"; reads need it too when the config
 * says so or the client is not on loopback, and a tokenless read must
 * name this server as its Host (421 otherwise). Every bad request gets a
 * 4xx with a JSON body {"error": "..."}, except the malformed ones that
 * libmicrohttpd answers itself (counted and logged all the same).
 * Connections are limited per client address and in all, and each must
 * deliver a whole request within [http] request_timeout_s. */
#ifndef GD_HTTP_H
#define GD_HTTP_H

#include <stddef.h>

#include "config.h"
#include "daemon.h"
#include "token.h"

typedef struct gd_http gd_http;

/* Read (or create, mode 0600) the token file, bind address:port from the
 * config (port 0: any free port) and serve on two threads (and a third
 * that closes connections past their request deadline). 0 or -1 with a
 * message: the token file (gd_token_load's), an address that is neither
 * IPv4 nor IPv6, the connection guard's thread not starting, the address
 * and port not to be listened on (in use, or not this machine's:
 * libmicrohttpd tells no more), or out of memory. */
int gd_http_start(gd_http **h, gd_daemon *d, const gd_config *c, char *err, size_t errlen);

/* The port actually bound. Never fails. */
int gd_http_port(const gd_http *h);

/* Closes every connection, stops the threads and frees h (NULL: nothing).
 * Never fails. */
void gd_http_stop(gd_http *h);

#endif
