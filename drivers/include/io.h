/* io.h - the safety lines: shutter, source enable, the door interlock and
 * waiting for its edge.
 *
 * A closed shutter is the safe state. The rules every backend obeys live
 * here: the shutter opens only while the interlock reads closed, and a line
 * that cannot be read reports the interlock as open (with the error), so a
 * lost line never looks safe. Backends (gpiod, mock) supply drv_io_hw. */
#ifndef DRV_IO_H
#define DRV_IO_H

#include "drv.h"

typedef struct {
    int (*set_shutter)(void *hw, int open, char *err, size_t errlen);
    int (*set_source)(void *hw, int on, char *err, size_t errlen);
    int (*interlock)(void *hw, int *closed, char *err, size_t errlen); /* 1: door closed */
    /* block until the interlock changes or timeout_s; *changed 0 on timeout */
    int (*wait_edge)(void *hw, double timeout_s, int *changed, int *closed, char *err, size_t errlen);
    void (*close)(void *hw);
} drv_io_hw;

typedef struct {
    const drv_io_hw *ops;
    void *hw;
} drv_io;

/* Each call below returns 0, or -1 with a message; a backend's failure is
 * its own (gpiod: "gpio <line>: <errno text>"; the mock: "mock io:
 * interlock line lost"). */

/* Open the shutter, only while the interlock reads closed. Fails when the
 * interlock cannot be read (the backend's error), reads open ("interlock
 * open: the shutter stays closed"), or the line cannot be set. */
int drv_io_shutter_open(drv_io *io, char *err, size_t errlen);

/* Close the shutter (always attempted; the safe state). Fails only when
 * the line cannot be set (the backend's error). */
int drv_io_shutter_close(drv_io *io, char *err, size_t errlen);

/* Switch the source enable line. Fails when the line cannot be set (the
 * backend's error). */
int drv_io_source(drv_io *io, int on, char *err, size_t errlen);

/* *closed = 1 when the door is closed. On a read error (the backend's
 * message): -1, and *closed = 0. */
int drv_io_interlock(drv_io *io, int *closed, char *err, size_t errlen);

/* Wait for an interlock edge for at most timeout_s. 0 with *changed and the
 * new state (the timeout is no failure: *changed 0), or -1 with the
 * backend's message when the line cannot be read or waited on (then
 * *closed = 0). */
int drv_io_wait_edge(drv_io *io, double timeout_s, int *changed, int *closed, char *err, size_t errlen);

/* Closes the backend and empties io (safe twice). Never fails. */
void drv_io_close(drv_io *io);

/* Open the GPIO lines described by kv (libgpiod v1): chip (gpiochip0, a
 * name, path or number), shutter, source, interlock (line names or
 * offsets; defaults "shutter", "source", "interlock"), <line>_active_low
 * (0|1), debounce_ms (20). 0 or -1 with a message: a bad setting (naming
 * the key), a chip that cannot be opened, a line not on the chip, or a
 * line that cannot be requested (busy: the errno's text), out of memory. */
int drv_io_gpiod_open(const drv_kv *kv, drv_io *io, char *err, size_t errlen);

#endif
