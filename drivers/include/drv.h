/* drv.h - what every driver shares: errors as values with a message, and
 * the key=value settings a driver is opened from (one config section).
 *
 * Every driver call returns 0 or -1 and fills err; none blocks longer than
 * its timeout, none exits. Settings are looked up by key with a default and
 * checked; a bad value is an error naming the key. */
#ifndef DRV_DRV_H
#define DRV_DRV_H

#include <stddef.h>

#define DRV_ERRLEN 256
#define DRV_KV_MAX 48

/* What a driver says that is not an error: a notice (a setting that could
 * not take effect, e.g. no RS485 on this adapter) or a retry (a timeout,
 * CRC error or dropped link about to be tried again). A retry that then
 * succeeds leaves no error behind, so without this it would be silent. */
typedef enum { DRV_NOTE_NOTICE, DRV_NOTE_RETRY } drv_note_kind;
typedef void (*drv_note_fn)(void *ctx, drv_note_kind kind, const char *msg);

/* Where a driver sends its notes, and the part's name for its messages;
 * copied into the driver at open. */
typedef struct {
    const char *section; /* "stage.detector", borrowed */
    drv_note_fn fn;      /* NULL: notes are dropped */
    void *ctx;
} drv_reporter;

/* One config section: keys and values, borrowed from the caller. The
 * optional parts serve a config checker: origin[i] ("file.ini:12") prefixes
 * a message about key i; used[i] is set when key i is looked up, so keys
 * no driver reads can be reported; with check_only set, a driver's open
 * parses and checks its settings and returns 0 before any I/O (nothing is
 * opened, *out is untouched). */
typedef struct {
    const char *section; /* for messages, e.g. "stage.theta" */
    int n;
    const char *key[DRV_KV_MAX];
    const char *value[DRV_KV_MAX];
    const char *origin[DRV_KV_MAX];
    unsigned char *used; /* NULL, or DRV_KV_MAX flags */
    int check_only;
    drv_note_fn note;    /* optional: the driver's notes go here */
    void *note_ctx;
} drv_kv;

/* Add key=value (borrowed). 0, or -1 when the section is full. */
int drv_kv_add(drv_kv *kv, const char *key, const char *value);

/* The value of key (the last one set wins), or def when absent. Never
 * fails. */
const char *drv_kv_str(const drv_kv *kv, const char *key, const char *def);

/* Numbers: def when absent; -1 with "section: key = 'v' ..." when the value
 * does not parse or is outside [lo, hi]. 0 otherwise (def is not checked
 * against the range); *out is untouched on failure. */
int drv_kv_double(const drv_kv *kv, const char *key, double def, double lo, double hi, double *out, char *err,
                  size_t errlen);
int drv_kv_int(const drv_kv *kv, const char *key, long def, long lo, long hi, long *out, char *err, size_t errlen);

/* "origin: section: key = 'value' what" into err: the message about a bad
 * setting, with its file and line when the kv knows them. Never fails: a
 * value over 80 characters is cut ("...") so that what stays in, the whole
 * to errlen. */
void drv_kv_error(const drv_kv *kv, const char *key, char *err, size_t errlen, const char *what);

/* The reporter a driver opened from kv keeps. Never fails. */
drv_reporter drv_kv_reporter(const drv_kv *kv);

/* "[section] message" to the reporter's function, if any. Never fails:
 * the note is cut to DRV_ERRLEN. */
void drv_report(const drv_reporter *r, drv_note_kind kind, const char *fmt, ...) __attribute__((format(printf, 3, 4)));

/* Monotonic seconds, and a sleep that is not cut short by signals (0 or
 * less, or NaN: no sleep). Neither fails. */
double drv_now(void);
void drv_sleep(double seconds);

#endif
