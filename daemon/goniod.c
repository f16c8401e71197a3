/* goniod.c - the daemon's program: options, configuration (exit 2 on any
 * error, before the instrument is touched), the core, signals, readiness.
 *
 * SIGTERM and SIGINT are blocked in every thread and taken by the main
 * thread with sigtimedwait, so shutdown runs in ordinary code: the scan
 * closes the shutter, stops the stages, keeps its points and becomes
 * interrupted; the store is closed. */
#include <errno.h>
#include <gsl/gsl_errno.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "config.h"
#include "daemon.h"
#include "http.h"
#include "log.h"
#include "notify.h"

static const char usage[] =
    "usage: goniod [-c FILE.ini] [--state-dir DIR] [--scan REQUEST.json | --resume ID] [--exit-when-idle]\n"
    "              [--check]\n"
    "  -c FILE.ini        configuration (default: the built-in mock lab)\n"
    "  --state-dir DIR    where relative paths (database, token) live (default $STATE_DIRECTORY or .)\n"
    "  --scan FILE.json   start this scan request at once\n"
    "  --resume ID        resume interrupted (or failed) scan ID at once\n"
    "  --exit-when-idle   exit once no scan runs and no fit is left (for demos and tests); the exit\n"
    "                     status is 1 when the scan started or resumed did not end done with a fit\n"
    "  --http-port N      serve on port N instead of the config's (0: any free port)\n"
    "  --port-file FILE   write the HTTP port bound there (useful with port 0)\n"
    "  --check            check the configuration and exit (0 good, 2 bad)\n";

typedef struct {
    const char *config, *state_dir, *scan, *port_file;
    long resume;
    int exit_when_idle, check, http_port; /* http_port -1: the config's */
} options;

static int parse_args(int argc, char **argv, options *o)
{
    memset(o, 0, sizeof *o);
    o->http_port = -1;
    o->state_dir = getenv("STATE_DIRECTORY");
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        int more = i + 1 < argc;
        if (!strcmp(a, "-c") && more)
            o->config = argv[++i];
        else if (!strcmp(a, "--state-dir") && more)
            o->state_dir = argv[++i];
        else if (!strcmp(a, "--http-port") && more) {
            char *end;
            long p = strtol(argv[++i], &end, 10);
            if (*end || p < 0 || p > 65535) {
                fprintf(stderr, "goniod: --http-port needs a port in [0, 65535], not '%s'\n", argv[i]);
                return -1;
            }
            o->http_port = (int)p;
        } else if (!strcmp(a, "--port-file") && more)
            o->port_file = argv[++i];
        else if (!strcmp(a, "--scan") && more)
            o->scan = argv[++i];
        else if (!strcmp(a, "--resume") && more) {
            char *end;
            o->resume = strtol(argv[++i], &end, 10);
            if (*end || o->resume <= 0) {
                fprintf(stderr, "goniod: --resume needs a scan id, not '%s'\n", argv[i]);
                return -1;
            }
        } else if (!strcmp(a, "--exit-when-idle"))
            o->exit_when_idle = 1;
        else if (!strcmp(a, "--check"))
            o->check = 1;
        else if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
            fputs(usage, stdout);
            exit(0);
        } else {
            fprintf(stderr, "goniod: unknown or incomplete option '%s'\n%s", a, usage);
            return -1;
        }
    }
    if (o->scan && o->resume) {
        fprintf(stderr, "goniod: --scan and --resume together: one scan at a time\n");
        return -1;
    }
    return 0;
}

/* What the start would refuse about its files, found before: the database
 * and the token file are not directories, the token file (if it exists)
 * is usable and private. Relative paths are the state directory's (the
 * caller is in it, or it does not exist yet and nothing is there). */
static int check_files(const gd_config *c, char *err, size_t errlen)
{
    struct stat st;
    if (stat(c->database, &st) == 0 && S_ISDIR(st.st_mode)) {
        snprintf(err, errlen, "%.200s: [daemon] database = %.250s is a directory", c->path, c->database);
        return -1;
    }
    char inner[GD_ERRLEN];
    if (gd_token_check(c->token_file, inner, sizeof inner)) {
        snprintf(err, errlen, "%.200s: [http] %.300s", c->path, inner);
        return -1;
    }
    return 0;
}

/* The bound port, written whole (to a temporary name, then renamed) so a
 * reader never sees half a number. */
static int write_port(const char *path, int port, char *err, size_t errlen)
{
    char tmp[GD_PATH + 8];
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    FILE *f = fopen(tmp, "w");
    if (!f || fprintf(f, "%d\n", port) < 0 || fclose(f) || rename(tmp, path)) {
        snprintf(err, errlen, "--port-file %s: %s", path, strerror(errno));
        return -1;
    }
    return 0;
}

