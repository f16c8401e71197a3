/* stage_modbus.c - a rotation-stage controller over Modbus RTU or TCP
 * (libmodbus).
 *
 * The register map is configurable; its default is modelled on a common
 * class of stepper controllers with "direct data operation": 32-bit values
 * as two holding registers, upper word first; a direct-operation block
 * (operation type, position, speed, acceleration, deceleration, trigger:
 * writing the block starts the move); a command register whose bits start,
 * home, stop and reset alarms (pulsed: set, then cleared); a status
 * register (ready, alarm, busy, moving, in-position); the alarm code and the
 * feedback position. Timeouts, CRC errors and a dropped connection are
 * retried (reconnecting), each retry reported (a recovered fault leaves no
 * error, so it would otherwise be silent); an exception response is an
 * error at once. */
#include <errno.h>
#include <modbus.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "stage.h"

typedef struct {
    long direct, command, status, alarm, feedback;    /* register addresses */
    long op_absolute, speed, accel, decel;             /* direct-operation values */
    long cmd_start, cmd_home, cmd_stop, cmd_reset;     /* command bits */
    long st_ready, st_alarm, st_busy, st_moving;       /* status bits */
} reg_map;

typedef struct {
    modbus_t *ctx;
    int tcp;
    long retries;
    reg_map r;
    drv_reporter rep;
    char rs485[8], device[128]; /* RTU: the mode asked for, re-applied on every reconnect */
} mb_stage;

/* Default map (README "Modbus stage register map"). */
static const struct { const char *key; long def; size_t off; } map_keys[] = {
    {"reg_direct", 0x0058, offsetof(reg_map, direct)},    {"reg_command", 0x007D, offsetof(reg_map, command)},
    {"reg_status", 0x007F, offsetof(reg_map, status)},    {"reg_alarm", 0x0080, offsetof(reg_map, alarm)},
    {"reg_feedback", 0x00CC, offsetof(reg_map, feedback)}, {"op_absolute", 1, offsetof(reg_map, op_absolute)},
    {"speed", 2000, offsetof(reg_map, speed)},            {"accel", 1500, offsetof(reg_map, accel)},
    {"decel", 1500, offsetof(reg_map, decel)},            {"cmd_start", 0x0008, offsetof(reg_map, cmd_start)},
    {"cmd_home", 0x0010, offsetof(reg_map, cmd_home)},    {"cmd_stop", 0x0020, offsetof(reg_map, cmd_stop)},
    {"cmd_alarm_reset", 0x0080, offsetof(reg_map, cmd_reset)}, {"st_ready", 0x0020, offsetof(reg_map, st_ready)},
    {"st_alarm", 0x0080, offsetof(reg_map, st_alarm)},    {"st_busy", 0x0100, offsetof(reg_map, st_busy)},
    {"st_moving", 0x2000, offsetof(reg_map, st_moving)},
};

/* Errors worth a retry: the link, not the controller's answer. */
static int transient(int e)
{
    return e == ETIMEDOUT || e == EMBBADCRC || e == ECONNRESET || e == EPIPE || e == EBADF || e == ECONNREFUSED ||
           e == EMBBADDATA || e == EIO;
}

typedef int (*mb_op)(mb_stage *m, void *arg);

static int set_rs485(mb_stage *m, char *err, size_t errlen);

/* Close and open the link again (RS485 mode goes with the descriptor). 0,
 * or the errno of the failure. */
static int reconnect(mb_stage *m)
{
    char e2[DRV_ERRLEN];
    modbus_close(m->ctx);
    if (modbus_connect(m->ctx) == -1)
        return errno ? errno : EIO;
    return set_rs485(m, e2, sizeof e2) ? EIO : 0;
}

/* After a timeout or a reply that was not ours: the late answer to the
 * request given up on is still on its way, and read by the retry it
 * would be taken for the retry's answer's (a wrong transaction id:
 * "Invalid data") and cost the retry too. Discard what arrives for one
 * response timeout before asking again. */
static void drain(mb_stage *m)
{
    uint32_t sec = 0, usec = 0;
    modbus_get_response_timeout(m->ctx, &sec, &usec);
    double until = drv_now() + sec + 1e-6 * usec;
    struct timespec tick = {0, 10000000};
    do {
        modbus_flush(m->ctx);
        nanosleep(&tick, NULL);
    } while (drv_now() < until);
    modbus_flush(m->ctx);
}

