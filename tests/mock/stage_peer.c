/* stage_peer.c - the mock stage controller's link: Modbus TCP on a socket
 * of ours handed to libmodbus (modbus_set_socket), or RTU on the master
 * side of a pseudo-terminal; unit ids, late replies and dropped links
 * here, everything the registers mean in stage_ctl.c. */
#define _DEFAULT_SOURCE /* openpty, cfmakeraw */
#include "stage_peer.h"

#include <arpa/inet.h>
#include <errno.h>
#include <modbus.h>
#include <netinet/in.h>
#include <poll.h>
#include <pty.h>
#include <stdint.h>
#include <string.h>
#include <sys/socket.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "stage_ctl.h"

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

static void late_reply(mock_stage_peer *p)
{
    if (p->f.delay_ms > 0 && p->requests < p->f.delay_count) {
        struct timespec d = {p->f.delay_ms / 1000, (p->f.delay_ms % 1000) * 1000000L};
        nanosleep(&d, NULL);
    }
}

/* One request of rc bytes: refused with an exception, or carried out and
 * answered. RTU broadcasts (unit 0) are carried out unanswered. */
static void answer(mock_stage_peer *p, modbus_t *ctx, mock_ctl *c, modbus_mapping_t *map, const uint8_t *q, int rc)
{
    int hl = modbus_get_header_length(ctx), unit = q[hl - 1];
    int broadcast = p->rtu && unit == MODBUS_BROADCAST_ADDRESS;
    mock_ctl_advance(c, now());
    int e = !p->rtu && unit != c->f.unit ? MODBUS_EXCEPTION_GATEWAY_TARGET : mock_ctl_check(c, q + hl, rc - hl);
    late_reply(p);
    p->requests++;
    if (e) {
        if (!broadcast)
            modbus_reply_exception(ctx, q, (unsigned)e);
        return;
    }
    /* read and acted on at one instant, before the answer leaves: a client
     * knows a start happened between its request and the answer */
    uint16_t old = map->tab_registers[MOCK_R_COMMAND];
    double t = now();
    mock_ctl_advance(c, t);
    mock_ctl_publish(c, t);
    modbus_reply(ctx, q, rc, map);
    mock_ctl_act(c, q + hl, rc - hl, old, t);
}

/* An RTU context on the pty for our unit (libmodbus then ignores frames
 * for other units). NULL when out of memory. */
static modbus_t *rtu_ctx(mock_stage_peer *p, int unit)
{
    modbus_t *ctx = modbus_new_rtu(p->slave_path, 9600, 'E', 8, 1);
    if (ctx) {
        modbus_set_slave(ctx, unit);
        modbus_set_socket(ctx, p->listen_fd);
    }
    return ctx;
}

/* Answer requests on *ctx (socket fd) until the client leaves or p->stop. */
static void serve_ctx(mock_stage_peer *p, modbus_t **ctxp, int fd, mock_ctl *c, modbus_mapping_t *map)
{
    uint8_t q[MODBUS_TCP_MAX_ADU_LENGTH > MODBUS_RTU_MAX_ADU_LENGTH ? MODBUS_TCP_MAX_ADU_LENGTH
                                                                    : MODBUS_RTU_MAX_ADU_LENGTH];
    int served = 0;
    while (!p->stop) {
        struct pollfd pf = {fd, POLLIN, 0};
        mock_ctl_advance(c, now());
        if (poll(&pf, 1, 5) <= 0)
            continue;
        modbus_t *ctx = *ctxp;
        int rc = modbus_receive(ctx, q);
        if (rc == -1) {
            if (p->rtu && errno != ECONNRESET)
                continue; /* a garbled frame on the line: wait for the next */
            break;        /* the client left */
        }
        if (rc == 0 && p->rtu) {
            /* a frame for another unit: libmodbus would now take the next
             * frame for that unit's answer, which on a bus where nobody
             * answers is the next request; a fresh context listens anew */
            modbus_free(ctx);
            if (!(*ctxp = rtu_ctx(p, c->f.unit)))
                break;
            continue;
        }
        if (rc == 0)
            continue;
        answer(p, ctx, c, map, q, rc);
        if (p->f.drop_after > 0 && ++served >= p->f.drop_after)
            break; /* the peer disappears */
    }
}

