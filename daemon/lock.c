/* lock.c - the database's lock file (see lock.h). flock belongs to the
 * open file description, so it is released when the process ends however
 * it ends (SIGKILL included), and a stale lock file is harmless: only the
 * flock counts, never the file's existence or the pid in it. */
#include "lock.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <sys/file.h>
#include <unistd.h>

#include "config.h"

static long holder_pid(int fd)
{
    char buf[32] = "";
    ssize_t n = pread(fd, buf, sizeof buf - 1, 0);
    long pid = 0;
    if (n > 0) {
        buf[n] = '\0';
        sscanf(buf, "%ld", &pid);
    }
    return pid;
}

int gd_lock_take(const char *db_path, int *out, char *err, size_t errlen)
{
    char path[GD_PATH + 8];
    snprintf(path, sizeof path, "%s.lock", db_path);
    *out = -1;
    int fd = open(path, O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd < 0) {
        snprintf(err, errlen, "lock file %s: %s", path, strerror(errno));
        return -1;
    }
    if (flock(fd, LOCK_EX | LOCK_NB)) {
        int e = errno;
        long pid = e == EWOULDBLOCK ? holder_pid(fd) : 0;
        if (e != EWOULDBLOCK)
            snprintf(err, errlen, "lock file %s: %s", path, strerror(e));
        else if (pid > 0)
            snprintf(err, errlen, "another goniod (pid %ld) runs on %s (it holds %s): one goniod per state directory",
                     pid, db_path, path);
        else
            snprintf(err, errlen, "another process holds %s: one goniod per state directory", path);
        close(fd);
        return -1;
    }
    char pid[32];
    int n = snprintf(pid, sizeof pid, "%ld\n", (long)getpid());
    if (ftruncate(fd, 0) || pwrite(fd, pid, (size_t)n, 0) != n) {
        snprintf(err, errlen, "lock file %s: %s", path, strerror(errno));
        close(fd);
        return -1;
    }
    *out = fd;
    return 0;
}

void gd_lock_release(int fd)
{
    if (fd >= 0)
        close(fd); /* the flock goes with the last descriptor */
}
