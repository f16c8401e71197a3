/* mock_stage_server.c - the mock stage controller (stage_peer.c, the
 * README's register map) as a stand-alone program, for the mock lab and
 * for trying a driver or an integration by hand:
 *   mock-stage-server [--port N] [--unit N] [--rtu] [--time-scale X]
 *       [--status-lag-ms N] [--travel-min STEPS] [--travel-max STEPS]
 *       [--stuck] [--drift STEPS] [--alarm CODE]
 * prints "listening on 127.0.0.1:PORT unit N" (or "rtu on /dev/pts/N unit
 * N") and serves until SIGINT or SIGTERM. Bad options: a message, exit 2. */
#include <errno.h>
#include <limits.h>
#include <stdint.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "stage_peer.h"

static mock_stage_peer peer;

static void on_signal(int sig)
{
    (void)sig;
    peer.stop = 1;
}

static const char USAGE[] = "usage: mock-stage-server [--port N] [--unit N] [--rtu] [--time-scale X]\n"
                            "       [--status-lag-ms N] [--travel-min STEPS] [--travel-max STEPS]\n"
                            "       [--stuck] [--drift STEPS] [--alarm CODE]\n";

static int missing(const char *opt, const char *s)
{
    if (s)
        return 0;
    fprintf(stderr, "mock-stage-server: %s needs a value\n", opt);
    return -1;
}

/* A whole integer in [lo, hi] (decimal or 0x hex), else a message. */
static int number(const char *opt, const char *s, long lo, long hi, long *out)
{
    char *end;
    if (missing(opt, s))
        return -1;
    errno = 0;
    long v = strtol(s, &end, 0);
    if (!*s || *end || errno || v < lo || v > hi) {
        fprintf(stderr, "mock-stage-server: %s wants an integer from %ld to %ld, not \"%s\"\n", opt, lo, hi, s);
        return -1;
    }
    *out = v;
    return 0;
}

static int real(const char *opt, const char *s, double *out)
{
    char *end;
    if (missing(opt, s))
        return -1;
    double v = strtod(s, &end);
    if (!*s || *end || !(v > 0) || v > 1e6) {
        fprintf(stderr, "mock-stage-server: %s wants a number above 0 (at most 1e6), not \"%s\"\n", opt, s);
        return -1;
    }
    *out = v;
    return 0;
}

/* One option (and its value, *i moved past it); -1 on a bad one. */
static int option(int argc, char **argv, int *i, mock_stage_faults *f, long *port, int *rtu)
{
    const char *o = argv[*i], *v = *i + 1 < argc ? argv[*i + 1] : NULL;
    long n;
    if (!strcmp(o, "--stuck") || !strcmp(o, "--rtu")) {
        *(o[2] == 's' ? &f->stuck : rtu) = 1;
        return 0;
    }
    ++*i; /* the rest take a value */
    if (!strcmp(o, "--port"))
        return number(o, v, 0, 65535, port);
    if (!strcmp(o, "--time-scale"))
        return real(o, v, &f->time_scale);
    if (!strcmp(o, "--travel-min"))
        return number(o, v, INT32_MIN, INT32_MAX, &f->travel_min);
    if (!strcmp(o, "--travel-max"))
        return number(o, v, INT32_MIN, INT32_MAX, &f->travel_max);
    if (!strcmp(o, "--drift"))
        return number(o, v, -1000000, 1000000, &f->drift_steps);
    if (!strcmp(o, "--alarm"))
        return number(o, v, 1, INT32_MAX, &f->alarm_code);
    if (!strcmp(o, "--unit") || !strcmp(o, "--status-lag-ms")) {
        int unit = o[2] == 'u';
        if (number(o, v, unit ? 1 : 0, unit ? 247 : 60000, &n))
            return -1;
        *(unit ? &f->unit : &f->status_lag_ms) = (int)n;
        return 0;
    }
    fprintf(stderr, "mock-stage-server: unknown option \"%s\"\n", o);
    return -1;
}

int main(int argc, char **argv)
{
    mock_stage_faults f = {.time_scale = 1.0};
    long port = 0;
    int rtu = 0;
    f.travel_min = -18000;
    f.travel_max = 18000;
    for (int i = 1; i < argc; i++)
        if (option(argc, argv, &i, &f, &port, &rtu)) {
            fputs(USAGE, stderr);
            return 2;
        }
    if (f.travel_min >= f.travel_max) {
        fprintf(stderr, "mock-stage-server: --travel-min (%ld) must be below --travel-max (%ld)\n", f.travel_min,
                f.travel_max);
        return 2;
    }
    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);
    if (rtu ? mock_stage_peer_start_rtu(&peer, &f) : mock_stage_peer_start_port(&peer, &f, (int)port)) {
        perror("mock-stage-server");
        return 1;
    }
    if (rtu)
        printf("rtu on %s unit %d\n", peer.slave_path, f.unit ? f.unit : 1);
    else
        printf("listening on 127.0.0.1:%d unit %d\n", peer.port, f.unit ? f.unit : 1);
    fflush(stdout);
    while (!peer.stop)
        pause();
    mock_stage_peer_stop(&peer);
    return 0;
}
