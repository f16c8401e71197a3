/* test_stage_peer.c - the mock stage controller against the README's
 * register map ("Modbus stage" and the controller's behaviour under it),
 * over a real socket and a real pty, with libmodbus as the client and not
 * the project's driver: the block and its trigger, cmd_start, the profile
 * from accel and decel, exceptions and alarms, in-position, read-only
 * registers, unit ids, the status lag, and the stand-alone server.
 * Timing is checked only with bounds that a slow machine cannot break: a
 * read at [r0, r1] after a start at [w0, w1] sees the motion somewhere in
 * [r0 - w1, r1 - w0]. */
#define _DEFAULT_SOURCE /* kill, fdopen */
#include <errno.h>
#include <math.h>
#include <modbus.h>
#include <netinet/in.h>
#include <setjmp.h>
#include <signal.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>

#include "mock/stage_peer.h"

/* The map, as the README gives it. */
enum { R_DIRECT = 0x58, R_TRIGGER = 0x62, R_COMMAND = 0x7D, R_STATUS = 0x7F, R_ALARM = 0x80, R_FEEDBACK = 0xCC };
enum { C_START = 0x08, C_HOME = 0x10, C_STOP = 0x20, C_RESET = 0x80 };
enum { S_READY = 0x20, S_ALARM = 0x80, S_BUSY = 0x100, S_MOVING = 0x2000, S_INPOS = 0x4000 };

static char server_path[512];

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

static void nap(double s)
{
    struct timespec d = {(time_t)s, (long)((s - (time_t)s) * 1e9)};
    nanosleep(&d, NULL);
}

static modbus_t *tcp_client(int port, int unit)
{
    modbus_t *ctx = modbus_new_tcp("127.0.0.1", port);
    assert_non_null(ctx);
    if (modbus_connect(ctx))
        fail_msg("connect: %s", modbus_strerror(errno));
    modbus_set_slave(ctx, unit);
    modbus_set_response_timeout(ctx, 1, 0);
    return ctx;
}

static void done(modbus_t *ctx, mock_stage_peer *p)
{
    modbus_close(ctx);
    modbus_free(ctx);
    mock_stage_peer_stop(p);
}

static void put32(uint16_t *w, long v)
{
    uint32_t u = (uint32_t)(int32_t)v;
    w[0] = (uint16_t)(u >> 16);
    w[1] = (uint16_t)(u & 0xFFFF);
}

static long read32(modbus_t *ctx, int addr)
{
    uint16_t w[2];
    if (modbus_read_registers(ctx, addr, 2, w) != 2)
        fail_msg("read 0x%X: %s", addr, modbus_strerror(errno));
    return (long)(int32_t)((uint32_t)w[0] << 16 | w[1]);
}

static unsigned status(modbus_t *ctx)
{
    uint16_t w;
    if (modbus_read_registers(ctx, R_STATUS, 1, &w) != 1)
        fail_msg("status: %s", modbus_strerror(errno));
    return w;
}

/* The whole block in one request; the rc of libmodbus (errno on -1). */
static int write_block(modbus_t *ctx, long op, long pos, long speed, long accel, long decel, long trigger)
{
    uint16_t w[12];
    long v[6] = {op, pos, speed, accel, decel, trigger};
    for (int k = 0; k < 6; k++)
        put32(w + 2 * k, v[k]);
    return modbus_write_registers(ctx, R_DIRECT, 12, w);
}

static void command(modbus_t *ctx, unsigned bits)
{
    if (modbus_write_register(ctx, R_COMMAND, (uint16_t)bits) != 1)
        fail_msg("command 0x%X: %s", bits, modbus_strerror(errno));
}

/* Set, then clear, as the map asks. */
static void pulse(modbus_t *ctx, unsigned bit)
{
    command(ctx, bit);
    command(ctx, 0);
}

