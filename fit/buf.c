/* buf.c - the exporters' growing text buffer. */
#include "buf.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

void fit_buf_printf(fit_buf *b, const char *fmt, ...)
{
    if (b->oom)
        return;
    for (;;) {
        size_t room = b->cap - b->len;
        va_list ap;
        va_start(ap, fmt);
        int k = b->data ? vsnprintf(b->data + b->len, room, fmt, ap) : -2;
        va_end(ap);
        if (k == -1) {
            b->data[b->len] = '\0'; /* what was there, without a partial write */
            b->oom = 1;
            return;
        }
        if (k >= 0 && (size_t)k < room) {
            b->len += (size_t)k;
            return;
        }
        size_t need = b->len + (k > 0 ? (size_t)k : 0) + 1, cap = b->cap ? b->cap : 4096;
        while (cap < need)
            cap *= 2;
        char *d = realloc(b->data, cap);
        if (!d) {
            if (b->data) /* the cut text vsnprintf left after it goes */
                b->data[b->len] = '\0';
            b->oom = 1;
            return;
        }
        if (!b->data)
            d[0] = '\0';
        b->data = d;
        b->cap = cap;
    }
}

void fit_buf_free(fit_buf *b)
{
    free(b->data);
    b->data = NULL;
    b->len = b->cap = 0;
    b->oom = 0;
}
