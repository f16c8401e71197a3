/* stage_peer.h - a mock stage controller speaking Modbus TCP with the
 * default register map of drivers/stage_modbus.c and motion timing (speed
 * in steps per second, scaled by time_scale so tests run fast), so that the
 * real Modbus driver is tested over a real socket. Runs in its own thread;
 * one client at a time. Faults are chosen at start. */
#ifndef MOCK_STAGE_PEER_H
#define MOCK_STAGE_PEER_H

#include <pthread.h>

typedef struct {
    double time_scale;   /* simulated seconds per real second (default 1) */
    int stuck;           /* motion never progresses: busy forever */
    long drift_steps;    /* feedback ends this far from the target */
    int drop_after;      /* close the connection after this many requests (0: never) */
    int delay_ms;        /* reply this late (above the driver's timeout: retries) */
    int delay_count;     /* ... for this many requests, then on time */
    long alarm_code;     /* a move raises this alarm (0: none) */
} mock_stage_faults;

typedef struct {
    int port;            /* the TCP port it listens on (127.0.0.1) */
    int listen_fd;
    volatile int stop;
    mock_stage_faults f;
    pthread_t thread;
    int requests;        /* served so far */
    int rtu;             /* serving RTU on a pseudo-terminal */
    char slave_path[64]; /* RTU: the device the driver opens */
} mock_stage_peer;

/* Listen on an ephemeral port and serve in a thread. 0 or -1. */
int mock_stage_peer_start(mock_stage_peer *p, const mock_stage_faults *f);
void mock_stage_peer_stop(mock_stage_peer *p);

/* The same controller as Modbus RTU (slave 1) on a pseudo-terminal pair:
 * the driver opens p->slave_path. 0 or -1. */
int mock_stage_peer_start_rtu(mock_stage_peer *p, const mock_stage_faults *f);

/* Serve on the calling thread until p->stop (the stand-alone server). */
void *mock_stage_peer_serve(void *p);

#endif
