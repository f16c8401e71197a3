/* daemon.h - goniod's core as a C API: one instrument, one scan at a time
 * in a worker thread, the automatic fit in another, a status snapshot any
 * thread may take. The HTTP server and the tests drive it through here.
 *
 * The scan's and the fit's states are in state.h. Control calls return
 * GD_OK or a code that maps onto an HTTP status, with a message. */
#ifndef GD_DAEMON_H
#define GD_DAEMON_H

#include <stddef.h>

#include "config.h"
#include "state.h"

typedef enum {
    GD_OK = 0,
    GD_EINVAL, /* a bad request (400) */
    GD_ENOENT, /* no such scan (404) */
    GD_EBUSY,  /* another scan runs (409) */
    GD_ESTATE, /* not possible in the scan's state (409) */
    GD_EIO     /* the store or the instrument failed (500) */
} gd_code;

enum { GD_ERR_STAGE, GD_ERR_DETECTOR, GD_ERR_IO, GD_ERR_STORE, GD_ERR_KINDS };

/* The instrument's parts, named by their config sections. */
enum { GD_PART_SAMPLE, GD_PART_ARM, GD_PART_DETECTOR, GD_PART_IO, GD_PARTS };
extern const char *const gd_lab_part_names[GD_PARTS];

/* The running estimate (estimate.c): while a scan runs, its points so far
 * fitted each time an incidence's curves are complete. Shown, never
 * stored: the scan's own fit, once all its points are in, is the result. */
#define GD_EST_PARAMS 4
#define GD_EST_HISTORY 8
typedef struct {
    char name[24];
    double value, std;
} gd_est_param;
typedef struct {
    int curves;                /* (incidence, side) curves the estimate was fitted on */
    double value, std, rms;    /* its first parameter (the width) and rms */
} gd_est_step;
typedef struct {
    long scan_id;              /* the scan estimated (0: none yet) */
    int running;               /* a refit runs now */
    char model[16];            /* the family ("" before the first estimate) */
    int n_params;
    gd_est_param params[GD_EST_PARAMS];
    double rms;                /* normalised residuals: about 1 when the model describes the data */
    int warm;                  /* it started from the one before (its family, width and resolution) */
    int curves;
    long points;
    long superseded;           /* refits cancelled by a newer curve or the scan's own fit */
    int n_history;             /* the last GD_EST_HISTORY estimates of this scan, oldest first */
    gd_est_step history[GD_EST_HISTORY];
} gd_estimate;

/* An adaptive scan's choices (adaptive.h): the latest round's purpose
 * or why the scan stopped (that is stored too, as the scan's event). */
typedef struct {
    long scan_id;              /* the adaptive scan (0: the current scan is not one) */
    int rounds;                /* rounds planned after the coarse pass */
    int choosing;              /* a round is being chosen now */
    int stopped;               /* it needs no more points */
    int fallback;              /* the model did not describe the data: the fixed grid near the lobes */
    char reason[256];
    double target_rel_std, worst_rel_std; /* worst: NAN before the first fit */
    char worst[24];            /* the parameter with the worst relative std */
    long max_points;
    double max_minutes, minutes; /* minutes: the plan's modelled instrument time so far */
    long predicted_total;      /* the points the target needs, within the caps (the ETA's basis) */
    char basis[256];           /* how predicted_total was estimated */
    double choosing_s;         /* the choices' computing time (fits, sensitivities) in this goniod's run */
    int ahead;                 /* rounds chosen while the round before was measured */
    double idle_s;             /* of choosing_s, what the stages waited for by the cost model: a choice made
                                * ahead beyond its round's modelled time, a choice made after one in full */
} gd_adaptive_status;

typedef struct {
    long scan_id;              /* 0: none yet */
    gd_scan_state scan_state;
    char reason[256];          /* of a pause, failure, abort */
    long done, total;
    double eta_s;              /* -1 unknown */
    char eta_basis[160];       /* how eta_s was estimated */
    double incidence_deg, arm_deg; /* read from the stages (the latest reading) */
    int angles_known;          /* both stages have been read at least once */
    int interlock_closed;
    long fit_scan_id;
    gd_fit_state fit_state;
    int fit_iterations;        /* least-squares iterations so far (all runs) */
    int fit_evaluations;       /* model evaluations so far */
    double fit_rms;            /* at the latest iteration; the result's once done */
    double fit_seconds;
    char last_error[512];
    long points_total;         /* measured since goniod started */
    long driver_errors[GD_ERR_KINDS];
    long driver_retries[GD_ERR_KINDS]; /* link faults a driver retried (store: unused) */
    int part_mock[GD_PARTS];   /* the part runs on the built-in mock driver */
    double started_at;         /* drv_now() at open */
    int scanning, fitting;     /* a scan worker runs; a fit runs or waits */
    gd_estimate est;
    gd_adaptive_status adaptive;
} gd_status;

typedef struct gd_daemon gd_daemon;

/* One point of the running estimate's simulation (degrees; side 'T' or 'R'). */
typedef struct {
    char side;
    double ti_deg, ts_deg, value;
} gd_estimate_point;

