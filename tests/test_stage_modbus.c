/* test_stage_modbus.c - the real Modbus stage driver against the mock
 * controller over a real TCP socket: homing, moves with backlash and
 * settle, soft limits, readback mismatch, alarms, a stuck stage, retries on
 * timeouts, an exception response, a peer that drops the connection and
 * one that is gone. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "mock/stage_peer.h"
#include "stage.h"

static char portbuf[16];

/* The driver's notes, as goniod would log and count them. */
typedef struct {
    int retries, notices;
    char first[DRV_ERRLEN + 64], last[DRV_ERRLEN + 64];
} notes;

static void on_note(void *ctx, drv_note_kind kind, const char *msg)
{
    notes *n = ctx;
    if (kind == DRV_NOTE_RETRY)
        n->retries++;
    else
        n->notices++;
    if (n->retries + n->notices == 1)
        snprintf(n->first, sizeof n->first, "%s", msg);
    snprintf(n->last, sizeof n->last, "%s", msg);
    print_message("note: %s\n", msg);
}

/* Driver settings for the peer: fast timing, short timeouts. */
static drv_kv settings(const mock_stage_peer *p)
{
    drv_kv kv = {.section = "stage.test"};
    snprintf(portbuf, sizeof portbuf, "%d", p->port);
    drv_kv_add(&kv, "transport", "tcp");
    drv_kv_add(&kv, "port", portbuf);
    drv_kv_add(&kv, "timeout_s", "0.2");
    drv_kv_add(&kv, "retries", "2");
    drv_kv_add(&kv, "settle_s", "0.001");
    drv_kv_add(&kv, "poll_s", "0.002");
    drv_kv_add(&kv, "move_timeout_s", "1.5");
    return kv;
}

static void open_homed(mock_stage_peer *p, const mock_stage_faults *f, drv_stage *st, drv_kv *kv)
{
    assert_int_equal(mock_stage_peer_start(p, f), 0);
    *kv = settings(p);
    char err[DRV_ERRLEN];
    if (drv_stage_modbus_open(kv, st, err, sizeof err))
        fail_msg("open: %s", err);
}

/* The driver and its peer, both gone. */
static void close_both(mock_stage_peer *p, drv_stage *st)
{
    drv_stage_close(st);
    mock_stage_peer_stop(p);
}

static const mock_stage_faults FAST = {.time_scale = 50};

static void homes_and_moves(void **s)
{
    (void)s;
    mock_stage_peer p;
    drv_stage st;
    drv_kv kv;
    char err[DRV_ERRLEN];
    open_homed(&p, &FAST, &st, &kv);
    assert_int_equal(drv_stage_move(&st, 10, err, sizeof err), -1); /* not homed yet */
    assert_non_null(strstr(err, "not homed"));
    if (drv_stage_home(&st, err, sizeof err))
        fail_msg("home: %s", err);
    double targets[] = {10.5, -5.25, 30, 29.9, -89.5};
    for (size_t k = 0; k < sizeof targets / sizeof targets[0]; k++) {
        double at;
        if (drv_stage_move(&st, targets[k], err, sizeof err))
            fail_msg("move to %g: %s", targets[k], err);
        assert_int_equal(drv_stage_position(&st, &at, err, sizeof err), 0);
        assert_true(fabs(at - targets[k]) <= 0.01);
    }
    int busy = 1;
    assert_int_equal(drv_stage_busy(&st, &busy, err, sizeof err), 0);
    assert_int_equal(busy, 0);
    assert_int_equal(drv_stage_move(&st, 95, err, sizeof err), -1);
    assert_non_null(strstr(err, "soft limits"));
    assert_int_equal(drv_stage_move(&st, NAN, err, sizeof err), -1);
    close_both(&p, &st);
}

static void readback_mismatch_and_alarm(void **s)
{
    (void)s;
    mock_stage_peer p;
    drv_stage st;
    drv_kv kv;
    char err[DRV_ERRLEN];
    mock_stage_faults f = FAST;
    f.drift_steps = 50; /* 0.5 deg at 100 steps per degree */
    open_homed(&p, &f, &st, &kv);
    assert_int_equal(drv_stage_home(&st, err, sizeof err), -1); /* homing drifts too: caught */
    st.homed = 1;
    assert_int_equal(drv_stage_move(&st, 20, err, sizeof err), -1);
    assert_non_null(strstr(err, "after a move"));
    close_both(&p, &st);
    f = FAST;
    f.alarm_code = 0x30;
    open_homed(&p, &f, &st, &kv);
    assert_int_equal(drv_stage_home(&st, err, sizeof err), 0);
    assert_int_equal(drv_stage_move(&st, 20, err, sizeof err), -1);
    assert_non_null(strstr(err, "[stage.test] stage alarm 0x30 during move")); /* named, in hex as manuals print it */
    close_both(&p, &st);
}

