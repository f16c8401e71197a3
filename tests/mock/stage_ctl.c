/* stage_ctl.c - the mock stage controller written from the README's
 * register map: what a request may do, the direct-operation block, the
 * command bits, a trapezoidal motion in simulated time, alarms, and the
 * status as the controller's own cycle shows it (see stage_ctl.h). */
#include "stage_ctl.h"

#include <math.h>
#include <string.h>

enum { BLOCK_VALUES = 6, V_OP = 0, V_POS, V_SPEED, V_ACCEL, V_DECEL, V_TRIGGER };
enum { EX_FUNCTION = 1, EX_ADDRESS = 2, EX_VALUE = 3, EX_BUSY = 6 };
enum { FC_READ = 0x03, FC_WRITE_ONE = 0x06, FC_WRITE_MANY = 0x10 };

/* Homing runs to step 0 with the map's default speed and ramps. */
static const double HOME_SPEED = 2000, HOME_RAMP = 1500;
static const long SPEED_MAX = 4000000, RAMP_MAX = 1000000000;
static const long TRAVEL_DEFAULT = 18000;

typedef struct {
    int fc, addr, nb;
    const uint8_t *val; /* the written values, big-endian */
} request;

static long get32(const uint16_t *w) { return (long)(int32_t)(((uint32_t)w[0] << 16) | w[1]); }

static void put32(uint16_t *w, long v)
{
    uint32_t u = (uint32_t)(int32_t)v;
    w[0] = (uint16_t)(u >> 16);
    w[1] = (uint16_t)(u & 0xFFFF);
}

static long val32(const uint8_t *b)
{
    return (long)(int32_t)((uint32_t)b[0] << 24 | (uint32_t)b[1] << 16 | (uint32_t)b[2] << 8 | b[3]);
}

static long block(const mock_ctl *c, int k) { return get32(c->reg + MOCK_R_DIRECT + 2 * k); }

/* The state word as it is now (the lag is applied when it is read). */
static unsigned word_now(const mock_ctl *c)
{
    if (c->alarm)
        return MOCK_S_ALARM;
    if (c->busy)
        return MOCK_S_BUSY | MOCK_S_MOVING;
    return MOCK_S_READY | (fabs((double)lround(c->pos) - c->target) <= 1.0 ? MOCK_S_INPOS : 0);
}

static void note(mock_ctl *c, double t) { mock_lag_note(&c->lag, t, word_now(c), c->alarm); }

/* Position and velocity tau simulated seconds into a plan. */
static void eval(const mock_ctl_plan *p, double tau, double *x, double *v)
{
    double xx = p->x0, vv = p->v0;
    for (int k = 0; k < p->nseg && tau > 0; k++) {
        double dt = tau < p->seg[k].dur ? tau : p->seg[k].dur;
        xx += vv * dt + 0.5 * p->seg[k].acc * dt * dt;
        vv += p->seg[k].acc * dt;
        tau -= dt;
    }
    *x = xx;
    if (v)
        *v = vv;
}

static double total(const mock_ctl_plan *p)
{
    double t = 0;
    for (int k = 0; k < p->nseg; k++)
        t += p->seg[k].dur;
    return t;
}

/* From rest at x0 to rest at x1: accelerate at a to v, cruise, decelerate
 * at d; a triangle when the distance is too short to reach v. */
static void trapezoid(mock_ctl_plan *p, double x0, double x1, double v, double a, double d)
{
    double dist = fabs(x1 - x0), s = x1 >= x0 ? 1 : -1, vp = v, tc = 0;
    if (v * v / (2 * a) + v * v / (2 * d) > dist)
        vp = sqrt(2 * dist * a * d / (a + d));
    else
        tc = (dist - v * v / (2 * a) - v * v / (2 * d)) / v;
    *p = (mock_ctl_plan){.x0 = x0, .nseg = 3, .decel = d, .positioning = 1};
    p->seg[0] = (mock_ctl_seg){vp / a, s * a};
    p->seg[1] = (mock_ctl_seg){tc, 0};
    p->seg[2] = (mock_ctl_seg){vp / d, -s * d};
}

