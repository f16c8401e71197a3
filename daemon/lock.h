/* lock.h - one goniod per database: an exclusive flock on DATABASE.lock,
 * taken before recovery or any write and held for the process's life.
 * A second goniod on the same state directory would otherwise mark the
 * first's running scan interrupted and resume it, moving the stages under
 * it. Internal to daemon/. */
#ifndef GD_LOCK_H
#define GD_LOCK_H

#include <stddef.h>

/* Take the lock of the database at db_path (the file db_path.lock, created
 * if needed, holds the holder's pid). *fd is the lock's descriptor. -1
 * with a message naming the holder's pid when another process has it, or
 * the reason the file cannot be opened. */
int gd_lock_take(const char *db_path, int *fd, char *err, size_t errlen);

/* Let it go (fd < 0: nothing). */
void gd_lock_release(int fd);

#endif