/* A controller whose status bits lag its motion by 20 ms (it updates
 * them on its own cycle): right after a start it still reads "ready". The
 * driver waits for the start to show (busy, or the feedback moving), so
 * every move arrives, over TCP and over RTU. */
static void a_lagging_status_is_waited_for(void **s)
{
    (void)s;
    for (int rtu = 0; rtu < 2; rtu++) {
        mock_stage_peer p;
        drv_stage st;
        char err[DRV_ERRLEN];
        mock_stage_faults f = FAST;
        f.status_lag_ms = 20;
        drv_kv kv;
        if (rtu) {
            assert_int_equal(mock_stage_peer_start_rtu(&p, &f), 0);
            kv = (drv_kv){.section = "stage.lag"};
            drv_kv_add(&kv, "transport", "rtu");
            drv_kv_add(&kv, "device", p.slave_path);
            drv_kv_add(&kv, "parity", "N");
            drv_kv_add(&kv, "baud", "115200");
            drv_kv_add(&kv, "timeout_s", "0.3");
        } else {
            assert_int_equal(mock_stage_peer_start(&p, &f), 0);
            kv = settings(&p);
            kv.section = "stage.lag";
        }
        drv_kv_add(&kv, "settle_s", "0");
        drv_kv_add(&kv, "poll_s", "0.002");
        drv_kv_add(&kv, "start_timeout_s", "0.3");
        if (drv_stage_modbus_open(&kv, &st, err, sizeof err))
            fail_msg("open: %s", err);
        if (drv_stage_home(&st, err, sizeof err))
            fail_msg("home: %s", err);
        double targets[] = {10, 10.01, -20, 35.5, 35.5, 0.03};
        for (size_t k = 0; k < sizeof targets / sizeof targets[0]; k++) {
            double at;
            if (drv_stage_move(&st, targets[k], err, sizeof err))
                fail_msg("%s move to %g: %s", rtu ? "rtu" : "tcp", targets[k], err);
            assert_int_equal(drv_stage_position(&st, &at, err, sizeof err), 0);
            assert_true(fabs(at - targets[k]) <= 0.01);
        }
        close_both(&p, &st);
    }
}

static void stuck_stage_times_out(void **s)
{
    (void)s;
    mock_stage_peer p;
    drv_stage st;
    drv_kv kv;
    char err[DRV_ERRLEN];
    mock_stage_faults f = FAST;
    f.stuck = 1;
    open_homed(&p, &f, &st, &kv);
    st.homed = 1;
    double t0 = drv_now();
    assert_int_equal(drv_stage_move(&st, 20, err, sizeof err), -1);
    assert_non_null(strstr(err, "did not finish"));
    assert_true(drv_now() - t0 < 5.0); /* the move timeout, not forever */
    close_both(&p, &st);
}

static void retries_timeouts_then_gives_up(void **s)
{
    (void)s;
    mock_stage_peer p;
    drv_stage st;
    drv_kv kv;
    char err[DRV_ERRLEN];
    mock_stage_faults f = FAST;
    f.delay_ms = 300; /* above the 0.2 s timeout */
    f.delay_count = 1;
    assert_int_equal(mock_stage_peer_start(&p, &f), 0);
    kv = settings(&p);
    notes n = {0};
    kv.note = on_note;
    kv.note_ctx = &n;
    if (drv_stage_modbus_open(&kv, &st, err, sizeof err))
        fail_msg("open: %s", err);
    double at;
    if (drv_stage_position(&st, &at, err, sizeof err)) /* first answer late: retried */
        fail_msg("one late reply should be retried: %s", err);
    /* recovered, so no error: the retries are the only trace, and they
     * say where (the late reply itself may cost a second one: it arrives
     * after the timeout and answers the next request) */
    assert_true(n.retries >= 1);
    assert_non_null(strstr(n.first, "[stage.test] modbus feedback position: Connection timed out; retry 1 of 2"));
    close_both(&p, &st);
    f.delay_count = 1000;
    open_homed(&p, &f, &st, &kv);
    assert_int_equal(drv_stage_position(&st, &at, err, sizeof err), -1);
    assert_non_null(strstr(err, "feedback position"));
    close_both(&p, &st);
}