/* Poll until (status & mask) == want; a bounded wait for liveness. */
static unsigned wait_status(modbus_t *ctx, unsigned mask, unsigned want)
{
    double t0 = now();
    unsigned s;
    while (((s = status(ctx)) & mask) != want) {
        if (now() - t0 > 10)
            fail_msg("status 0x%X never had 0x%X of 0x%X", s, want, mask);
        nap(0.001);
    }
    return s;
}

static const mock_stage_faults FAST = {.time_scale = 20};

/* Busy, if the read came before the move (started at w0) can have ended:
 * it lasts at least min_s; a later read (a stalled machine) tells nothing. */
static void busy_if_early(modbus_t *ctx, double w0, double min_s)
{
    unsigned st = status(ctx);
    if (now() - w0 < min_s)
        assert_int_equal(st & (S_BUSY | S_MOVING | S_READY | S_INPOS), S_BUSY | S_MOVING);
    else
        print_message("too late to see the move busy (%.3f s)\n", now() - w0);
}

static void trigger_starts_the_block(void **s)
{
    (void)s;
    mock_stage_peer p;
    mock_stage_faults f = {.time_scale = 4};
    assert_int_equal(mock_stage_peer_start(&p, &f), 0);
    modbus_t *ctx = tcp_client(p.port, 1);
    assert_int_equal(status(ctx), S_READY | S_INPOS); /* at rest at step 0 */
    double w0 = now();
    assert_int_equal(write_block(ctx, 1, 3000, 2000, 4000, 4000, 1), 12);
    busy_if_early(ctx, w0, 2.0 / 4); /* ramps of 0.5 s, 1 s at speed */
    assert_int_equal(read32(ctx, R_TRIGGER), 0); /* taken: reads 0 */
    wait_status(ctx, S_READY, S_READY);
    assert_int_equal(read32(ctx, R_FEEDBACK), 3000);
    assert_int_equal(status(ctx), S_READY | S_INPOS);
    /* operation type 2: from the present position */
    assert_int_equal(write_block(ctx, 2, -1000, 2000, 4000, 4000, 1), 12);
    wait_status(ctx, S_READY, S_READY);
    assert_int_equal(read32(ctx, R_FEEDBACK), 2000);
    assert_int_equal(status(ctx), S_READY | S_INPOS);
    done(ctx, &p);
}

static void cmd_start_runs_the_block_written_with_trigger_0(void **s)
{
    (void)s;
    mock_stage_peer p;
    assert_int_equal(mock_stage_peer_start(&p, &FAST), 0);
    modbus_t *ctx = tcp_client(p.port, 1);
    pulse(ctx, C_START); /* no block since power-up: operation data error */
    assert_int_equal(status(ctx), S_ALARM);
    assert_int_equal(read32(ctx, R_ALARM), 0x70);
    pulse(ctx, C_RESET);
    assert_int_equal(status(ctx), S_READY | S_INPOS);
    assert_int_equal(read32(ctx, R_ALARM), 0);

    assert_int_equal(write_block(ctx, 1, 1500, 2000, 8000, 8000, 0), 12);
    nap(0.05);
    assert_int_equal(status(ctx), S_READY | S_INPOS); /* stored, not started */
    assert_int_equal(read32(ctx, R_FEEDBACK), 0);
    double w0 = now();
    pulse(ctx, C_START);
    busy_if_early(ctx, w0, 1.0 / 20); /* ramps of 0.25 s, 0.5 s at speed */
    wait_status(ctx, S_READY, S_READY);
    assert_int_equal(read32(ctx, R_FEEDBACK), 1500);

    /* the rising edge starts, not the level: a bit left set does nothing */
    assert_int_equal(write_block(ctx, 1, 0, 2000, 8000, 8000, 0), 12);
    command(ctx, C_START);
    wait_status(ctx, S_READY, S_READY);
    command(ctx, C_START);
    assert_int_equal(status(ctx), S_READY | S_INPOS);
    assert_int_equal(read32(ctx, R_FEEDBACK), 0);
    done(ctx, &p);
}

