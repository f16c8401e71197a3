/* buf.h - a growing text buffer: the exporters write files' contents here
 * and the caller does the I/O (fit/ never touches files). */
#ifndef FIT_BUF_H
#define FIT_BUF_H

#include <stddef.h>

typedef struct {
    char *data; /* NUL-terminated */
    size_t len, cap;
    int oom;    /* an append failed: the content is incomplete */
} fit_buf;

/* Append formatted text; on failure set oom and keep what was there. It
 * fails when out of memory or when vsnprintf refuses the format (an
 * encoding error); once oom is set, later appends do nothing. */
void fit_buf_printf(fit_buf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* Append v as printf's "%.6g" would, then the character end. The tables'
 * many numbers use it: it is several times faster (printf only near a
 * rounding tie). Fails as fit_buf_printf does. */
void fit_buf_value(fit_buf *b, double v, char end);

/* Frees the text and empties b (oom cleared: reusable). Never fails. */
void fit_buf_free(fit_buf *b);

#endif
