/* log.c - levelled lines on stderr (see log.h). */
#include "log.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static int max_level = GD_LOG_INFO;

void gd_log_level(int level)
{
    max_level = level;
}

void gd_log(int level, const char *fmt, ...)
{
    static const char *const names[] = {"error", "warning", "info", "debug"};
    static const int syslog_prio[] = {3, 4, 6, 7};
    if (level > max_level || level < 0 || level > GD_LOG_DEBUG)
        return;
    char msg[1024], head[64]; /* msg: a line, room for a message (GD_ERRLEN) and its context */
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    if (getenv("JOURNAL_STREAM"))
        snprintf(head, sizeof head, "<%d>", syslog_prio[level]);
    else {
        time_t now = time(NULL);
        struct tm t;
        strftime(head, sizeof head, "%Y-%m-%dT%H:%M:%SZ ", gmtime_r(&now, &t));
    }
    fprintf(stderr, "%s%s: %s\n", head, names[level], msg);
}
