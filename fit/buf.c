/* buf.c - the exporters' growing text buffer, and the one number format
 * its tables use. */
#include "buf.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

/* Room for extra more bytes and the NUL; 0, or -1 with oom set. */
static int reserve(fit_buf *b, size_t extra)
{
    size_t need = b->len + extra + 1, cap = b->cap ? b->cap : 4096;
    if (b->data && need <= b->cap)
        return 0;
    while (cap < need)
        cap *= 2;
    char *d = realloc(b->data, cap);
    if (!d) {
        if (b->data) /* what was there, without a partial write */
            b->data[b->len] = '\0';
        b->oom = 1;
        return -1;
    }
    if (!b->data)
        d[0] = '\0';
    b->data = d;
    b->cap = cap;
    return 0;
}

void fit_buf_printf(fit_buf *b, const char *fmt, ...)
{
    if (b->oom)
        return;
    for (int k = 0;;) {
        if (reserve(b, (size_t)k))
            return;
        size_t room = b->cap - b->len;
        va_list ap;
        va_start(ap, fmt);
        k = vsnprintf(b->data + b->len, room, fmt, ap);
        va_end(ap);
        if (k < 0) {
            b->data[b->len] = '\0';
            b->oom = 1;
            return;
        }
        if ((size_t)k < room) {
            b->len += (size_t)k;
            return;
        }
    }
}

void fit_buf_free(fit_buf *b)
{
    free(b->data);
    b->data = NULL;
    b->len = b->cap = 0;
    b->oom = 0;
}

/* a times 10^k, rounded half to even (as glibc), into *m; 1 when the
 * product lies so near a tie that one rounding of the scaling could have
 * decided it (then printf must). */
static int scaled(double a, int k, double *m)
{
    static const double p10[] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
                                 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
    double x = k >= 0 ? a * p10[k] : a / p10[-k];
    *m = rint(x);
    return fabs(fabs(x - floor(x)) - 0.5) < 1e-6;
}

/* %.6g's text for v, written to s (room for 32), its length returned.
 * printf's exact decimal conversion was half an export's time; here the
 * six digits come from one scaling by an exact power of ten and one
 * rounding, which is printf's result except within about 1e-16 of a
 * rounding tie, where printf does it. Outside 1e-16..1e16 (no table
 * value) printf does it too. */
static int g6(double v, char *s)
{
    int n = 0;
    if (v == 0.0 && !signbit(v)) {
        s[0] = '0';
        return 1;
    }
    double a = fabs(v), m;
    if (!(a >= 1e-16 && a < 1e16))
        return snprintf(s, 32, "%.6g", v);
    int e = (int)floor(log10(a));
    if (scaled(a, 5 - e, &m))
        return snprintf(s, 32, "%.6g", v);
    if (m < 1e5) { /* log10 rounded up across a power of ten */
        e--;
        if (scaled(a, 5 - e, &m))
            return snprintf(s, 32, "%.6g", v);
    }
    if (m >= 1e6) { /* rounded up to the next power, or log10 rounded down */
        e++;
        if (scaled(a, 5 - e, &m))
            return snprintf(s, 32, "%.6g", v);
        if (m >= 1e6) {
            m = 1e5;
            e++;
        }
    }
    char d[6];
    long im = (long)m;
    for (int i = 5; i >= 0; i--, im /= 10)
        d[i] = (char)('0' + im % 10);
    int nd = 6;
    while (nd > 1 && d[nd - 1] == '0')
        nd--;
    if (v < 0)
        s[n++] = '-';
    if (e < -4 || e >= 6) {
        s[n++] = d[0];
        if (nd > 1) {
            s[n++] = '.';
            for (int i = 1; i < nd; i++)
                s[n++] = d[i];
        }
        return n + snprintf(s + n, 8, "e%c%02d", e < 0 ? '-' : '+', abs(e));
    }
    if (e < 0) {
        s[n++] = '0';
        s[n++] = '.';
        for (int i = 0; i < -e - 1; i++)
            s[n++] = '0';
        for (int i = 0; i < nd; i++)
            s[n++] = d[i];
        return n;
    }
    for (int i = 0; i <= e; i++)
        s[n++] = d[i];
    if (nd > e + 1) {
        s[n++] = '.';
        for (int i = e + 1; i < nd; i++)
            s[n++] = d[i];
    }
    return n;
}

void fit_buf_value(fit_buf *b, double v, char end)
{
    if (b->oom || reserve(b, 40))
        return;
    b->len += (size_t)g6(v, b->data + b->len);
    b->data[b->len++] = end;
    b->data[b->len] = '\0';
}
