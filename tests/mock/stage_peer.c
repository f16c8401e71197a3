/* stage_peer.c - the mock Modbus TCP stage controller: registers, motion,
 * faults. The listening socket is ours (an ephemeral port); each accepted
 * connection is handed to libmodbus with modbus_set_socket. */
#define _DEFAULT_SOURCE /* openpty, cfmakeraw */
#include "stage_peer.h"

#include <arpa/inet.h>
#include <errno.h>
#include <math.h>
#include <modbus.h>
#include <netinet/in.h>
#include <poll.h>
#include <pty.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

/* The default map of drivers/stage_modbus.c. */
enum { R_DIRECT = 0x58, R_COMMAND = 0x7D, R_STATUS = 0x7F, R_ALARM = 0x80, R_FEEDBACK = 0xCC, N_REGS = 0x100 };
enum { C_HOME = 0x10, C_STOP = 0x20, C_RESET = 0x80 };
enum { S_READY = 0x20, S_ALARM = 0x80, S_BUSY = 0x100, S_MOVING = 0x2000, S_INPOS = 0x4000 };

typedef struct {
    double pos;      /* steps, continuous */
    double target;
    double speed;    /* steps per simulated second */
    int moving;
    long alarm;
    double last;     /* real time of the last update */
} motion;

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

static long get32(const uint16_t *w) { return (long)(int32_t)(((uint32_t)w[0] << 16) | w[1]); }

static void put32(uint16_t *w, long v)
{
    uint32_t u = (uint32_t)(int32_t)v;
    w[0] = (uint16_t)(u >> 16);
    w[1] = (uint16_t)(u & 0xFFFF);
}

static void advance(mock_stage_peer *p, motion *m)
{
    double t = now(), dt = (t - m->last) * (p->f.time_scale > 0 ? p->f.time_scale : 1.0);
    m->last = t;
    if (!m->moving || p->f.stuck)
        return;
    double d = m->target - m->pos, step = m->speed * dt;
    if (step >= d && -step <= d) {
        m->pos = m->target + p->f.drift_steps;
        m->moving = 0;
    } else
        m->pos += d > 0 ? step : -step;
}

static void publish(const motion *m, modbus_mapping_t *map)
{
    uint16_t *r = map->tab_registers;
    r[R_STATUS] = (uint16_t)(m->moving ? S_BUSY | S_MOVING : S_READY | S_INPOS) | (m->alarm ? S_ALARM : 0);
    put32(r + R_ALARM, m->alarm);
    put32(r + R_FEEDBACK, lround(m->pos));
}

/* What a write asked for: a move (trigger in the direct block), a command. */
static void act(mock_stage_peer *p, motion *m, modbus_mapping_t *map)
{
    uint16_t *r = map->tab_registers;
    if (get32(r + R_DIRECT + 10)) {
        put32(r + R_DIRECT + 10, 0);
        if (!m->alarm) {
            m->target = (double)get32(r + R_DIRECT + 2);
            long sp = get32(r + R_DIRECT + 4);
            m->speed = sp > 0 ? (double)sp : 1000.0;
            m->moving = 1;
            m->alarm = p->f.alarm_code;
            if (m->alarm)
                m->moving = 0;
        }
    }
    uint16_t c = r[R_COMMAND];
    if (c & C_RESET)
        m->alarm = 0;
    if (c & C_STOP)
        m->moving = 0;
    if ((c & C_HOME) && !m->alarm) {
        m->target = 0.0;
        m->speed = 2000.0;
        m->moving = 1;
    }
    r[R_COMMAND] = c & ~(C_HOME | C_STOP | C_RESET); /* acted on once */
}

/* Answer requests on ctx (socket fd) until the client leaves or p->stop. */
static void serve_ctx(mock_stage_peer *p, modbus_t *ctx, int fd, motion *m, modbus_mapping_t *map)
{
    uint8_t q[MODBUS_TCP_MAX_ADU_LENGTH > MODBUS_RTU_MAX_ADU_LENGTH ? MODBUS_TCP_MAX_ADU_LENGTH
                                                                    : MODBUS_RTU_MAX_ADU_LENGTH];
    int served = 0;
    while (!p->stop) {
        struct pollfd pf = {fd, POLLIN, 0};
        advance(p, m);
        if (poll(&pf, 1, 5) <= 0)
            continue;
        int rc = modbus_receive(ctx, q);
        if (rc == -1) {
            if (p->rtu && errno != ECONNRESET)
                continue; /* a garbled frame on the line: wait for the next */
            break;        /* the client left */
        }
        if (rc == 0)
            continue;
        advance(p, m);
        publish(m, map);
        if (p->f.delay_ms > 0 && p->requests < p->f.delay_count) {
            struct timespec d = {p->f.delay_ms / 1000, (p->f.delay_ms % 1000) * 1000000L};
            nanosleep(&d, NULL);
        }
        p->requests++;
        modbus_reply(ctx, q, rc, map);
        act(p, m, map);
        publish(m, map);
        if (p->f.drop_after > 0 && ++served >= p->f.drop_after)
            break; /* the peer disappears */
    }
}

static void serve_client(mock_stage_peer *p, int fd, motion *m, modbus_mapping_t *map)
{
    modbus_t *ctx = modbus_new_tcp("127.0.0.1", p->port);
    if (!ctx) {
        close(fd);
        return;
    }
    modbus_set_socket(ctx, fd);
    serve_ctx(p, ctx, fd, m, map);
    modbus_close(ctx); /* closes fd */
    modbus_free(ctx);
}

/* RTU: one line, the pty's master side, for the whole run. */
static void *serve_rtu(void *vp)
{
    mock_stage_peer *p = vp;
    modbus_mapping_t *map = modbus_mapping_new(0, 0, N_REGS, 0);
    modbus_t *ctx = modbus_new_rtu(p->slave_path, 9600, 'E', 8, 1);
    if (map && ctx) {
        motion m = {0};
        m.last = now();
        modbus_set_slave(ctx, 1);
        modbus_set_socket(ctx, p->listen_fd);
        serve_ctx(p, ctx, p->listen_fd, &m, map);
    }
    if (ctx)
        modbus_free(ctx); /* the master fd is closed by stop */
    modbus_mapping_free(map);
    return NULL;
}

void *mock_stage_peer_serve(void *vp)
{
    mock_stage_peer *p = vp;
    modbus_mapping_t *map = modbus_mapping_new(0, 0, N_REGS, 0);
    if (!map)
        return NULL;
    motion m = {0};
    m.last = now();
    while (!p->stop) {
        struct pollfd pf = {p->listen_fd, POLLIN, 0};
        advance(p, &m);
        if (poll(&pf, 1, 20) <= 0)
            continue;
        int fd = accept(p->listen_fd, NULL, NULL);
        if (fd >= 0)
            serve_client(p, fd, &m, map);
    }
    modbus_mapping_free(map);
    return NULL;
}

int mock_stage_peer_start(mock_stage_peer *p, const mock_stage_faults *f)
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
    socklen_t len = sizeof a;
    if (bind(p->listen_fd, (struct sockaddr *)&a, sizeof a) || listen(p->listen_fd, 4) ||
        getsockname(p->listen_fd, (struct sockaddr *)&a, &len)) {
        close(p->listen_fd);
        return -1;
    }
    p->port = ntohs(a.sin_port);
    if (pthread_create(&p->thread, NULL, mock_stage_peer_serve, p)) {
        close(p->listen_fd);
        return -1;
    }
    return 0;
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
    if (pthread_create(&p->thread, NULL, serve_rtu, p)) {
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