static char *slurp(const char *path, char *err, size_t errlen)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        snprintf(err, errlen, "%s: %s", path, strerror(errno));
        return NULL;
    }
    size_t cap = 4096, n = 0;
    char *s = malloc(cap);
    while (s) {
        size_t got = fread(s + n, 1, cap - n - 1, f);
        n += got;
        if (got == 0)
            break;
        if (n + 1 == cap) {
            char *t = realloc(s, cap *= 2);
            if (!t)
                free(s);
            s = t;
        }
    }
    fclose(f);
    if (!s)
        snprintf(err, errlen, "out of memory");
    else
        s[n] = '\0';
    return s;
}

static void status_line(gd_daemon *d, char *out, size_t cap)
{
    gd_status s;
    gd_status_get(d, &s);
    if (s.scan_id)
        snprintf(out, cap, "STATUS=scan %ld %s, %ld of %ld points; fit %s", s.scan_id,
                 gd_scan_state_name(s.scan_state), s.done, s.total, gd_fit_state_name(s.fit_state));
    else
        snprintf(out, cap, "STATUS=idle");
}

/* Wait for a signal (0) or idleness with --exit-when-idle (1). */
static int run(gd_daemon *d, const options *o)
{
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGTERM);
    sigaddset(&set, SIGINT);
    char line[256], last[256] = "";
    for (;;) {
        struct timespec t = {0, 500000000};
        int sig = sigtimedwait(&set, NULL, &t);
        if (sig == SIGTERM || sig == SIGINT) {
            gd_log(GD_LOG_INFO, "signal %d: stopping", sig);
            return 0;
        }
        status_line(d, line, sizeof line);
        if (strcmp(line, last)) {
            gd_notify(line);
            gd_log(GD_LOG_DEBUG, "%s", line + 7);
            snprintf(last, sizeof last, "%s", line);
        }
        if (o->exit_when_idle && gd_daemon_wait_idle(d, 0) == 0)
            return 1;
    }
}

/* --scan: start the request; *ran is its id. 0 or 1. */
static int start_scan(gd_daemon *d, const char *request, const char *file, long *ran)
{
    char err[GD_ERRLEN];
    if (gd_scan_start(d, request, ran, err, sizeof err)) {
        gd_log(GD_LOG_ERROR, "--scan %s: %s", file, err);
        return 1;
    }
    gd_log(GD_LOG_INFO, "scan %ld started", *ran);
    return 0;
}

/* --resume: an interrupted or failed scan resumes; one left fitting is
 * fitted already (queued at the start), a done one needs nothing: both
 * said, neither an error. 0 or 1. */
static int resume_scan(gd_daemon *d, long id, long *ran)
{
    char err[GD_ERRLEN];
    gd_scan_state state;
    if (gd_scan_get_state(d, id, &state, err, sizeof err)) {
        gd_log(GD_LOG_ERROR, "--resume %ld: %s", id, err);
        return 1;
    }
    *ran = id;
    if (state == GD_SCAN_FITTING) {
        gd_log(GD_LOG_INFO, "--resume %ld: its points are all measured; its fit runs again: no resume needed", id);
        return 0;
    }
    if (state == GD_SCAN_DONE) {
        gd_log(GD_LOG_INFO, "--resume %ld: the scan is done: no resume needed", id);
        return 0;
    }
    if (gd_scan_resume(d, id, err, sizeof err)) {
        gd_log(GD_LOG_ERROR, "--resume %ld: %s", id, err);
        return 1;
    }
    return 0;
}

/* With --exit-when-idle: 0 when the scan goniod ran ended done with a
 * fit that did not fail, else 1 (said in the log). */
static int outcome(gd_daemon *d, long id)
{
    char err[GD_ERRLEN];
    gd_scan_state state;
    gd_status s;
    gd_status_get(d, &s);
    if (gd_scan_get_state(d, id, &state, err, sizeof err)) {
        gd_log(GD_LOG_ERROR, "scan %ld: %s", id, err);
        return 1;
    }
    if (state != GD_SCAN_DONE) {
        gd_log(GD_LOG_ERROR, "scan %ld ended %s: exit status 1", id, gd_scan_state_name(state));
        return 1;
    }
    if (s.fit_scan_id == id && s.fit_state == GD_FIT_FAILED) {
        gd_log(GD_LOG_ERROR, "scan %ld is done but its fit failed: exit status 1", id);
        return 1;
    }
    return 0;
}

/* What goniod holds while it runs, released by one clean-up path. */
typedef struct {
    options o;
    gd_config cfg;
    int have_cfg;
    char *request;      /* --scan's file */
    gd_daemon *d;
    gd_http *http;
    char port_file[GD_PATH * 2];
    char err[GD_ERRLEN];
} goniod;

/* The configuration (or the built-in mock lab's) and --scan's request. 0
 * or 2. */
static int load(goniod *g)
{
    const options *o = &g->o;
    if (gd_config_load(&g->cfg, o->config ? o->config : "(built-in mock lab)", o->config ? NULL : gd_mocklab_ini,
                       g->err, sizeof g->err)) {
        fprintf(stderr, "goniod: %s\n", g->err);
        return 2;
    }
    g->have_cfg = 1;
    if (o->scan && !(g->request = slurp(o->scan, g->err, sizeof g->err))) {
        fprintf(stderr, "goniod: --scan %s\n", g->err);
        return 2;
    }
    return 0;
}

