/* metrics.c - GET /metrics in the Prometheus text exposition format
 * (version 0.0.4): HELP and TYPE for each family, then its samples. The
 * scan state is one gauge per state (1 for the current one). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "web_int.h"

static void family(FILE *f, const char *name, const char *type, const char *help)
{
    fprintf(f, "# HELP %s %s\n# TYPE %s %s\n", name, help, name, type);
}

/* A family with one unlabelled sample. */
static void scalar(FILE *f, const char *name, const char *type, const char *help, double v)
{
    family(f, name, type, help);
    fprintf(f, "%s %.10g\n", name, v);
}

void gd_metrics(gd_http *h, gd_reply *r)
{
    static const char *const kinds[GD_ERR_KINDS] = {"stage", "detector", "io", "store"};
    gd_status s;
    gd_status_get(h->d, &s);
    char *buf = NULL;
    size_t cap = 0;
    FILE *f = open_memstream(&buf, &cap);
    if (!f) {
        gd_reply_error(r, 500, "out of memory");
        return;
    }
    scalar(f, "goniolab_up", "gauge", "1 while goniod serves", 1);
    scalar(f, "goniolab_uptime_seconds", "gauge", "Seconds since goniod started", drv_now() - s.started_at);
    family(f, "goniolab_scan_state", "gauge", "The current scan's state (1 for the state it is in)");
    for (int i = 0; i < GD_SCAN_STATES; i++)
        fprintf(f, "goniolab_scan_state{state=\"%s\"} %d\n", gd_scan_state_name((gd_scan_state)i),
                s.scan_state == (gd_scan_state)i);
    scalar(f, "goniolab_scan_id", "gauge", "Id of the current (or last) scan, 0 before the first", (double)s.scan_id);
    scalar(f, "goniolab_scan_points_done", "gauge", "Points of the current scan measured so far", (double)s.done);
    scalar(f, "goniolab_scan_points_planned", "gauge", "Points the current scan plans", (double)s.total);
    scalar(f, "goniolab_scan_progress_ratio", "gauge", "Points done over points planned",
           s.total > 0 ? (double)s.done / (double)s.total : 0.0);
    scalar(f, "goniolab_points_measured_total", "counter", "Points measured since goniod started",
           (double)s.points_total);
    scalar(f, "goniolab_interlock_closed", "gauge", "1 while the door interlock reads closed", s.interlock_closed);
    scalar(f, "goniolab_fit_rms", "gauge",
           "RMS of the normalised residuals of the latest fit (at its latest iteration while it runs)", s.fit_rms);
    scalar(f, "goniolab_fit_duration_seconds", "gauge", "Duration of the latest fit", s.fit_seconds);
    scalar(f, "goniolab_fit_iterations", "gauge", "Least-squares iterations of the latest fit", s.fit_iterations);
    scalar(f, "goniolab_fit_evaluations", "gauge", "Model evaluations of the latest fit", s.fit_evaluations);
    const gd_estimate *e = &s.est;
    int est = e->scan_id && e->scan_id == s.scan_id && e->model[0];
    scalar(f, "goniolab_estimate_curves", "gauge",
           "Curves the current scan's running estimate was fitted on (0: none yet)", est ? e->curves : 0);
    scalar(f, "goniolab_estimate_rms", "gauge", "RMS of the normalised residuals of the running estimate",
           est ? e->rms : 0.0);
    scalar(f, "goniolab_estimate_superseded", "gauge",
           "Refits of the current scan's running estimate cancelled by a newer curve or the final fit",
           (double)(e->scan_id == s.scan_id ? e->superseded : 0));
    family(f, "goniolab_estimate_param", "gauge", "The running estimate's parameters (deg for angles)");
    for (int i = 0; est && i < e->n_params; i++)
        fprintf(f, "goniolab_estimate_param{model=\"%s\",name=\"%s\"} %.10g\n", e->model, e->params[i].name,
                e->params[i].value);
    const gd_adaptive_status *a = &s.adaptive;
    int ad = a->scan_id && a->scan_id == s.scan_id;
    scalar(f, "goniolab_adaptive_rounds", "gauge", "Rounds the current adaptive scan chose after its coarse pass",
           ad ? a->rounds : 0);
    scalar(f, "goniolab_adaptive_worst_rel_std", "gauge",
           "The largest relative std of the current adaptive scan's fitted parameters (0: none yet)",
           ad && isfinite(a->worst_rel_std) ? a->worst_rel_std : 0.0);
    scalar(f, "goniolab_adaptive_stopped", "gauge", "1 once the current adaptive scan needs no more points",
           ad && a->stopped);
    scalar(f, "goniolab_adaptive_fallback", "gauge",
           "1 when the current adaptive scan fell back to the fixed grid (its model did not describe the data)",
           ad && a->fallback);
    family(f, "goniolab_driver_errors_total", "counter", "Errors that ended a scan, by the part that failed");
    for (int k = 0; k < GD_ERR_KINDS; k++)
        fprintf(f, "goniolab_driver_errors_total{kind=\"%s\"} %ld\n", kinds[k], s.driver_errors[k]);
    family(f, "goniolab_driver_retries_total", "counter",
           "Link faults (timeout, CRC error, dropped connection, unplug) a driver retried, by part");
    for (int k = 0; k < GD_ERR_STORE; k++)
        fprintf(f, "goniolab_driver_retries_total{kind=\"%s\"} %ld\n", kinds[k], s.driver_retries[k]);
    family(f, "goniolab_http_requests_total", "counter",
           "HTTP responses sent, by status code (libmicrohttpd's own refusals included)");
    for (int code = 100; code < 600; code++) {
        long n = atomic_load(&h->by_code[code]);
        if (n)
            fprintf(f, "goniolab_http_requests_total{code=\"%d\"} %ld\n", code, n);
    }
    family(f, "goniolab_http_connections_dropped_total", "counter",
           "Connections closed without an answer: over the connection limits, or no whole request in time");
    fprintf(f, "goniolab_http_connections_dropped_total{reason=\"limit\"} %ld\n", atomic_load(&h->dropped_limit));
    fprintf(f, "goniolab_http_connections_dropped_total{reason=\"request_timeout\"} %ld\n",
            atomic_load(&h->dropped_timeout));
    if (fclose(f)) {
        free(buf);
        gd_reply_error(r, 500, "out of memory");
        return;
    }
    gd_reply_bytes(r, 200, "text/plain; version=0.0.4; charset=utf-8", buf, strlen(buf));
}