static void exception_response_is_an_error(void **s)
{
    (void)s;
    mock_stage_peer p;
    drv_stage st;
    char err[DRV_ERRLEN];
    assert_int_equal(mock_stage_peer_start(&p, &FAST), 0);
    drv_kv kv = settings(&p);
    drv_kv_add(&kv, "reg_feedback", "0x0400"); /* beyond the controller's registers */
    assert_int_equal(drv_stage_modbus_open(&kv, &st, err, sizeof err), 0);
    double at;
    assert_int_equal(drv_stage_position(&st, &at, err, sizeof err), -1);
    print_message("exception: %s\n", err);
    assert_non_null(strstr(err, "Illegal data address"));
    assert_int_equal(p.requests, 1); /* an answer, not a link fault: not retried */
    close_both(&p, &st);
}

static void peer_drops_and_disappears(void **s)
{
    (void)s;
    mock_stage_peer p;
    drv_stage st;
    drv_kv kv;
    char err[DRV_ERRLEN];
    mock_stage_faults f = FAST;
    f.drop_after = 3;
    open_homed(&p, &f, &st, &kv);
    if (drv_stage_home(&st, err, sizeof err) || drv_stage_move(&st, 12, err, sizeof err))
        fail_msg("a dropped connection should be reconnected: %s", err);
    mock_stage_peer_stop(&p); /* gone for good */
    double at;
    assert_int_equal(drv_stage_position(&st, &at, err, sizeof err), -1);
    print_message("peer gone: %s\n", err);
    assert_non_null(strstr(err, "connection lost"));
    drv_stage_close(&st);
    /* and a controller that is not there at all */
    drv_kv none = {.section = "stage.none"};
    drv_kv_add(&none, "port", portbuf);
    drv_kv_add(&none, "timeout_s", "0.1");
    assert_int_equal(drv_stage_modbus_open(&none, &st, err, sizeof err), -1);
    assert_non_null(strstr(err, "connect"));
}

/* Two controllers moved at once, one with a lagging status: both arrive,
 * every leg by the motion rules; then an alarm on one is its error, named,
 * and the other is stopped. */
static void two_controllers_move_at_once(void **s)
{
    (void)s;
    mock_stage_peer pa, pb;
    drv_stage a, b;
    drv_kv ka, kb;
    char err[DRV_ERRLEN];
    mock_stage_faults lagging = FAST;
    lagging.status_lag_ms = 20;
    open_homed(&pa, &FAST, &a, &ka);
    open_homed(&pb, &lagging, &b, &kb);
    if (drv_stage_home(&a, err, sizeof err) || drv_stage_home(&b, err, sizeof err))
        fail_msg("home: %s", err);
    double targets[][2] = {{10.5, 60}, {-5.25, 59.5}, {30, -20}, {30.5, 20}};
    for (size_t k = 0; k < sizeof targets / sizeof targets[0]; k++) {
        double at;
        if (drv_stage_move_pair(&a, targets[k][0], &b, targets[k][1], err, sizeof err))
            fail_msg("pair to %g, %g: %s", targets[k][0], targets[k][1], err);
        assert_int_equal(drv_stage_position(&a, &at, err, sizeof err), 0);
        assert_true(fabs(at - targets[k][0]) <= 0.01);
        assert_int_equal(drv_stage_position(&b, &at, err, sizeof err), 0);
        assert_true(fabs(at - targets[k][1]) <= 0.01);
    }
    close_both(&pb, &b);
    mock_stage_faults alarming = FAST;
    alarming.alarm_code = 0x30;
    assert_int_equal(mock_stage_peer_start(&pb, &alarming), 0);
    kb = settings(&pb);
    kb.section = "stage.b";
    if (drv_stage_modbus_open(&kb, &b, err, sizeof err) || drv_stage_home(&b, err, sizeof err))
        fail_msg("reopen: %s", err);
    assert_int_equal(drv_stage_move_pair(&a, -89, &b, 10, err, sizeof err), -1);
    print_message("pair with an alarm: %s\n", err);
    assert_non_null(strstr(err, "[stage.b] stage alarm 0x30"));
    int busy = 1;
    double at, t0 = drv_now();
    while (busy && drv_now() - t0 < 2) { /* a stop decelerates */
        assert_int_equal(drv_stage_busy(&a, &busy, err, sizeof err), 0);
        drv_sleep(0.005);
    }
    assert_int_equal(busy, 0);
    assert_int_equal(drv_stage_position(&a, &at, err, sizeof err), 0);
    assert_true(at > -79); /* stopped on its way from 30.5, not arrived at -89 */
    close_both(&pa, &a);
    close_both(&pb, &b);
}

