/* io.c - the safety rules of every io backend: the shutter opens only on a
 * closed interlock, and an unreadable interlock counts as open. */
#include "io.h"

#include <stdio.h>
#include <string.h>

int drv_io_interlock(drv_io *io, int *closed, char *err, size_t errlen)
{
    if (io->ops->interlock(io->hw, closed, err, errlen)) {
        *closed = 0; /* a lost line is never safe */
        return -1;
    }
    return 0;
}

int drv_io_shutter_open(drv_io *io, char *err, size_t errlen)
{
    int closed;
    if (drv_io_interlock(io, &closed, err, errlen))
        return -1;
    if (!closed) {
        snprintf(err, errlen, "interlock open: the shutter stays closed");
        return -1;
    }
    return io->ops->set_shutter(io->hw, 1, err, errlen);
}

int drv_io_shutter_close(drv_io *io, char *err, size_t errlen)
{
    return io->ops->set_shutter(io->hw, 0, err, errlen);
}

int drv_io_source(drv_io *io, int on, char *err, size_t errlen)
{
    return io->ops->set_source(io->hw, on, err, errlen);
}

int drv_io_wait_edge(drv_io *io, double timeout_s, int *changed, int *closed, char *err, size_t errlen)
{
    if (io->ops->wait_edge(io->hw, timeout_s, changed, closed, err, errlen)) {
        *closed = 0;
        return -1;
    }
    return 0;
}

void drv_io_close(drv_io *io)
{
    if (io->ops && io->ops->close)
        io->ops->close(io->hw);
    memset(io, 0, sizeof *io);
}
