/* fuzz_http.c - goniod's HTTP endpoint as a client on the network sees it:
 * the input is sent as raw bytes on a loopback connection to a server on
 * the built-in mock lab (libmicrohttpd parses, web/ routes; the token is
 * known, so seeded control requests reach the request parser and may even
 * start mock scans, which then run beside the fuzzing). Whatever comes in,
 * the server must answer or close, and keep accepting connections. */
#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <stdio.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <time.h>
#include <unistd.h>

#include "config.h"
#include "daemon.h"
#include "fuzz.h"
#include "http.h"

#define TOKEN "f0f0f0f0f0f0f0f0f0f0f0f0f0f0f0f0f0f0f0f0f0f0f0f0f0f0f0f0f0f0f0f0" /* the seeds' bearer */

static gd_config cfg;
static gd_daemon *daemon_;
static gd_http *http;
static int port;
static char dir[] = "/tmp/goniolab-fuzz-XXXXXX";

/* At exit the scratch directory goes; the server threads may still run
 * (libFuzzer exits without a stop), so the files are only unlinked. */
static void remove_scratch(void)
{
    static const char *const names[] = {"fuzz.db", "fuzz.db-wal", "fuzz.db-shm", "token"};
    char path[128];
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) {
        snprintf(path, sizeof path, "%s/%s", dir, names[i]);
        unlink(path);
    }
    rmdir(dir);
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc, (void)argv;
    char text[2048], path[128], err[GD_ERRLEN];
    if (!mkdtemp(dir))
        abort();
    atexit(remove_scratch);
    snprintf(path, sizeof path, "%s/token", dir);
    FILE *f = fopen(path, "w");
    if (!f || fputs(TOKEN "\n", f) < 0 || fclose(f) || chmod(path, 0600))
        abort();
    snprintf(text, sizeof text,
             "[daemon]\ndatabase = %s/fuzz.db\nlog_level = 0\nfit_model = off\n"
             "[http]\naddress = 127.0.0.1\nport = 0\ntoken_file = %s\n"
             "[stage.sample]\ndriver = mock\nspeed = 5000\naccel = 50000\ntime_scale = 100\nsettle_s = 0\n"
             "[stage.detector]\ndriver = mock\nmin_deg = -175\nmax_deg = 175\nspeed = 5000\naccel = 50000\n"
             "time_scale = 100\nsettle_s = 0\n"
             "[detector]\ndriver = mock\n[io]\ndriver = mock\n",
             dir, path);
    if (gd_config_load(&cfg, "fuzz.ini", text, err, sizeof err) || gd_daemon_open(&daemon_, &cfg, err, sizeof err) ||
        gd_http_start(&http, daemon_, &cfg, err, sizeof err)) {
        fprintf(stderr, "fuzz_http: %s\n", err);
        abort();
    }
    port = gd_http_port(http);
    return 0;
}

/* A connection to the server. The client ends its request first (its
 * FIN), so each connection leaves a TIME_WAIT here: should 20000 of them
 * in seconds run the loopback short of ports, wait for it (a new socket
 * each try: a failed connect leaves one unspecified), and try again when
 * a signal interrupted the connect (EINTR, seen once in make test:
 * libFuzzer's timeout timer, say). A refusal is the server's failure. */
static int connect_server(void)
{
    struct sockaddr_in a = {.sin_family = AF_INET, .sin_port = htons((uint16_t)port)};
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    for (int tries = 0;; tries++) {
        int s = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
        if (s < 0)
            return -1;
        if (!connect(s, (struct sockaddr *)&a, sizeof a))
            return s;
        int e = errno;
        close(s);
        if ((e != EADDRNOTAVAIL && e != EINTR) || tries == 100) {
            fprintf(stderr, "fuzz_http: ERROR: connect to the server: %s\n", strerror(e));
            abort();
        }
        nanosleep(&(struct timespec){0, 50000000}, NULL);
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    int s = connect_server();
    if (s < 0)
        return 0;
    struct timeval tv = {5, 0};
    setsockopt(s, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    for (size_t at = 0; at < size;) {
        ssize_t n = send(s, data + at, size - at, MSG_NOSIGNAL);
        if (n <= 0)
            break; /* the server may close on garbage before reading it all */
        at += (size_t)n;
    }
    shutdown(s, SHUT_WR);
    char buf[4096];
    while (recv(s, buf, sizeof buf, 0) > 0)
        ;
    close(s);
    return 0;
}
