/* daemon_int.h - what daemon.c, scan.c and fitjob.c share: the daemon's
 * state and its lock. Internal to daemon/. */
#ifndef GD_DAEMON_INT_H
#define GD_DAEMON_INT_H

#include <pthread.h>
#include <stdatomic.h>

#include "daemon.h"
#include "lab.h"
#include "store.h"

#define GD_FIT_QUEUE 64

/* A fit to run: the scan, and the model asked for ("" : the config's). */
typedef struct {
    long id;
    char model[16], hybrid[8];
} gd_fit_job;

struct gd_daemon {
    const gd_config *cfg;
    gd_lab lab;
    gd_store *store;         /* the control thread's connection (under mu) */
    pthread_mutex_t mu;
    pthread_cond_t cv;       /* signalled on every request and state change */
    gd_status st;            /* under mu */
    /* the instrument is the scan worker's while it runs; between scans the
     * monitor reads the interlock (lab_mu: whoever holds it may use the lab) */
    pthread_mutex_t lab_mu;
    pthread_t monitor;
    int closing;
    /* the scan worker */
    pthread_t scan_thread;
    int scan_alive, scan_joinable;
    long scan_id;
    int req_pause, req_resume, req_abort, req_stop;
    /* the fit worker */
    pthread_t fit_thread;
    int fit_alive, fit_joinable;
    atomic_int fit_cancel; /* raised by gd_daemon_close: the running fit stops */
    gd_fit_job fit_queue[GD_FIT_QUEUE];
    int n_fit_queue;
    long fit_running;      /* the scan the fit worker fits now (0: none) */
    /* the running estimate's worker (estimate.c): the newest request
     * (scan, its complete incidences) and its generation */
    pthread_t est_thread;
    int est_alive, est_joinable;
    long est_scan;
    int est_k;
    double est_ti[16];     /* deg */
    unsigned est_gen, est_taken;
    int est_prepare;       /* the newest request only builds the check's plan (an adaptive scan's) */
    atomic_int est_cancel; /* a newer request, the final fit or goniod's stop: the refit stops */
    /* the last estimate (under mu), the next one's warm start and the
     * scan's own fit's start; it outlives the worker's thread, which ends
     * whenever no request waits */
    struct {
        long scan;
        int have;              /* 0: none yet */
        sim_ndf_spec ndf;      /* its density (nodes too) */
        double rms;
        sim_fast_opts engine;
        fit_check_plan *check; /* the engine check's plan for scan check_scan's fit, built by the
                                * estimate's worker; the fit takes it (owned) */
        long check_scan;
        int building;          /* the worker builds one now (that scan's fit waits: it is the same work) */
        gd_estimate_point *sim; /* its simulation at its points, for the page's live curves (n_sim) */
        size_t n_sim;
    } est_last;
    int lock_fd;           /* the database's lock, held while open */
};

/* The scan worker's body (scan.c): measures d->scan_id from its last
 * stored point; ends with the scan's final state in the store. */
void *gd_scan_worker(void *arg);

/* The fit worker's body (fitjob.c): fits queued scans until none is left. */
void *gd_fit_worker(void *arg);

/* Queue scan id's fit (model and hybrid NULL or "": the config's) and
 * start the fit worker if idle (mu held). 0, or -1 when the queue is full. */
int gd_fit_enqueue(gd_daemon *d, long id, const char *model, const char *hybrid);

/* Ask for a refit of scan id on its first k incidences (deg; their
 * curves are complete), superseding the one running or waiting, and start
 * the estimate worker if idle (mu held). Never fails: a worker that
 * cannot start is logged, the scan goes on without estimates. */
void gd_estimate_request(gd_daemon *d, long id, int k, const double *ti_deg);

/* A fit of scan id's points obs[n] (warm: it started from the last
 * estimate) becomes the running estimate and the next one's start (mu
 * held; the adaptive scan's own fits show here too). Never fails. */
void gd_estimate_show(gd_daemon *d, long id, const fit_result *res, const fit_obs *obs, size_t n, int warm);

/* Ask the estimate's worker to build the engine check's plan for scan
 * id's fit from the last estimate (an adaptive scan's own fit, shown by
 * gd_estimate_show), unless the one there suits it; a refit running is
 * not disturbed (mu held). Never fails: without the plan the check builds
 * its own. */
void gd_estimate_prepare(gd_daemon *d, long id);

/* 1 while the engine check's plan for scan id's fit is being built or is
 * asked for and the worker runs: the fit waits (mu held; the worker
 * broadcasts cv after each job). Never fails. */
int gd_estimate_check_pending(const gd_daemon *d, long id);

/* No more refits of scan id: the running one stops, a waiting one is
 * dropped; so is a waiting or built check plan unless fit_follows (the
 * scan measured every point: its fit is queued or about to be) (mu held).
 * Never fails. */
void gd_estimate_stop(gd_daemon *d, long id, int fit_follows);

/* The fit's options for model and hybrid (NULL or "": the config's),
 * as the config check let them in; check_engine as the config says. */
void gd_fit_options(const gd_config *c, const char *model, const char *hybrid, fit_opts *o);

/* The scene of a request on this instrument (the fit's and the
 * estimate's). */
void gd_fit_scene(const gd_config *c, const gd_request *r, sim_scene *s);

/* The stages' latest readings into the status (no I/O). */
void gd_status_angles(gd_daemon *d);

/* Set the scan's state in the status and the store (store errors go to
 * the log; mu not held). */
void gd_scan_set_state(gd_daemon *d, gd_store *s, long id, gd_scan_state state, const char *reason);

#endif
