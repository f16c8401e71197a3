/* mock_io.h - the in-process mock io: shutter and source as flags, the
 * interlock from a script of timed changes, and a line that is lost. */
#ifndef MOCK_IO_H
#define MOCK_IO_H

#include "io.h"

#define MOCK_IO_EVENTS 32

typedef struct {
    int shutter, source;
    int closed0;                   /* interlock state at open */
    int n_events;
    double at[MOCK_IO_EVENTS];     /* simulated seconds after open */
    int state[MOCK_IO_EVENTS];     /* 1 closed, 0 open */
    double t0, time_scale;
    double lose_at;                /* the line is lost from then on (< 0: never) */
    double jam_at;                 /* the shutter no longer closes from then on (< 0: never) */
    _Atomic int jammed;            /* a test jammed it (mock_io_jam_shutter) */
    _Atomic int forced;            /* -1, or the interlock state a test set */
} mock_io;

/* Settings: interlock = closed|open (start), script = "T:open,T:closed,..."
 * (simulated seconds), time_scale (1), lose_line_at and jam_shutter_at
 * (seconds; absent: never). 0, or -1 with a message naming the bad setting
 * (a script not in that form or not in time order, more than
 * MOCK_IO_EVENTS changes), or out of memory. Once the line is lost,
 * reading or waiting on the interlock fails ("mock io: interlock line
 * lost"); once the shutter is jammed, closing it fails ("mock io: the
 * shutter does not close (jammed open)") and it stays open; setting a
 * line fails in no other way. */
int mock_io_open(const drv_kv *kv, drv_io *io, char *err, size_t errlen);

/* A test opens (0) or closes (1) the door from now on, over the script;
 * -1 returns to the script. Safe from another thread. Never fails. */
void mock_io_set_interlock(drv_io *io, int closed);

/* From now on closing the shutter fails (a safety fault for the scan's
 * tests). Safe from another thread. Never fails. */
void mock_io_jam_shutter(drv_io *io);

/* What the mock's shutter and source lines were last set to. Never
 * fail. */
int mock_io_shutter(drv_io *io);
int mock_io_source(drv_io *io);

#endif
