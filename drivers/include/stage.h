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
    double start_timeout_s; /* a start must show (busy, moving, feedback) within this; default 1 */
    double poll_s;          /* status polling period; default 0.01 */
} drv_stage_params;

typedef struct {
    const drv_stage_hw *ops;
    void *hw;
    drv_stage_params p;
    int homed;
    char name[48];          /* the config section, "stage.detector": every message starts "[name] " */
    double last_deg;        /* the latest position read, for a status that needs no I/O */
    int have_last;
} drv_stage;

/* The motion settings from a config section: steps_per_deg, min_deg,
 * max_deg, backlash_deg, settle_s, tolerance_deg, move_timeout_s,
 * start_timeout_s, poll_s. 0, or -1 with a message naming the key: a value
 * that does not parse or is out of its range, or max_deg not above
 * min_deg. */
int drv_stage_params_from(const drv_kv *kv, drv_stage_params *p, char *err, size_t errlen);

/* Open a stage on a backend already opened (takes ownership of hw); name
 * (the config section) prefixes its messages. Never fails (a name longer
 * than 47 characters is cut; none: "stage"). */
void drv_stage_init(drv_stage *st, const char *name, const drv_stage_hw *ops, void *hw, const drv_stage_params *p);

/* Every call below returns 0, or -1 with a message that starts with the
 * stage's name ("[stage.detector] ..."): the backend's own error (link,
 * exception), an alarm (its code in hex, as controller manuals print
 * them), or a timeout (after which the stage is stopped; "stopping it
 * failed" when that failed too). */

/* Home and wait for it; the position is then 0 deg. Fails when the start
 * shows no motion within start_timeout_s and the stage is not at 0, when
 * homing outlasts move_timeout_s (the stage is stopped), on an alarm, or
 * when the readback afterwards is not 0 within tolerance_deg. */
int drv_stage_home(drv_stage *st, char *err, size_t errlen);

/* Move to deg (within the soft limits), approaching from below by the
 * backlash, wait, settle, and check the readback. A target the stage is
 * already at (to the step) starts nothing. After a start the status must
 * show the stage busy within start_timeout_s (a status read earlier may
 * still be the one from before the start); a start that shows nothing by
 * then happened unseen if the feedback left its place or stands at the
 * target (the readback decides), else it never started. Fails outside
 * the soft limits, before homing, on a start that never happened, a move
 * outlasting move_timeout_s (stopped), an alarm, or a readback off the
 * target by more than tolerance_deg. */
int drv_stage_move(drv_stage *st, double deg, char *err, size_t errlen);

/* Move a to deg_a and b to deg_b at once, each by drv_stage_move's rules
 * (both planned before either starts: a target outside a's limits moves
 * neither). Both are polled in turn from this thread, never concurrently:
 * two stages may share one bus. Fails as drv_stage_move does, with the
 * failed stage's name; the other stage, if still in motion, is then
 * stopped, and the message ends "; [name] stopped" (or "; [name]
 * stopping it failed: ..."); its last position is then unknown
 * (have_last 0). */
int drv_stage_move_pair(drv_stage *a, double deg_a, drv_stage *b, double deg_b, char *err, size_t errlen);

/* The feedback position in degrees (and kept in st->last_deg). Fails with
 * the backend's error only. */
int drv_stage_position(drv_stage *st, double *deg, char *err, size_t errlen);
/* Whether the stage moves, from its status. Fails with the backend's error
 * only: an alarm is not one here (a move or homing reports it). */
int drv_stage_busy(drv_stage *st, int *busy, char *err, size_t errlen);
/* Stop at once, without waiting. Fails with the backend's error only. */
int drv_stage_stop(drv_stage *st, char *err, size_t errlen);
/* Closes the backend and empties st (safe twice). Never fails. */
void drv_stage_close(drv_stage *st);

/* Open the Modbus stage described by kv (see README: transport, register
 * map, motion, rs485 = auto|on|off); fills st. -1 with a message on a bad
 * setting, a connection that cannot be made, or RS485 mode asked for
 * ("on") and refused by the adapter. Retries and an RS485 mode the
 * adapter cannot take ("auto") are reported through kv's note. Also -1
 * when out of memory. Its calls fail with "modbus <what>: <libmodbus
 * text>" once the retries are spent (a timeout, CRC error or dropped link;
 * "connection lost, reconnecting" when reconnecting failed too), at once
 * on an exception response. */
int drv_stage_modbus_open(const drv_kv *kv, drv_stage *st, char *err, size_t errlen);

#endif