/* --check: the start's checks of its files, in the state directory if it
 * exists (the start would create it, and then the files). 0 or 2. */
static int check(goniod *g)
{
    const char *dir = g->o.state_dir;
    if ((!dir || chdir(dir) == 0) && check_files(&g->cfg, g->err, sizeof g->err)) {
        fprintf(stderr, "goniod: %s\n", g->err);
        return 2;
    }
    printf("%s: configuration good\n", g->cfg.path);
    return 0;
}

/* Into the state directory (made if missing), with --port-file named
 * before the move; then its files checked. 0, 1 (the directory) or 2 (a
 * file the config names). */
static int enter_state_dir(goniod *g)
{
    const char *dir = g->o.state_dir;
    if (dir && mkdir(dir, 0750) && errno != EEXIST) {
        fprintf(stderr, "goniod: state directory %s: %s\n", dir, strerror(errno));
        return 1;
    }
    char cwd[GD_PATH];
    if (g->o.port_file && g->o.port_file[0] != '/' && getcwd(cwd, sizeof cwd)) {
        snprintf(g->port_file, sizeof g->port_file, "%s/%s", cwd, g->o.port_file);
        g->o.port_file = g->port_file;
    }
    if (dir && chdir(dir)) {
        fprintf(stderr, "goniod: state directory %s: %s\n", dir, strerror(errno));
        return 1;
    }
    if (check_files(&g->cfg, g->err, sizeof g->err)) {
        fprintf(stderr, "goniod: %s\n", g->err);
        return 2;
    }
    return 0;
}

/* Before any thread: SIGTERM and SIGINT go to sigtimedwait only. */
static void block_signals(void)
{
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGTERM);
    sigaddset(&set, SIGINT);
    pthread_sigmask(SIG_BLOCK, &set, NULL);
    signal(SIGPIPE, SIG_IGN);
}

/* The core, then the HTTP server and --port-file. 0 or 1 (logged). */
static int start(goniod *g)
{
    if (gd_daemon_open(&g->d, &g->cfg, g->err, sizeof g->err) ||
        gd_http_start(&g->http, g->d, &g->cfg, g->err, sizeof g->err) ||
        (g->o.port_file && write_port(g->o.port_file, gd_http_port(g->http), g->err, sizeof g->err))) {
        gd_log(GD_LOG_ERROR, "%s", g->err);
        return 1;
    }
    gd_log(GD_LOG_INFO, "goniod ready: %s, database %s, serving http://%s:%d/", g->cfg.path, g->cfg.database,
           g->cfg.http_address, gd_http_port(g->http));
    gd_notify("READY=1");
    return 0;
}

/* --scan or --resume, then serve until a signal (or idleness with
 * --exit-when-idle). The exit status. */
static int serve(goniod *g)
{
    long ran = 0;
    int rc = g->request  ? start_scan(g->d, g->request, g->o.scan, &ran)
             : g->o.resume ? resume_scan(g->d, g->o.resume, &ran)
                           : 0;
    if (rc == 0 && run(g->d, &g->o) && ran)
        rc = outcome(g->d, ran);
    return rc;
}

/* The one way out: the server first (no request may reach a daemon on its
 * way out), the core, then what was loaded. Returns rc. */
static int stop(goniod *g, int rc)
{
    if (g->http) {
        gd_notify("STOPPING=1");
        gd_http_stop(g->http);
    }
    if (g->d) {
        if (gd_daemon_close(g->d, 30)) {
            fflush(NULL);
            _exit(rc); /* the fit thread still reads the config: do not free it under it */
        }
        gd_log(GD_LOG_INFO, "goniod stopped");
    }
    free(g->request);
    if (g->have_cfg)
        gd_config_free(&g->cfg);
    return rc;
}

int main(int argc, char **argv)
{
    static goniod g; /* its buffers are large for a stack */
    /* The process's choice, not a library's: GSL reports its errors as
     * status codes instead of aborting. sim/ and fit/ never reach GSL's
     * error paths except when GSL itself runs out of memory, and then the
     * fit fails with a message rather than killing the daemon. */
    gsl_set_error_handler_off();
    if (parse_args(argc, argv, &g.o))
        return 2;
    int rc = load(&g);
    if (rc || g.o.check)
        return stop(&g, rc ? rc : check(&g));
    gd_log_level(g.cfg.log_level);
    if (!g.o.config)
        gd_log(GD_LOG_INFO, "no -c: the built-in mock lab (daemon/mocklab.ini), every part a mock driver");
    if (g.o.http_port >= 0)
        g.cfg.http_port = g.o.http_port;
    if ((rc = enter_state_dir(&g)))
        return stop(&g, rc);
    block_signals();
    if ((rc = start(&g)))
        return stop(&g, rc);
    return stop(&g, serve(&g));
}
