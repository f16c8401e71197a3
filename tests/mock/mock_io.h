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
} mock_io;

/* Settings: interlock = closed|open (start), script = "T:open,T:closed,..."
 * (simulated seconds), time_scale (1), lose_line_at (seconds; absent:
 * never). */
int mock_io_open(const drv_kv *kv, drv_io *io, char *err, size_t errlen);

#endif