static int with_retries(mb_stage *m, mb_op op, void *arg, const char *what, char *err, size_t errlen)
{
    int e = 0, lost = 0;
    for (long a = 0; a <= m->retries; a++) {
        if (op(m, arg) != -1)
            return 0;
        e = errno;
        if (!transient(e))
            break;
        int link = e != ETIMEDOUT && e != EMBBADCRC && e != EMBBADDATA;
        if (a < m->retries)
            drv_report(&m->rep, DRV_NOTE_RETRY, "modbus %s: %s; retry %ld of %ld%s", what, modbus_strerror(e), a + 1,
                       m->retries, link ? " (reconnecting)" : "");
        if (link) /* the link broke: reconnect */
            lost = reconnect(m);
        else
            drain(m);
    }
    if (lost)
        snprintf(err, errlen, "modbus %s: connection lost, reconnecting: %s", what, modbus_strerror(lost));
    else
        snprintf(err, errlen, "modbus %s: %s", what, modbus_strerror(e));
    return -1;
}

struct regs { int addr, n; uint16_t *v; };

static int op_read(mb_stage *m, void *a)
{
    struct regs *r = a;
    return modbus_read_registers(m->ctx, r->addr, r->n, r->v) == r->n ? 0 : -1;
}

static int op_write(mb_stage *m, void *a)
{
    struct regs *r = a;
    return modbus_write_registers(m->ctx, r->addr, r->n, r->v) == r->n ? 0 : -1;
}

static void put32(uint16_t *w, long v)
{
    uint32_t u = (uint32_t)(int32_t)v;
    w[0] = (uint16_t)(u >> 16);
    w[1] = (uint16_t)(u & 0xFFFF);
}

static long get32(const uint16_t *w)
{
    return (long)(int32_t)(((uint32_t)w[0] << 16) | w[1]);
}

static int pulse_command(mb_stage *m, long bits, const char *what, char *err, size_t errlen)
{
    uint16_t v = (uint16_t)bits, zero = 0;
    struct regs set = {(int)m->r.command, 1, &v}, clr = {(int)m->r.command, 1, &zero};
    return with_retries(m, op_write, &set, what, err, errlen) || with_retries(m, op_write, &clr, what, err, errlen)
               ? -1
               : 0;
}

static int mb_start_move(void *hw, long steps, char *err, size_t errlen)
{
    mb_stage *m = hw;
    uint16_t blk[12];
    put32(blk, m->r.op_absolute);
    put32(blk + 2, steps);
    put32(blk + 4, m->r.speed);
    put32(blk + 6, m->r.accel);
    put32(blk + 8, m->r.decel);
    put32(blk + 10, 1); /* trigger */
    struct regs w = {(int)m->r.direct, 12, blk};
    return with_retries(m, op_write, &w, "direct operation", err, errlen);
}

static int mb_start_home(void *hw, char *err, size_t errlen)
{
    mb_stage *m = hw;
    return pulse_command(m, m->r.cmd_home, "home", err, errlen);
}

static int mb_status(void *hw, int *moving, int *alarm, long *code, char *err, size_t errlen)
{
    mb_stage *m = hw;
    uint16_t st, ac[2];
    struct regs rs = {(int)m->r.status, 1, &st}, ra = {(int)m->r.alarm, 2, ac};
    if (with_retries(m, op_read, &rs, "status", err, errlen))
        return -1;
    *moving = (st & (m->r.st_busy | m->r.st_moving)) != 0;
    *alarm = (st & m->r.st_alarm) != 0;
    *code = 0;
    if (*alarm && with_retries(m, op_read, &ra, "alarm code", err, errlen) == 0)
        *code = get32(ac);
    return 0;
}

static int mb_read_steps(void *hw, long *steps, char *err, size_t errlen)
{
    mb_stage *m = hw;
    uint16_t v[2];
    struct regs r = {(int)m->r.feedback, 2, v};
    if (with_retries(m, op_read, &r, "feedback position", err, errlen))
        return -1;
    *steps = get32(v);
    return 0;
}

static int mb_stop(void *hw, char *err, size_t errlen)
{
    mb_stage *m = hw;
    return pulse_command(m, m->r.cmd_stop, "stop", err, errlen);
}

static int mb_reset_alarm(void *hw, char *err, size_t errlen)
{
    mb_stage *m = hw;
    return pulse_command(m, m->r.cmd_reset, "alarm reset", err, errlen);
}

static void mb_close(void *hw)
{
    mb_stage *m = hw;
    if (!m)
        return;
    modbus_close(m->ctx);
    modbus_free(m->ctx);
    free(m);
}

static const drv_stage_hw mb_ops = {mb_start_move, mb_start_home, mb_status, mb_read_steps,
                                    mb_stop,       mb_reset_alarm, mb_close};

/* RS485 mode on the open line (it acts on the file descriptor, so only
 * after connect). auto: an adapter without the ioctl (ENOTTY: a plain
 * RS232 adapter, a pty) is a notice, not an error. */