/* The same driver over RTU, on a pseudo-terminal pair. */
static void rtu_over_a_pty(void **s)
{
    (void)s;
    mock_stage_peer p;
    drv_stage st;
    char err[DRV_ERRLEN];
    assert_int_equal(mock_stage_peer_start_rtu(&p, &FAST), 0);
    drv_kv kv = {.section = "stage.rtu"};
    drv_kv_add(&kv, "transport", "rtu");
    drv_kv_add(&kv, "device", p.slave_path);
    drv_kv_add(&kv, "baud", "115200");
    drv_kv_add(&kv, "timeout_s", "0.3");
    drv_kv_add(&kv, "settle_s", "0.001");
    drv_kv_add(&kv, "poll_s", "0.002");
    notes n = {0};
    kv.note = on_note;
    kv.note_ctx = &n;
    if (drv_stage_modbus_open(&kv, &st, err, sizeof err))
        fail_msg("open rtu: %s", err);
    /* RS485 mode is asked for on the open line (rs485 = auto): a pty has
     * no such ioctl (ENOTTY), which is a notice, not an error */
    assert_int_equal(n.notices, 1);
    assert_non_null(strstr(n.last, "cannot be put in RS485 mode"));
    assert_non_null(strstr(n.last, "ioctl"));
    double at;
    if (drv_stage_home(&st, err, sizeof err) || drv_stage_move(&st, -12.5, err, sizeof err) ||
        drv_stage_position(&st, &at, err, sizeof err))
        fail_msg("rtu: %s", err);
    assert_true(fabs(at + 12.5) <= 0.01);
    drv_stage_close(&st);
    /* rs485 = on: an adapter that cannot is an error; off: not asked */
    drv_kv on = kv;
    drv_kv_add(&on, "rs485", "on");
    assert_int_equal(drv_stage_modbus_open(&on, &st, err, sizeof err), -1);
    print_message("rs485 = on: %s\n", err);
    assert_non_null(strstr(err, "RS485 mode on"));
    drv_kv off = kv;
    drv_kv_add(&off, "rs485", "off");
    n.notices = 0;
    if (drv_stage_modbus_open(&off, &st, err, sizeof err))
        fail_msg("open rtu, rs485 off: %s", err);
    assert_int_equal(n.notices, 0);
    drv_stage_close(&st);
    mock_stage_peer_stop(&p);
}

static void bad_settings_named(void **s)
{
    (void)s;
    drv_stage st;
    char err[DRV_ERRLEN];
    const char *bad[][2] = {{"transport", "serial"}, {"port", "70000"}, {"parity", "X"}, {"steps_per_deg", "-1"},
                            {"reg_status", "banana"}, {"retries", "99"}, {"rs485", "maybe"},
                            {"start_timeout_s", "0"}};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        drv_kv kv = {.section = "stage.bad"};
        if (!strcmp(bad[k][0], "parity") || !strcmp(bad[k][0], "rs485"))
            drv_kv_add(&kv, "transport", "rtu");
        drv_kv_add(&kv, bad[k][0], bad[k][1]);
        assert_int_equal(drv_stage_modbus_open(&kv, &st, err, sizeof err), -1);
        if (!strstr(err, bad[k][0]))
            fail_msg("message for %s does not name it: %s", bad[k][0], err);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(homes_and_moves),
        cmocka_unit_test(readback_mismatch_and_alarm),
        cmocka_unit_test(a_lagging_status_is_waited_for),
        cmocka_unit_test(stuck_stage_times_out),
        cmocka_unit_test(retries_timeouts_then_gives_up),
        cmocka_unit_test(exception_response_is_an_error),
        cmocka_unit_test(peer_drops_and_disappears),
        cmocka_unit_test(two_controllers_move_at_once),
        cmocka_unit_test(rtu_over_a_pty),
        cmocka_unit_test(bad_settings_named),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