void mock_ctl_init(mock_ctl *c, const mock_stage_faults *f, uint16_t *reg, double now)
{
    memset(c, 0, sizeof *c);
    if (f)
        c->f = *f;
    if (!(c->f.time_scale > 0))
        c->f.time_scale = 1;
    if (c->f.unit <= 0)
        c->f.unit = 1;
    if (c->f.travel_min == 0 && c->f.travel_max == 0) {
        c->f.travel_min = -TRAVEL_DEFAULT;
        c->f.travel_max = TRAVEL_DEFAULT;
    }
    c->reg = reg;
    memset(reg, 0, MOCK_N_REGS * sizeof reg[0]);
    mock_lag_init(&c->lag, c->f.status_lag_ms > 0 ? c->f.status_lag_ms / 1000.0 : 0, now, word_now(c), 0);
}

void mock_ctl_advance(mock_ctl *c, double now)
{
    if (!c->busy || (c->f.stuck && c->plan.positioning))
        return;
    double tau = (now - c->plan.t0) * c->f.time_scale, T = total(&c->plan);
    if (tau < T) {
        eval(&c->plan, tau, &c->pos, NULL);
        return;
    }
    if (c->plan.positioning)
        c->pos = c->target + (double)c->f.drift_steps;
    else
        eval(&c->plan, T, &c->pos, NULL);
    c->busy = 0;
    note(c, c->plan.t0 + T / c->f.time_scale); /* when it arrived, not when we looked */
}

static void raise_alarm(mock_ctl *c, long code, double now)
{
    c->alarm = code;
    note(c, now);
}

static void begin(mock_ctl *c, double target, double v, double a, double d, double now)
{
    c->target = target;
    trapezoid(&c->plan, c->pos, target, v, a, d);
    c->plan.t0 = now;
    c->busy = 1;
    note(c, now);
}

/* Decelerate from where the motion is now, with the move's deceleration;
 * the target stays what it was (so in-position stays off if short of it). */
static void stop(mock_ctl *c, double now)
{
    if (!c->busy)
        return;
    double x = c->plan.x0, v = 0;
    if (!(c->f.stuck && c->plan.positioning))
        eval(&c->plan, (now - c->plan.t0) * c->f.time_scale, &x, &v);
    double d = c->plan.decel;
    c->plan = (mock_ctl_plan){.t0 = now, .x0 = x, .v0 = v, .nseg = 1, .decel = d};
    c->plan.seg[0] = (mock_ctl_seg){fabs(v) / d, v > 0 ? -d : d};
    c->pos = x;
}

/* Run the block as it stands in the registers. */
static void start_block(mock_ctl *c, double now)
{
    long op = block(c, V_OP), v = block(c, V_SPEED), a = block(c, V_ACCEL), d = block(c, V_DECEL);
    if ((op != MOCK_OP_ABSOLUTE && op != MOCK_OP_INCREMENTAL) || v <= 0 || a <= 0 || d <= 0) {
        raise_alarm(c, MOCK_ALARM_NO_DATA, now); /* never written whole since power-up */
        return;
    }
    double target = (double)block(c, V_POS);
    if (op == MOCK_OP_INCREMENTAL)
        target += (double)lround(c->pos);
    if (target < (double)c->f.travel_min || target > (double)c->f.travel_max)
        raise_alarm(c, MOCK_ALARM_OVERTRAVEL, now);
    else if (c->f.alarm_code)
        raise_alarm(c, c->f.alarm_code, now);
    else
        begin(c, target, (double)v, (double)a, (double)d, now);
}

