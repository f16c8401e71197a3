/* mock_stage_server.c - the mock stage controller as a stand-alone Modbus
 * TCP server, for the mock lab and for trying the driver by hand:
 *   mock-stage-server [--time-scale X] [--stuck] [--drift STEPS]
 * prints "listening on 127.0.0.1:PORT" and serves until killed. */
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

int main(int argc, char **argv)
{
    mock_stage_faults f = {.time_scale = 1.0};
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--time-scale") && i + 1 < argc)
            f.time_scale = atof(argv[++i]);
        else if (!strcmp(argv[i], "--drift") && i + 1 < argc)
            f.drift_steps = atol(argv[++i]);
        else if (!strcmp(argv[i], "--stuck"))
            f.stuck = 1;
        else {
            fprintf(stderr, "usage: mock-stage-server [--time-scale X] [--stuck] [--drift STEPS]\n");
            return 2;
        }
    }
    if (!(f.time_scale > 0)) {
        fprintf(stderr, "mock-stage-server: --time-scale must be > 0\n");
        return 2;
    }
    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);
    if (mock_stage_peer_start(&peer, &f)) {
        perror("mock-stage-server");
        return 1;
    }
    printf("listening on 127.0.0.1:%d\n", peer.port);
    fflush(stdout);
    while (!peer.stop)
        pause();
    mock_stage_peer_stop(&peer);
    return 0;
}