static void serve_client(mock_stage_peer *p, int fd, mock_ctl *c, modbus_mapping_t *map)
{
    modbus_t *ctx = modbus_new_tcp("127.0.0.1", p->port);
    if (!ctx) {
        close(fd);
        return;
    }
    modbus_set_socket(ctx, fd);
    serve_ctx(p, &ctx, fd, c, map);
    modbus_close(ctx); /* closes fd */
    modbus_free(ctx);
}

/* RTU: one line, the pty's master side, for the whole run. */
static void *serve_rtu(void *vp)
{
    mock_stage_peer *p = vp;
    modbus_mapping_t *map = modbus_mapping_new(0, 0, MOCK_N_REGS, 0);
    modbus_t *ctx = NULL;
    mock_ctl c;
    if (map) {
        mock_ctl_init(&c, &p->f, map->tab_registers, now());
        ctx = rtu_ctx(p, c.f.unit);
    }
    if (ctx)
        serve_ctx(p, &ctx, p->listen_fd, &c, map);
    if (ctx)
        modbus_free(ctx); /* the master fd is closed by stop */
    modbus_mapping_free(map);
    return NULL;
}

void *mock_stage_peer_serve(void *vp)
{
    mock_stage_peer *p = vp;
    modbus_mapping_t *map = modbus_mapping_new(0, 0, MOCK_N_REGS, 0);
    if (!map)
        return NULL;
    mock_ctl c;
    mock_ctl_init(&c, &p->f, map->tab_registers, now());
    while (!p->stop) {
        struct pollfd pf = {p->listen_fd, POLLIN, 0};
        mock_ctl_advance(&c, now());
        if (poll(&pf, 1, 20) <= 0)
            continue;
        int fd = accept(p->listen_fd, NULL, NULL);
        if (fd >= 0)
            serve_client(p, fd, &c, map);
    }
    modbus_mapping_free(map);
    return NULL;
}

int mock_stage_peer_start_port(mock_stage_peer *p, const mock_stage_faults *f, int port)
{
    memset(p, 0, sizeof *p);
    if (f)
        p->f = *f;
    p->listen_fd = socket(AF_INET, SOCK_STREAM, 0);
    if (p->listen_fd < 0)
        return -1;
    int one = 1;
    setsockopt(p->listen_fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    struct sockaddr_in a = {0};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = htons((uint16_t)port);
    socklen_t len = sizeof a;
    if (port < 0 || port > 65535 || bind(p->listen_fd, (struct sockaddr *)&a, sizeof a) ||
        listen(p->listen_fd, 4) || getsockname(p->listen_fd, (struct sockaddr *)&a, &len)) {
        int e = port < 0 || port > 65535 ? EINVAL : errno;
        close(p->listen_fd);
        errno = e;
        return -1;
    }
    p->port = ntohs(a.sin_port);
    if ((errno = pthread_create(&p->thread, NULL, mock_stage_peer_serve, p))) {
        close(p->listen_fd);
        return -1;
    }
    return 0;
}

int mock_stage_peer_start(mock_stage_peer *p, const mock_stage_faults *f)
{
    return mock_stage_peer_start_port(p, f, 0);
}

int mock_stage_peer_start_rtu(mock_stage_peer *p, const mock_stage_faults *f)
{
    memset(p, 0, sizeof *p);
    if (f)
        p->f = *f;
    int slave;
    if (openpty(&p->listen_fd, &slave, p->slave_path, NULL, NULL))
        return -1;
    struct termios t;
    tcgetattr(p->listen_fd, &t);
    cfmakeraw(&t);
    tcsetattr(p->listen_fd, TCSANOW, &t);
    close(slave); /* the driver opens it by name */
    p->rtu = 1;
    if ((errno = pthread_create(&p->thread, NULL, serve_rtu, p))) {
        close(p->listen_fd);
        return -1;
    }
    return 0;
}

void mock_stage_peer_stop(mock_stage_peer *p)
{
    p->stop = 1;
    pthread_join(p->thread, NULL);
    close(p->listen_fd);
}
