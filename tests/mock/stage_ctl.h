/* stage_ctl.h - the mock stage controller's logic, apart from any link:
 * the README's register map and the behaviour written under it (which
 * requests are refused and with which exception, the direct-operation
 * block and its trigger, the command bits, the trapezoidal motion, the
 * alarms, the status shown with a lag). stage_peer.c carries requests to
 * it over Modbus TCP or RTU and answers with libmodbus. */
#ifndef MOCK_STAGE_CTL_H
#define MOCK_STAGE_CTL_H

#include <stdint.h>

#include "mock_lag.h"
#include "stage_peer.h"

/* The default map (README, "Modbus stage"). */
enum {
    MOCK_R_DIRECT = 0x58, /* 6 x 32 bit: op, position, speed, accel, decel, trigger */
    MOCK_R_COMMAND = 0x7D,
    MOCK_R_STATUS = 0x7F,
    MOCK_R_ALARM = 0x80,
    MOCK_R_FEEDBACK = 0xCC,
    MOCK_N_REGS = 0x100 /* addresses 0 .. 0xFF exist (reserved ones read 0) */
};
enum { MOCK_C_START = 0x08, MOCK_C_HOME = 0x10, MOCK_C_STOP = 0x20, MOCK_C_RESET = 0x80 };
enum { MOCK_S_READY = 0x20, MOCK_S_ALARM = 0x80, MOCK_S_BUSY = 0x100, MOCK_S_MOVING = 0x2000, MOCK_S_INPOS = 0x4000 };
enum { MOCK_OP_ABSOLUTE = 1, MOCK_OP_INCREMENTAL = 2 };
enum { MOCK_ALARM_OVERTRAVEL = 0x67, MOCK_ALARM_NO_DATA = 0x70 };

/* One stretch of constant acceleration (simulated seconds, steps/s^2). */
typedef struct {
    double dur, acc;
} mock_ctl_seg;

/* A motion from (x0, v0) at real time t0: up to three stretches. */
typedef struct {
    double t0, x0, v0;
    mock_ctl_seg seg[3];
    int nseg;
    double decel; /* what a stop decelerates with */
    int positioning; /* ends at the target (+ drift); a stop ends where it ends */
} mock_ctl_plan;

typedef struct {
    mock_stage_faults f; /* defaults resolved */
    uint16_t *reg;       /* the holding registers, MOCK_N_REGS of them */
    double pos, target;  /* steps */
    int busy;
    long alarm;
    mock_ctl_plan plan;
    mock_lag lag;
} mock_ctl;

/* A controller at rest at step 0 on the registers reg (zeroed here), with
 * the options f (NULL: defaults), at real time now. */
void mock_ctl_init(mock_ctl *c, const mock_stage_faults *f, uint16_t *reg, double now);

/* Bring the motion up to real time now. */
void mock_ctl_advance(mock_ctl *c, double now);

/* Whether the request pdu (function code first, len bytes) may be carried
 * out: 0, or the Modbus exception code to answer with. Changes nothing. */
int mock_ctl_check(const mock_ctl *c, const uint8_t *pdu, int len);

/* Fill the read-only registers for a read at real time now: the status
 * word and alarm code as they were f.status_lag_ms ago, the feedback as
 * it is. */
void mock_ctl_publish(mock_ctl *c, double now);

/* Act on a request that passed mock_ctl_check and whose written values
 * are stored in the registers (old_command: the command register before
 * it): a trigger or a rising command bit starts, stops, homes, resets. */
void mock_ctl_act(mock_ctl *c, const uint8_t *pdu, int len, uint16_t old_command, double now);

#endif