/* Where a move from rest over dist steps (speed v, ramps a and d) is after
 * tau simulated seconds: the map's trapezoid, a triangle if too short. */
static double model(double dist, double v, double a, double d, double tau)
{
    double vp = v, tc = 0;
    if (v * v / (2 * a) + v * v / (2 * d) > dist)
        vp = sqrt(2 * dist * a * d / (a + d));
    else
        tc = (dist - v * v / (2 * a) - v * v / (2 * d)) / v;
    double ta = vp / a, td = vp / d;
    if (tau <= 0)
        return 0;
    if (tau < ta)
        return 0.5 * a * tau * tau;
    if (tau < ta + tc)
        return 0.5 * a * ta * ta + vp * (tau - ta);
    if (tau < ta + tc + td) {
        double r = ta + tc + td - tau;
        return dist - 0.5 * d * r * r;
    }
    return dist;
}

/* One move sampled all along: each reading within the model's positions
 * at the bracket's two ends, and the arrival no earlier than the model's. */
static void follows_profile(modbus_t *ctx, double scale, long dist, double v, double a, double d)
{
    long from = read32(ctx, R_FEEDBACK);
    double ta = v * v / (2 * a) + v * v / (2 * d) > dist ? sqrt(2 * dist * a * d / (a + d)) / a : v / a;
    double w0 = now();
    assert_int_equal(write_block(ctx, 1, from + dist, (long)v, (long)a, (long)d, 1), 12);
    double w1 = now(), r0, r1 = w1;
    long x = 0;
    int n = 0, ramp = 0;
    do {
        r0 = now();
        x = read32(ctx, R_FEEDBACK) - from;
        r1 = now();
        double lo = model((double)dist, v, a, d, (r0 - w1) * scale);
        double hi = model((double)dist, v, a, d, (r1 - w0) * scale);
        if (x < lo - 1 || x > hi + 1)
            fail_msg("accel %g decel %g: at %.4f..%.4f s (sim) read %ld, the profile says %.1f..%.1f", a, d,
                     (r0 - w1) * scale, (r1 - w0) * scale, x, lo, hi);
        n++;
        ramp += (r1 - w0) * scale < ta; /* a reading inside the acceleration */
        nap(0.0005);
        assert_true(r1 - w0 < 10);
    } while (x != dist);
    double T = 0; /* when the model's position rounds to the target */
    while (model((double)dist, v, a, d, T) < dist - 0.5)
        T += 1e-5;
    print_message("accel %6g decel %6g: %d readings (%d in the ramp), arrived after >= %.3f s, model %.3f s\n", a, d,
                  n, ramp, (r1 - w0), T / scale);
    assert_true(r1 - w0 >= T / scale * 0.999);
    wait_status(ctx, S_READY, S_READY);
}

static void profile_from_accel_and_decel(void **s)
{
    (void)s;
    mock_stage_peer p;
    mock_stage_faults f = {.time_scale = 10};
    assert_int_equal(mock_stage_peer_start(&p, &f), 0);
    modbus_t *ctx = tcp_client(p.port, 1);
    follows_profile(ctx, 10, 4000, 2000, 500, 500);    /* slow ramps: a triangle of 5.7 s */
    follows_profile(ctx, 10, 4000, 2000, 500, 20000);  /* slow start, sharp stop */
    follows_profile(ctx, 10, 4000, 2000, 20000, 500);  /* sharp start, slow stop */
    follows_profile(ctx, 10, 4000, 2000, 20000, 20000); /* almost constant speed */
    done(ctx, &p);
}