/* What a request is: function, addresses, values; 0 or an exception. */
static int parse(const uint8_t *pdu, int len, request *r)
{
    if (len < 5)
        return EX_VALUE;
    r->fc = pdu[0];
    r->addr = pdu[1] << 8 | pdu[2];
    r->nb = pdu[3] << 8 | pdu[4];
    r->val = NULL;
    switch (r->fc) {
    case FC_READ:
        return 0; /* the count and range are checked by libmodbus's reply */
    case FC_WRITE_ONE:
        r->nb = 1;
        r->val = pdu + 3;
        return 0;
    case FC_WRITE_MANY:
        if (len < 6 || r->nb < 1 || r->nb > 123 || pdu[5] != 2 * r->nb || len < 6 + 2 * r->nb)
            return EX_VALUE;
        r->val = pdu + 6;
        return 0;
    default:
        return EX_FUNCTION;
    }
}

static int check_value(const mock_ctl *c, int k, long v)
{
    switch (k) {
    case V_OP:
        return v == MOCK_OP_ABSOLUTE || v == MOCK_OP_INCREMENTAL ? 0 : EX_VALUE;
    case V_SPEED:
        return v >= 1 && v <= SPEED_MAX ? 0 : EX_VALUE;
    case V_ACCEL:
    case V_DECEL:
        return v >= 1 && v <= RAMP_MAX ? 0 : EX_VALUE;
    case V_TRIGGER:
        if (v != 0 && v != 1)
            return EX_VALUE;
        return v == 1 && c->busy ? EX_BUSY : 0;
    default:
        return 0; /* any position: the travel is checked at the start */
    }
}

int mock_ctl_check(const mock_ctl *c, const uint8_t *pdu, int len)
{
    request r;
    int e = parse(pdu, len, &r);
    if (e || r.fc == FC_READ)
        return e;
    if (r.addr == MOCK_R_COMMAND && r.nb == 1) {
        unsigned rise = (unsigned)(r.val[0] << 8 | r.val[1]) & ~(unsigned)c->reg[MOCK_R_COMMAND];
        int starts = (rise & (MOCK_C_START | MOCK_C_HOME)) && !(rise & MOCK_C_STOP);
        return starts && c->busy ? EX_BUSY : 0;
    }
    int off = r.addr - MOCK_R_DIRECT;
    if (off < 0 || off % 2 || r.nb % 2 || off + r.nb > 2 * BLOCK_VALUES)
        return EX_ADDRESS; /* read-only, reserved, or half of a 32-bit value */
    for (int k = 0; k < r.nb / 2; k++)
        if ((e = check_value(c, off / 2 + k, val32(r.val + 4 * k))))
            return e;
    return 0;
}

void mock_ctl_publish(mock_ctl *c, double now)
{
    unsigned w;
    long code;
    mock_lag_read(&c->lag, now, &w, &code);
    c->reg[MOCK_R_STATUS] = (uint16_t)w;
    put32(c->reg + MOCK_R_ALARM, code);
    put32(c->reg + MOCK_R_FEEDBACK, lround(c->pos));
}

static void command(mock_ctl *c, unsigned rise, double now)
{
    if (rise & MOCK_C_RESET)
        raise_alarm(c, 0, now);
    if (rise & MOCK_C_STOP) {
        stop(c, now);
        return;
    }
    if (c->alarm)
        return; /* no operation starts while an alarm is present */
    if (rise & MOCK_C_HOME)
        begin(c, 0, HOME_SPEED, HOME_RAMP, HOME_RAMP, now);
    else if (rise & MOCK_C_START)
        start_block(c, now);
}

void mock_ctl_act(mock_ctl *c, const uint8_t *pdu, int len, uint16_t old_command, double now)
{
    request r;
    if (parse(pdu, len, &r) || r.fc == FC_READ)
        return;
    if (r.addr == MOCK_R_COMMAND) {
        command(c, c->reg[MOCK_R_COMMAND] & ~(unsigned)old_command, now);
        return;
    }
    uint16_t *trigger = c->reg + MOCK_R_DIRECT + 2 * V_TRIGGER;
    if (r.addr + r.nb == MOCK_R_DIRECT + 2 * BLOCK_VALUES && get32(trigger) == 1) {
        put32(trigger, 0); /* reads 0 once the block has been taken */
        if (!c->alarm)
            start_block(c, now);
    }
}
