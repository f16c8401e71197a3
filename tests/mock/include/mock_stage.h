/* mock_stage.h - the in-process mock stage: a drv_stage backend with speed,
 * acceleration and a time scale (simulated seconds per real second, so
 * tests run fast), fault injection chosen by settings, and a status that
 * can lag the motion as a real controller's does. */
#ifndef MOCK_STAGE_H
#define MOCK_STAGE_H

#include "mock_lag.h"
#include "stage.h"

#define MOCK_STAGE_LOG 64

typedef struct {
    double pos, start, target; /* steps */
    double t0;                 /* real time the move started */
    double speed, accel;       /* steps/s, steps/s^2 (simulated) */
    double time_scale;
    int moving;
    /* faults */
    int stuck, fail_after;     /* never arrives; every call fails after this many (0: never) */
    int deaf;                  /* takes a start and never begins it (status ready, feedback still) */
    long drift_steps, alarm_code;
    int calls;
    int alarm;                 /* the alarm is up (shown after the lag) */
    mock_lag lag;              /* status_lag_s: what status reports, and when */
    /* the targets asked for, in order, for tests of the motion rules */
    int n_log;
    long log[MOCK_STAGE_LOG];
} mock_stage;

/* Open the mock on st from settings: speed (2000), accel (8000),
 * time_scale (1), fault = none|stuck|drift|alarm|timeout|deaf, drift_steps,
 * alarm_code, fail_after, status_lag_s (0 to 10, default 0: the status,
 * moving and alarm, shows the motion as it was this many real seconds
 * ago, while the position is current), start_deg (0: where the stage
 * stands when opened, before any homing); and the motion settings of
 * drv_stage. 0, or -1 with a message naming the bad setting, or out of
 * memory. Its calls fail only by the timeout fault ("mock stage: no answer
 * (injected timeout)": every start, status or position read after the
 * first fail_after); the other faults show as drv_stage's own failures (a
 * move that never ends or starts, an alarm, a readback off). */
int mock_stage_open(const drv_kv *kv, drv_stage *st, char *err, size_t errlen);

#endif
