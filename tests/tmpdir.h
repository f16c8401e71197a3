/* tmpdir.h - the scratch directory a daemon test keeps its databases,
 * configs and tokens in: made fresh under /tmp at the start of main and
 * removed whatever the tests' outcome, so a failed run leaves nothing. */
#ifndef TMPDIR_H
#define TMPDIR_H

#include <stdio.h>
#include <stdlib.h>

/* Make a fresh directory /tmp/PREFIX-XXXXXX into dir; 0 on success. */
static inline int td_make(char *dir, size_t cap, const char *prefix)
{
    snprintf(dir, cap, "/tmp/%s-XXXXXX", prefix);
    return mkdtemp(dir) ? 0 : -1;
}

/* Remove the directory and everything in it; says so if it could not. */
static inline void td_remove(const char *dir)
{
    char cmd[160];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    if (system(cmd))
        fprintf(stderr, "could not remove %s\n", dir);
}

#endif
