/* stage_peer.h - a mock stage controller that follows the README's
 * register map ("Modbus stage" and "The controller's behaviour"), speaking
 * Modbus TCP (127.0.0.1) or RTU (a pseudo-terminal pair), so that the real
 * Modbus driver is tested over a real link. The controller itself is
 * stage_ctl.c; this is its transport. Runs in its own thread; one TCP
 * client at a time; the controller's state outlives a connection. Options
 * and faults are chosen at start; a zeroed struct is the documented
 * default controller. */
#ifndef MOCK_STAGE_PEER_H
#define MOCK_STAGE_PEER_H

#include <pthread.h>

typedef struct {
    double time_scale;   /* simulated seconds per real second (<= 0: 1) */
    int stuck;           /* positioning never progresses: busy forever (a stop ends it) */
    long drift_steps;    /* a positioning or homing ends this far from its target */
    int drop_after;      /* close the connection after this many requests (0: never) */
    int delay_ms;        /* reply this late (above the driver's timeout: retries) */
    int delay_count;     /* ... for this many requests, then on time */
    long alarm_code;     /* a positioning start raises this alarm instead (0: none) */
    int status_lag_ms;   /* status and alarm code show the state this long ago (real ms) */
    int unit;            /* the unit id it answers (0: 1) */
    long travel_min;     /* travel in steps; a target outside raises alarm 0x67 */
    long travel_max;     /* (both 0: -18000 .. 18000) */
} mock_stage_faults;

typedef struct {
    int port;            /* the TCP port it listens on (127.0.0.1) */
    int listen_fd;
    volatile int stop;
    mock_stage_faults f;
    pthread_t thread;
    volatile int requests; /* served so far (other units' requests on RTU are not seen) */
    int rtu;             /* serving RTU on a pseudo-terminal */
    char slave_path[64]; /* RTU: the device the driver opens */
} mock_stage_peer;

/* Listen on an ephemeral port of 127.0.0.1 and serve in a thread. 0, or -1
 * with errno (socket, bind, thread). */
int mock_stage_peer_start(mock_stage_peer *p, const mock_stage_faults *f);

/* The same on a given port (0: ephemeral); p->port says which. 0 or -1. */
int mock_stage_peer_start_port(mock_stage_peer *p, const mock_stage_faults *f, int port);

/* Stop the thread and close the listening socket or the pty. */
void mock_stage_peer_stop(mock_stage_peer *p);

/* The same controller as Modbus RTU (unit f->unit, default 1) on a
 * pseudo-terminal pair: the driver opens p->slave_path. 0 or -1. */
int mock_stage_peer_start_rtu(mock_stage_peer *p, const mock_stage_faults *f);

/* Serve TCP on the calling thread until p->stop (the thread's body). */
void *mock_stage_peer_serve(void *p);

#endif