static void bad_block_and_travel(void **s)
{
    (void)s;
    mock_stage_peer p;
    assert_int_equal(mock_stage_peer_start(&p, &FAST), 0);
    modbus_t *ctx = tcp_client(p.port, 1);
    long bad[][6] = {{7, 100, 2000, 1500, 1500, 1}, /* unknown operation type */
                     {0, 100, 2000, 1500, 1500, 1},
                     {1, 100, 0, 1500, 1500, 1}, /* no speed */
                     {1, 100, 2000, 0, 1500, 1},
                     {1, 100, 2000, 1500, -5, 1},
                     {1, 100, 2000, 1500, 1500, 2}}; /* trigger is 0 or 1 */
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        assert_int_equal(write_block(ctx, bad[k][0], bad[k][1], bad[k][2], bad[k][3], bad[k][4], bad[k][5]), -1);
        if (errno != EMBXILVAL)
            fail_msg("block %zu: %s, not an illegal data value", k, modbus_strerror(errno));
        assert_int_equal(read32(ctx, R_DIRECT), 0); /* nothing stored */
        assert_int_equal(status(ctx), S_READY | S_INPOS);
    }
    uint16_t half = 1; /* one register of a 32-bit value */
    assert_int_equal(modbus_write_registers(ctx, R_DIRECT, 1, &half), -1);
    assert_int_equal(errno, EMBXILADD);

    /* beyond the default travel (+-18000): alarm 0x67, no motion */
    assert_int_equal(write_block(ctx, 1, 18001, 2000, 1500, 1500, 1), 12);
    assert_int_equal(status(ctx), S_ALARM);
    assert_int_equal(read32(ctx, R_ALARM), 0x67);
    pulse(ctx, C_START); /* no operation while the alarm is present */
    nap(0.02);
    assert_int_equal(status(ctx), S_ALARM);
    assert_int_equal(read32(ctx, R_FEEDBACK), 0);
    pulse(ctx, C_RESET);
    assert_int_equal(status(ctx), S_READY | S_INPOS);
    assert_int_equal(write_block(ctx, 1, -18000, 2000, 100000, 100000, 1), 12); /* the end itself is inside */
    wait_status(ctx, S_READY, S_READY);
    assert_int_equal(read32(ctx, R_FEEDBACK), -18000);
    done(ctx, &p);

    mock_stage_faults f = FAST;
    f.travel_min = -100;
    f.travel_max = 100;
    assert_int_equal(mock_stage_peer_start(&p, &f), 0);
    ctx = tcp_client(p.port, 1);
    assert_int_equal(write_block(ctx, 2, 101, 2000, 1500, 1500, 1), 12); /* incremental, from 0 */
    assert_int_equal(read32(ctx, R_ALARM), 0x67);
    pulse(ctx, C_RESET);
    assert_int_equal(write_block(ctx, 1, 100, 2000, 1500, 1500, 1), 12);
    wait_status(ctx, S_READY, S_READY);
    assert_int_equal(read32(ctx, R_FEEDBACK), 100);
    assert_int_equal(status(ctx), S_READY | S_INPOS);
    done(ctx, &p);
}

static void stop_short_is_not_in_position(void **s)
{
    (void)s;
    mock_stage_peer p;
    mock_stage_faults f = {.time_scale = 5}; /* the move would take 1.6 s */
    assert_int_equal(mock_stage_peer_start(&p, &f), 0);
    modbus_t *ctx = tcp_client(p.port, 1);
    assert_int_equal(write_block(ctx, 1, 15000, 2000, 4000, 4000, 1), 12);
    double t0 = now();
    long at;
    while ((at = read32(ctx, R_FEEDBACK)) < 1000)
        assert_true(now() - t0 < 10);
    /* a second start while busy: refused, the move goes on */
    assert_int_equal(write_block(ctx, 1, 0, 2000, 4000, 4000, 1), -1);
    assert_int_equal(errno, EMBXSBUSY);
    assert_int_equal(modbus_write_register(ctx, R_COMMAND, C_HOME), -1);
    assert_int_equal(errno, EMBXSBUSY);
    command(ctx, 0);
    pulse(ctx, C_STOP);
    wait_status(ctx, S_READY, S_READY);
    long stopped = read32(ctx, R_FEEDBACK);
    print_message("stop asked at >= %ld, stopped at %ld (of 15000)\n", at, stopped);
    assert_true(stopped >= at && stopped < 15000);
    assert_int_equal(status(ctx), S_READY); /* ready, not in position */
    pulse(ctx, C_START); /* the same block again: on to the target */
    wait_status(ctx, S_READY, S_READY);
    assert_int_equal(read32(ctx, R_FEEDBACK), 15000);
    assert_int_equal(status(ctx), S_READY | S_INPOS);
    done(ctx, &p);
}