/* A copy of the running estimate's simulation at the points it was fitted
 * on, when the last estimate is scan id's (else *n = 0, *pts NULL): the
 * page draws it as the curves grow. Free *pts. 0, or -1 out of memory. */
int gd_estimate_points(gd_daemon *d, long id, gd_estimate_point **pts, size_t *n);

/* Open the store (marking scans that were running as interrupted, and
 * queueing fits that never finished) and the instrument. 0 or -1. -1 with
 * a message, nothing left open: out of memory; the database's lock taken
 * by another goniod (its pid) or process, or the lock file not to be
 * created or written; the store (gd_store_open's and gd_store_recover's
 * messages) or the newest scan's row (a database error, a state none of
 * ours); a part of the instrument that does not open ("[section] (driver):
 * message"); or the interlock monitor's thread not starting. */
int gd_daemon_open(gd_daemon **d, const gd_config *c, char *err, size_t errlen);

/* Stop gracefully: a running scan closes the shutter, stops the stages,
 * keeps its points and becomes "interrupted" (resumable); a running fit is
 * cancelled (it ends within one model evaluation, nothing of it stored)
 * and its scan stays "fitting", to be fitted again at the next start.
 * grace_s bounds the wait for that evaluation. Returns 0, or 1 when the
 * fit outlived the grace: it still uses d and the config, so the caller
 * must exit without freeing them. Never fails otherwise (NULL: 0): errors
 * of the drivers and the store on the way out are not reported. */
int gd_daemon_close(gd_daemon *d, double grace_s);

/* Start a scan of the request (JSON). GD_OK with *id, GD_EINVAL (bad
 * request), GD_EBUSY (another scan runs). GD_EINVAL is gd_request_parse's
 * message naming the field, or a grid with no point the arm reaches
 * outside the blind zone; GD_EBUSY says "scan N is STATE: one scan at a
 * time"; GD_EIO is out of memory, the store's error writing the scan, or
 * the scan thread not starting. */
int gd_scan_start(gd_daemon *d, const char *request_json, long *id, char *err, size_t errlen);

/* Pause after the point in flight (shutter closed). GD_OK (a scan paused
 * already too: the request stands), GD_ENOENT ("no scan N"), GD_ESTATE
 * (not the scan running: "scan N is STATE, not running"), or GD_EIO (the
 * store failed reading the scan, or holds a state none of ours). */
int gd_scan_pause(gd_daemon *d, long id, char *err, size_t errlen);

/* Resume a paused scan (refused while the interlock is open), or an
 * interrupted one from its last stored point with fresh dark and
 * reference readings. GD_OK, GD_ENOENT ("no scan N"); GD_ESTATE: the
 * running scan is not paused (yet), the interlock is open, or the scan,
 * not running, is neither interrupted nor failed (idle, fitting, done,
 * aborted); GD_EBUSY: another scan runs; GD_EIO: the store failed (reading
 * the scan, or a state none of ours), or the scan thread did not start. */
int gd_scan_resume(gd_daemon *d, long id, char *err, size_t errlen);

/* Stop motion and end the scan as aborted, keeping its points. GD_OK: a
 * running scan is told to (it ends at its next check), an interrupted or
 * failed one is aborted in the store at once. GD_ENOENT ("no scan N"),
 * GD_ESTATE (any other state, the worker not running: "nothing to
 * abort"), GD_EIO (the store failed reading or writing the scan). */
int gd_scan_abort(gd_daemon *d, long id, char *err, size_t errlen);

/* Fit a done scan again, with model and hybrid as in the config's
 * fit_model (not off) and fit_hybrid (NULL or "": the config's), or fit a
 * scan whose fit was never stored (left "fitting"). The scan reads
 * "fitting" until the new fit is stored; the older fits stay in the
 * store, the API shows the latest. GD_OK, GD_EINVAL (an unknown model:
 * the message lists the family table's names; or an unknown hybrid),
 * GD_ENOENT, GD_ESTATE (not done, or a fit of it waits or runs), GD_EBUSY
 * (the fit queue is full), GD_EIO. GD_ENOENT says "no scan N"; GD_EIO is
 * the store's error reading the scan (a state none of ours too) or setting
 * it "fitting". */
int gd_scan_fit(gd_daemon *d, long id, const char *model, const char *hybrid, char *err, size_t errlen);

/* The stored state of scan id. GD_OK, GD_ENOENT, GD_EIO (also a state
 * the store holds that is none of gd_scan_state's). The message is "no
 * scan N" or the store's. */
int gd_scan_get_state(gd_daemon *d, long id, gd_scan_state *state, char *err, size_t errlen);

/* The status: the newest scan (also one a restart left interrupted or
 * fitting) and its state, progress, angles, interlock, fit. Never fails. */
void gd_status_get(gd_daemon *d, gd_status *out);

/* Block until no scan is running and no fit is queued or running, or
 * timeout_s passes. 0 idle, -1 timeout. Nothing else fails. */
int gd_daemon_wait_idle(gd_daemon *d, double timeout_s);

/* The config the daemon runs with (for the HTTP layer). Never fails. */
const gd_config *gd_daemon_config(gd_daemon *d);

#endif
