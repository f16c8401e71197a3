/* stage.h - a rotation stage: home, move to an absolute angle, position,
 * busy, stop, close.
 *
 * The motion rules every stage obeys live here, once: soft limits, steps
 * per degree, approach from one side (backlash), a settle time, and a
 * position check after each move (the readback within a tolerance, else an
 * error). A stage backend (Modbus controller, in-process mock) supplies only
 * the low-level operations in drv_stage_hw, in steps. */
#ifndef DRV_STAGE_H
#define DRV_STAGE_H

#include "drv.h"

/* Low-level operations of a backend, in motor steps. Each returns 0 or -1
 * with a message and never blocks longer than the backend's own timeout. */
typedef struct {
    int (*start_move)(void *hw, long steps, char *err, size_t errlen); /* absolute; returns once started */
    int (*start_home)(void *hw, char *err, size_t errlen);
    int (*status)(void *hw, int *moving, int *alarm, long *alarm_code, char *err, size_t errlen);
    int (*read_steps)(void *hw, long *steps, char *err, size_t errlen); /* feedback position */
    int (*stop)(void *hw, char *err, size_t errlen);
    int (*reset_alarm)(void *hw, char *err, size_t errlen);
    void (*close)(void *hw);
} drv_stage_hw;

typedef struct {
    double steps_per_deg;   /* default 100 */
    double min_deg, max_deg; /* soft limits, default -90, 90 */
    double backlash_deg;    /* approach every target from below by this much (0: off); default 0.5 */
    double settle_s;        /* after motion stops, before the check; default 0.05 */
    double tolerance_deg;   /* readback must be within this; default 0.01 */
    double move_timeout_s;  /* one move or homing; default 60 */
    double poll_s;          /* status polling period; default 0.01 */
} drv_stage_params;

typedef struct {
    const drv_stage_hw *ops;
    void *hw;
    drv_stage_params p;
    int homed;
} drv_stage;

/* The motion settings from a config section: steps_per_deg, min_deg,
 * max_deg, backlash_deg, settle_s, tolerance_deg, move_timeout_s, poll_s. */
int drv_stage_params_from(const drv_kv *kv, drv_stage_params *p, char *err, size_t errlen);

/* Open a stage on a backend already opened (takes ownership of hw). */
void drv_stage_init(drv_stage *st, const drv_stage_hw *ops, void *hw, const drv_stage_params *p);

/* Home and wait for it; the position is then 0 deg. */
int drv_stage_home(drv_stage *st, char *err, size_t errlen);

/* Move to deg (within the soft limits), approaching from below by the
 * backlash, wait, settle, and check the readback. */
int drv_stage_move(drv_stage *st, double deg, char *err, size_t errlen);

int drv_stage_position(drv_stage *st, double *deg, char *err, size_t errlen);
int drv_stage_busy(drv_stage *st, int *busy, char *err, size_t errlen);
int drv_stage_stop(drv_stage *st, char *err, size_t errlen);
void drv_stage_close(drv_stage *st);

/* Open the Modbus stage described by kv (see README: transport, register
 * map, motion); fills st. 0 or -1 with a message. */
int drv_stage_modbus_open(const drv_kv *kv, drv_stage *st, char *err, size_t errlen);

#endif