static void read_only_registers_refused(void **s)
{
    (void)s;
    mock_stage_peer p;
    assert_int_equal(mock_stage_peer_start(&p, &FAST), 0);
    modbus_t *ctx = tcp_client(p.port, 1);
    uint16_t w[3] = {0, 0, 0};
    assert_int_equal(modbus_write_register(ctx, R_STATUS, S_READY), -1);
    assert_int_equal(errno, EMBXILADD);
    assert_int_equal(modbus_write_registers(ctx, R_ALARM, 2, w), -1);
    assert_int_equal(errno, EMBXILADD);
    assert_int_equal(modbus_write_registers(ctx, R_FEEDBACK, 2, w), -1);
    assert_int_equal(errno, EMBXILADD);
    w[0] = C_START; /* command and status in one request: all refused */
    assert_int_equal(modbus_write_registers(ctx, R_COMMAND, 3, w), -1);
    assert_int_equal(errno, EMBXILADD);
    assert_int_equal(modbus_write_register(ctx, 0x0000, 1), -1); /* reserved */
    assert_int_equal(errno, EMBXILADD);
    uint16_t r[4];
    assert_int_equal(modbus_read_registers(ctx, R_COMMAND, 4, r), 4); /* reads are fine */
    assert_int_equal(r[0], 0);
    assert_int_equal(r[2], S_READY | S_INPOS);
    assert_int_equal(modbus_read_input_registers(ctx, R_STATUS, 1, r), -1); /* holding registers only */
    assert_int_equal(errno, EMBXILFUN);
    assert_int_equal(modbus_read_registers(ctx, 0x0400, 2, r), -1);
    assert_int_equal(errno, EMBXILADD);
    done(ctx, &p);
}

static void other_units_refused_tcp(void **s)
{
    (void)s;
    mock_stage_peer p;
    assert_int_equal(mock_stage_peer_start(&p, &FAST), 0);
    modbus_t *ctx = tcp_client(p.port, 2);
    uint16_t w;
    assert_int_equal(modbus_read_registers(ctx, R_STATUS, 1, &w), -1);
    assert_int_equal(errno, EMBXGTAR);
    assert_int_equal(write_block(ctx, 1, 100, 2000, 1500, 1500, 1), -1);
    assert_int_equal(errno, EMBXGTAR);
    modbus_set_slave(ctx, 1);
    assert_int_equal(status(ctx), S_READY | S_INPOS); /* the refused write did nothing */
    done(ctx, &p);

    mock_stage_faults f = FAST;
    f.unit = 5;
    assert_int_equal(mock_stage_peer_start(&p, &f), 0);
    ctx = tcp_client(p.port, 1);
    assert_int_equal(modbus_read_registers(ctx, R_STATUS, 1, &w), -1);
    assert_int_equal(errno, EMBXGTAR);
    modbus_set_slave(ctx, 5);
    assert_int_equal(status(ctx), S_READY | S_INPOS);
    done(ctx, &p);
}

static modbus_t *rtu_client(const mock_stage_peer *p, int unit)
{
    modbus_t *ctx = modbus_new_rtu(p->slave_path, 115200, 'N', 8, 1);
    assert_non_null(ctx);
    if (modbus_connect(ctx))
        fail_msg("open %s: %s", p->slave_path, modbus_strerror(errno));
    modbus_set_slave(ctx, unit);
    modbus_set_response_timeout(ctx, 0, 300000);
    return ctx;
}