static int set_rs485(mb_stage *m, char *err, size_t errlen)
{
    if (m->tcp || !strcmp(m->rs485, "off"))
        return 0;
    if (modbus_rtu_set_serial_mode(m->ctx, MODBUS_RTU_RS485) == 0)
        return 0;
    int e = errno;
    if (!strcmp(m->rs485, "auto") && e == ENOTTY) {
        drv_report(&m->rep, DRV_NOTE_NOTICE, "%s cannot be put in RS485 mode (%s): used as it is", m->device,
                   strerror(e));
        return 0;
    }
    snprintf(err, errlen, "modbus rtu: RS485 mode on %s: %s", m->device, strerror(e));
    return -1;
}

static modbus_t *new_context(const drv_kv *kv, int *tcp, char *err, size_t errlen)
{
    const char *transport = drv_kv_str(kv, "transport", "tcp");
    long port, baud, bits, stop;
    *tcp = !strcmp(transport, "tcp");
    if (*tcp) {
        if (drv_kv_int(kv, "port", 502, 1, 65535, &port, err, errlen))
            return NULL;
        return modbus_new_tcp(drv_kv_str(kv, "host", "127.0.0.1"), (int)port);
    }
    if (strcmp(transport, "rtu")) {
        drv_kv_error(kv, "transport", err, errlen, "(tcp or rtu)");
        return NULL;
    }
    const char *parity = drv_kv_str(kv, "parity", "E");
    if (strlen(parity) != 1 || !strchr("NEO", parity[0])) {
        drv_kv_error(kv, "parity", err, errlen, "(N, E or O)");
        return NULL;
    }
    if (drv_kv_int(kv, "baud", 9600, 300, 4000000, &baud, err, errlen) ||
        drv_kv_int(kv, "data_bits", 8, 5, 8, &bits, err, errlen) ||
        drv_kv_int(kv, "stop_bits", 1, 1, 2, &stop, err, errlen))
        return NULL;
    return modbus_new_rtu(drv_kv_str(kv, "device", "/dev/gonio-stage"), (int)baud, parity[0], (int)bits, (int)stop);
}

int drv_stage_modbus_open(const drv_kv *kv, drv_stage *st, char *err, size_t errlen)
{
    drv_stage_params p;
    long unit;
    double timeout;
    mb_stage *m = calloc(1, sizeof *m);
    err[0] = '\0';
    if (!m) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    for (size_t k = 0; k < sizeof map_keys / sizeof map_keys[0]; k++)
        if (drv_kv_int(kv, map_keys[k].key, map_keys[k].def, 0, 0x7FFFFFFF, (long *)((char *)&m->r + map_keys[k].off),
                       err, errlen))
            goto fail;
    if (drv_stage_params_from(kv, &p, err, errlen) || drv_kv_int(kv, "unit", 1, 0, 247, &unit, err, errlen) ||
        drv_kv_int(kv, "retries", 3, 0, 20, &m->retries, err, errlen) ||
        drv_kv_double(kv, "timeout_s", 0.5, 0.001, 60, &timeout, err, errlen))
        goto fail;
    m->rep = drv_kv_reporter(kv);
    m->ctx = new_context(kv, &m->tcp, err, errlen);
    if (!m->ctx) {
        if (!err[0])
            snprintf(err, errlen, "modbus: %s", modbus_strerror(errno));
        goto fail;
    }
    const char *rs485 = m->tcp ? "off" : drv_kv_str(kv, "rs485", "auto"); /* read for RTU only: unknown for TCP */
    if (strcmp(rs485, "auto") && strcmp(rs485, "on") && strcmp(rs485, "off")) {
        drv_kv_error(kv, "rs485", err, errlen, "(auto, on or off)");
        goto fail;
    }
    snprintf(m->rs485, sizeof m->rs485, "%s", rs485);
    snprintf(m->device, sizeof m->device, "%s", drv_kv_str(kv, "device", "/dev/gonio-stage"));
    if (kv->check_only) { /* settings checked; no connection */
        modbus_free(m->ctx);
        free(m);
        return 0;
    }
    modbus_set_slave(m->ctx, (int)unit);
    modbus_set_response_timeout(m->ctx, (uint32_t)timeout, (uint32_t)((timeout - (uint32_t)timeout) * 1e6));
    if (modbus_connect(m->ctx) == -1) {
        snprintf(err, errlen, "modbus connect (%s): %s", m->tcp ? "tcp" : "rtu", modbus_strerror(errno));
        goto fail;
    }
    if (set_rs485(m, err, errlen)) {
        modbus_close(m->ctx);
        goto fail;
    }
    drv_stage_init(st, kv->section, &mb_ops, m, &p);
    return 0;
fail:
    if (m->ctx)
        modbus_free(m->ctx);
    free(m);
    return -1;
}
