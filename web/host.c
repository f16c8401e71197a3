/* host.c - which Host headers name this server. Loopback reads need no
 * token, so a page of another origin whose name an attacker re-points
 * at 127.0.0.1 (DNS rebinding) could read the lab's data through the
 * browser; that browser still sends the attacker's name as Host, which
 * is what is checked here. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "web_int.h"

static int same(const char *a, size_t n, const char *b)
{
    return strlen(b) == n && !strncasecmp(a, b, n);
}

/* Whether the n bytes at name are one of the comma list's items. */
static int listed(const char *name, size_t n, const char *list)
{
    for (const char *p = list; *p;) {
        size_t len = strcspn(p, ",");
        if (len == n && !strncasecmp(p, name, n))
            return 1;
        p += len + (p[len] == ',');
    }
    return 0;
}

int gd_host_allowed(const gd_config *c, const char *host)
{
    if (!host)
        return 1;
    size_t n;
    if (host[0] == '[') {
        const char *end = strchr(host, ']');
        if (!end)
            return 0;
        n = (size_t)(end - host) + 1;
    } else
        n = strcspn(host, ":");
    const char *port = host + n;
    if (*port) { /* ":" and a port number, any (behind a forwarded port it differs from ours) */
        size_t digits = strspn(port + 1, "0123456789");
        if (*port != ':' || !digits || digits > 5 || port[1 + digits] || atol(port + 1) > 65535)
            return 0;
    }
    char listen[80];
    snprintf(listen, sizeof listen, strchr(c->http_address, ':') ? "[%s]" : "%s", c->http_address);
    return n > 0 && (same(host, n, "localhost") || same(host, n, "127.0.0.1") || same(host, n, "[::1]") ||
                     same(host, n, listen) || listed(host, n, c->http_allowed_hosts));
}