static void other_units_unanswered_rtu(void **s)
{
    (void)s;
    mock_stage_peer p;
    mock_stage_faults f = FAST;
    f.unit = 7;
    assert_int_equal(mock_stage_peer_start_rtu(&p, &f), 0);
    modbus_t *ctx = rtu_client(&p, 1);
    uint16_t w;
    for (int unit = 1; unit <= 2; unit++) {
        modbus_set_slave(ctx, unit);
        assert_int_equal(modbus_read_registers(ctx, R_STATUS, 1, &w), -1);
        assert_int_equal(errno, ETIMEDOUT); /* silence, as on a shared bus */
    }
    assert_int_equal(p.requests, 0);
    modbus_set_slave(ctx, 7);
    assert_int_equal(status(ctx), S_READY | S_INPOS);
    /* a broadcast write is carried out, unanswered */
    modbus_set_slave(ctx, MODBUS_BROADCAST_ADDRESS);
    write_block(ctx, 1, 500, 2000, 8000, 8000, 1);
    modbus_flush(ctx);
    modbus_set_slave(ctx, 7);
    wait_status(ctx, S_READY | S_INPOS, S_READY | S_INPOS);
    assert_int_equal(read32(ctx, R_FEEDBACK), 500);
    done(ctx, &p);
}

static void status_lags_feedback_does_not(void **s)
{
    (void)s;
    mock_stage_peer p;
    const double lag = 0.3, scale = 10, T = 3.5 / scale; /* 6000 steps: ramps of 0.5 s, 2.5 s at 2000 Hz */
    mock_stage_faults f = {.time_scale = scale, .status_lag_ms = 300};
    assert_int_equal(mock_stage_peer_start(&p, &f), 0);
    modbus_t *ctx = tcp_client(p.port, 1);
    double w0 = now();
    assert_int_equal(write_block(ctx, 1, 6000, 2000, 4000, 4000, 1), 12);
    double first_busy = 0, ready_again = 0;
    int early = 0, early_moved = 0;
    for (;;) {
        double r0 = now();
        unsigned st = status(ctx);
        long x = read32(ctx, R_FEEDBACK);
        double r1 = now();
        if (r1 < w0 + lag) { /* the status can only show the time before the start */
            early++;
            if (st != (S_READY | S_INPOS))
                fail_msg("%.3f s after the start, inside the lag, the status reads 0x%X", r0 - w0, st);
            early_moved += x > 0;
        }
        if ((st & S_BUSY) && !first_busy)
            first_busy = r1;
        if (first_busy && !(st & S_BUSY)) {
            ready_again = r1;
            assert_int_equal(x, 6000);
            assert_int_equal(st, S_READY | S_INPOS);
            break;
        }
        assert_true(r1 - w0 < 10);
        nap(0.002);
    }
    print_message("lag %.0f ms: %d readings inside it (%d with the feedback moving), busy seen after %.3f s, "
                  "ready again after %.3f s (move %.3f s)\n",
                  lag * 1e3, early, early_moved, first_busy - w0, ready_again - w0, T);
    assert_true(first_busy - w0 >= lag);
    assert_true(ready_again - w0 >= T + lag);
    assert_true(early_moved > 0); /* the feedback went ahead of the status */
    done(ctx, &p);
}

/* build/tests/test_x -> build/mock-stage-server (and the same under asan/). */
static void find_server(const char *argv0)
{
    snprintf(server_path, sizeof server_path, "%s", argv0);
    for (int up = 0; up < 2; up++) {
        char *slash = strrchr(server_path, '/');
        if (!slash) {
            snprintf(server_path, sizeof server_path, ".");
            break;
        }
        *slash = 0;
    }
    strncat(server_path, "/mock-stage-server", sizeof server_path - strlen(server_path) - 1);
}

