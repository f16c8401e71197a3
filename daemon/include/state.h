/* state.h - a scan's and a fit's states as types. Inside goniod they are
 * these enums (a switch over one is checked for every state); their names
 * are what the outside sees, the same text in the database, the API's
 * JSON, the metrics and the log, and this is the one table of them. */
#ifndef GD_STATE_H
#define GD_STATE_H

/* In the order the metrics list them. */
typedef enum {
    GD_SCAN_IDLE,        /* created, not started (or its worker starting) */
    GD_SCAN_HOMING,
    GD_SCAN_REFERENCE,   /* the dark and the undeviated beam */
    GD_SCAN_MEASURING,
    GD_SCAN_PAUSED,
    GD_SCAN_FITTING,     /* every point in; its fit waits, runs, or was never stored */
    GD_SCAN_DONE,
    GD_SCAN_ABORTED,
    GD_SCAN_FAILED,
    GD_SCAN_INTERRUPTED, /* goniod stopped during it: resumable */
} gd_scan_state;
/* how many (not a state of its own, so a switch needs no case for it) */
#define GD_SCAN_STATES (GD_SCAN_INTERRUPTED + 1)

/* The status's fit: the latest one queued or run since goniod started. */
typedef enum {
    GD_FIT_NONE,
    GD_FIT_QUEUED,
    GD_FIT_RUNNING,
    GD_FIT_DONE,      /* a result stored (converged, at a bound, iteration limit) */
    GD_FIT_FAILED,    /* stored as failed, or not stored at all */
    GD_FIT_CANCELLED, /* goniod stopped during it: nothing stored */
} gd_fit_state;
#define GD_FIT_STATES (GD_FIT_CANCELLED + 1)

/* The state's name ("idle", "homing", ...). Never fails: a value that is
 * no state reads "invalid". */
const char *gd_scan_state_name(gd_scan_state s);

/* The state named name into *s: 0, or -1 for a name that is none (NULL
 * too), *s untouched; the caller says where the name came from. No other
 * failure. */
int gd_scan_state_parse(const char *name, gd_scan_state *s);

/* The same for fits ("none", "queued", ...): the name never fails
 * ("invalid" for no state), the parse fails only on a name that is none. */
const char *gd_fit_state_name(gd_fit_state s);
int gd_fit_state_parse(const char *name, gd_fit_state *s);

/* The scan's worker drives the instrument in s (homing to paused): a scan
 * the store holds in one at start-up was cut off by goniod's stop. 1 or
 * 0; never fails (a value that is no state: 0). */
int gd_scan_state_live(gd_scan_state s);

/* s ends the scan's run (done, aborted, failed, interrupted): the store
 * stamps its finish. 1 or 0; never fails (a value that is no state: 0). */
int gd_scan_state_finished(gd_scan_state s);

/* s is a scan whose worker ended before its points were all in, keeping
 * them (interrupted, failed): it may resume, or be aborted for good. 1 or
 * 0; never fails (a value that is no state: 0). */
int gd_scan_state_resumable(gd_scan_state s);

#endif