/* Run the server with args; its pid, its stdout (and its stderr into err). */
static pid_t run_server(const char *const *args, FILE **out, int *err_fd)
{
    int po[2], pe[2];
    assert_int_equal(pipe(po), 0);
    assert_int_equal(pipe(pe), 0);
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        dup2(po[1], 1);
        dup2(pe[1], 2);
        close(po[0]);
        close(pe[0]);
        char *argv[16];
        int n = 0;
        argv[n++] = server_path;
        for (int k = 0; args[k] && n < 15; k++)
            argv[n++] = (char *)args[k];
        argv[n] = NULL;
        execv(server_path, argv);
        _exit(127);
    }
    close(po[1]);
    close(pe[1]);
    *out = fdopen(po[0], "r");
    *err_fd = pe[0];
    return pid;
}

static int exit_code(pid_t pid)
{
    int st;
    assert_int_equal(waitpid(pid, &st, 0), pid);
    return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

static int free_port(void)
{
    int fd = socket(AF_INET, SOCK_STREAM, 0);
    struct sockaddr_in a = {.sin_family = AF_INET, .sin_addr.s_addr = htonl(INADDR_LOOPBACK)};
    socklen_t len = sizeof a;
    assert_int_equal(bind(fd, (struct sockaddr *)&a, sizeof a), 0);
    assert_int_equal(getsockname(fd, (struct sockaddr *)&a, &len), 0);
    close(fd);
    return ntohs(a.sin_port);
}

static void server_takes_port_and_unit(void **s)
{
    (void)s;
    char portarg[16], line[128];
    int want = free_port();
    snprintf(portarg, sizeof portarg, "%d", want);
    const char *args[] = {"--port", portarg, "--unit", "3", "--time-scale", "20", "--status-lag-ms", "0", NULL};
    FILE *out;
    int err;
    pid_t pid = run_server(args, &out, &err);
    if (!fgets(line, sizeof line, out))
        fail_msg("%s printed nothing", server_path);
    int port = 0, unit = 0;
    assert_int_equal(sscanf(line, "listening on 127.0.0.1:%d unit %d", &port, &unit), 2);
    assert_int_equal(port, want);
    assert_int_equal(unit, 3);
    modbus_t *ctx = tcp_client(port, 3);
    assert_int_equal(status(ctx), S_READY | S_INPOS);
    assert_int_equal(write_block(ctx, 1, 800, 2000, 8000, 8000, 1), 12);
    wait_status(ctx, S_READY, S_READY);
    assert_int_equal(read32(ctx, R_FEEDBACK), 800);
    modbus_set_slave(ctx, 1);
    uint16_t w;
    assert_int_equal(modbus_read_registers(ctx, R_STATUS, 1, &w), -1);
    assert_int_equal(errno, EMBXGTAR);
    modbus_close(ctx);
    modbus_free(ctx);
    kill(pid, SIGTERM);
    assert_int_equal(exit_code(pid), 0);
    fclose(out);
    close(err);

    const char *bad[][3] = {{"--unit", "0", NULL},        {"--port", "65536", NULL}, {"--port", NULL, NULL},
                            {"--status-lag-ms", "-1", NULL}, {"--travel-min", "x", NULL}, {"--frobnicate", NULL, NULL}};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        pid = run_server(bad[k], &out, &err);
        char msg[512] = "";
        ssize_t n = read(err, msg, sizeof msg - 1);
        msg[n > 0 ? n : 0] = 0;
        assert_int_equal(exit_code(pid), 2);
        if (!strstr(msg, bad[k][0]))
            fail_msg("%s: the message does not name it: %s", bad[k][0], msg);
        fclose(out);
        close(err);
    }
}

int main(int argc, char **argv)
{
    (void)argc;
    find_server(argv[0]);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(trigger_starts_the_block),
        cmocka_unit_test(cmd_start_runs_the_block_written_with_trigger_0),
        cmocka_unit_test(profile_from_accel_and_decel),
        cmocka_unit_test(bad_block_and_travel),
        cmocka_unit_test(stop_short_is_not_in_position),
        cmocka_unit_test(read_only_registers_refused),
        cmocka_unit_test(other_units_refused_tcp),
        cmocka_unit_test(other_units_unanswered_rtu),
        cmocka_unit_test(status_lags_feedback_does_not),
        cmocka_unit_test(server_takes_port_and_unit),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
