/* bench_adaptive.c - `make bench` for the adaptive grid: the fixed grid
 * against the adaptive one at equal final parameter std, on the virtual
 * lab (goniod's core in this process, every part a mock).
 *
 * Four virtual samples (gauss sigma 10, cauchy gamma 6, gauss sigma 1,
 * gauss 10 with a near-specular bump); the mock detector's readings come
 * from the simulator at x2 resolution, so the fit's own engine did not
 * make them; gauss 1's at x3, since its fit steps to x2 (the engine step,
 * fit_opts.fixed_engine). x3 and not x4: a plan of one incidence at x4
 * is 3.2 GB for gauss 1 (x3 1.4), and the mock keeps one per incidence.
 * Each sample is scanned on the standard plan (6 incidences,
 * both sides, the config's grid) with the fixed grid, then with an
 * adaptive grid whose target is the fixed grid's worst relative std, so
 * both end at equal std. Scan time is the instrument's: the [scan] cost
 * model at a lab stage's speeds (10 deg/s, 0.3 s a move, both stages at
 * once, 0.1 s a reading, averaging 10) over the points in their order
 * (a place read again: its readings only), plus, for the adaptive
 * scan, the time the stages waited for its choices: a round chosen while
 * the one before was measured (real seconds on this machine) costs only
 * what it took beyond that round's modelled time, the first one in full
 * (gd_adaptive_status idle_s).
 * The fit time after the last point is the stored fit's (its exports
 * and engine check included). */
#define _XOPEN_SOURCE 700
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "adaptive.h"
#include "benchutil.h"
#include "daemon.h"
#include "log.h"
#include "store.h"

typedef struct {
    const char *name, *ndf;
    double truth; /* its width, sigma or gamma, deg */
    int data_scale; /* the mock's engine resolution */
} sample;

static const sample samples[] = {
    {"gauss sigma 10", "gauss:sigma=10", 10, 2},
    {"cauchy gamma 6", "cauchy:gamma=6", 6, 2},
    {"gauss sigma 1", "gauss:sigma=1", 1, 3},
    {"gauss 10 + bump", "hybrid:gauss:sigma=10;0:1.2,2.5:0.6,5:0", 10, 2},
};

typedef struct {
    long points, coarse, again; /* again: readings of a place read before */
    double travel_deg, scan_min, choose_s, idle_s, fit_s;
    char model[16];
    double width, width_std, worst_rel, rms;
    int nodes;
    char reason[256];
} outcome;

static char dir[] = "/tmp/bench-adaptive-XXXXXX";
static int seed_base = 11; /* the mock detector's noise: 11 + the sample's index, or the command line's */

static void config(char *out, size_t cap, const char *db, const sample *sm, int k)
{
    snprintf(out, cap,
             "[daemon]\ndatabase = %s\nlog_level = 1\nfit_model = auto\nfit_hybrid = auto\n"
             "[http]\nport = 0\ntoken_file = %s/token\n"
             "[geometry]\ndetector_radius_mm = 2.5\ndetector_distance_mm = 286.5\ndivergence_deg = 0.1\n"
             "blind_zone_deg = 8\nreference_sample_deg = 90\n"
             "[scan]\nincidence = 0, 15, 30, 45, 60, 75\nfrom_deg = -85\nto_deg = 85\nnear_step_deg = 1\n"
             "far_step_deg = 5\nnear_width_deg = 12\naveraging = 10\nreference_averaging = 1000\n"
             "arm_speed_deg_s = 10\nsample_speed_deg_s = 10\nmove_s = 0.3\nreading_s = 0.1\n"
             "[stage.sample]\ndriver = mock\nspeed = 5000\naccel = 50000\ntime_scale = 200\nsettle_s = 0\n"
             "start_timeout_s = 0.2\n"
             "[stage.detector]\ndriver = mock\nmin_deg = -175\nmax_deg = 175\nspeed = 5000\naccel = 50000\n"
             "time_scale = 200\nsettle_s = 0\nstart_timeout_s = 0.2\n"
             "[detector]\ndriver = mock\nndf = %s\nn = 1.5\nthickness = 2\nrough = back\ndetector_deg = 0.5\n"
             "divergence_deg = 0.1\nnoise_rel = 0.005\nnoise_floor_w = 1e-11\nseed = %d\nengine_scale = %d\n"
             "[io]\ndriver = mock\n",
             db, dir, sm->ndf, seed_base + k, sm->data_scale);
}

static int die(const char *what, const char *err)
{
    fprintf(stderr, "bench_adaptive: %s: %s\n", what, err);
    exit(1);
}

/* The latest fit's model, width and rms (the store's own reading of it,
 * as the API serves it); the worst relative std as the adaptive target
 * counts it (a node's std is its multiplier's relative one). */
static void read_fit(gd_store *s, long id, outcome *o)
{
    char err[GD_ERRLEN];
    json_t *fit, *v;
    int rc = gd_store_fit_json(s, id, &fit, err, sizeof err);
    if (rc)
        die("fit", rc > 0 ? "none stored" : err);
    snprintf(o->model, sizeof o->model, "%.15s", json_string_value(json_object_get(fit, "model")));
    o->rms = json_number_value(json_object_get(fit, "rms"));
    o->worst_rel = 0;
    o->nodes = 0;
    const char *key;
    json_object_foreach(json_object_get(fit, "params"), key, v)
    {
        double val = json_number_value(json_object_get(v, "value")), sd = json_number_value(json_object_get(v, "std"));
        int node = !strncmp(key, "node@", 5);
        o->nodes += node;
        o->worst_rel = fmax(o->worst_rel, node ? sd : sd / fabs(val));
        if (!node)
            o->width = val, o->width_std = sd;
    }
    json_decref(fit);
}

static void run(const sample *sm, int k, const char *grid, outcome *o)
{
    char db[128], text[4096], err[GD_ERRLEN], req[1024];
    snprintf(db, sizeof db, "%s/s%d-%s.db", dir, k, grid[0] ? "adaptive" : "fixed");
    config(text, sizeof text, db, sm, k);
    gd_config c;
    gd_daemon *d;
    if (gd_config_load(&c, "bench.ini", text, err, sizeof err) || gd_daemon_open(&d, &c, err, sizeof err))
        die("open", err);
    snprintf(req, sizeof req,
             "{\"sample\": {\"name\": \"%s\", \"n\": 1.5, \"thickness_mm\": 2, \"rough\": \"back\"}, \"sides\": [\"T\", "
             "\"R\"]%s}",
             sm->name, grid);
    long id;
    if (gd_scan_start(d, req, &id, err, sizeof err) != GD_OK)
        die("scan", err);
    if (gd_daemon_wait_idle(d, 3600))
        die("scan", "did not end within an hour");
    gd_status st;
    gd_status_get(d, &st);
    o->choose_s = st.adaptive.choosing_s;
    o->idle_s = st.adaptive.idle_s;
    o->fit_s = st.fit_seconds;
    snprintf(o->reason, sizeof o->reason, "%s", st.adaptive.reason);
    gd_daemon_close(d, 60);
    gd_store *s;
    gd_plan p;
    gd_request r;
    if (gd_store_open(&s, db, err, sizeof err) || gd_store_plan(s, id, &p, err, sizeof err) ||
        gd_request_parse(req, &c, &r, err, sizeof err))
        die("store", err);
    o->points = (long)p.n;
    o->coarse = 0;
    o->again = 0;
    for (size_t i = 0; i < p.n; i++) {
        const gd_point *q = &p.pts[i];
        o->coarse += q->why == GD_WHY_COARSE;
        for (size_t j = 0; j < i; j++)
            if (gd_point_same_place(&p.pts[j], q)) {
                o->again++;
                break;
            }
    }
    o->travel_deg = 0;
    for (size_t i = 1; i < p.n; i++)
        o->travel_deg += fabs(p.pts[i].arm_deg - p.pts[i - 1].arm_deg) + fabs(p.pts[i].ti_deg - p.pts[i - 1].ti_deg);
    o->scan_min = gd_plan_seconds(&c, &r, p.pts, p.n) / 60 + o->idle_s / 60;
    read_fit(s, id, o);
    gd_plan_free(&p);
    gd_store_close(s);
    gd_config_free(&c);
}

/* bench_adaptive [K [SEED]]: all four samples, or the K-th only (0-3;
 * -1 all), the noise from seed SEED + K (default 11 + K). */
int main(int argc, char **argv)
{
    int only = argc > 1 ? atoi(argv[1]) : -1;
    if (argc > 2)
        seed_base = atoi(argv[2]);
    setvbuf(stdout, NULL, _IOLBF, 0); /* each sample's lines as they come */
    gd_log_level(GD_LOG_WARNING);
    if (!mkdtemp(dir))
        die("mkdtemp", "failed");
    printf("adaptive grid against the fixed grid, at equal final parameter std (the virtual lab, data at x2, gauss 1's at x3)\n");
    printf("%-16s %-8s %6s %9s %9s %8s %6s %7s  %-8s %-22s %8s %6s\n", "sample", "grid", "points", "travel",
           "scan min", "choose s", "idle s", "fit s", "model", "width +- std", "err/std", "rms");
    int ok_points = 1, ok_time = 1, ok_bias = 1;
    for (int k = 0; k < (int)(sizeof samples / sizeof samples[0]); k++) {
        const sample *sm = &samples[k];
        if (only >= 0 && k != only)
            continue;
        outcome fx, ad;
        run(sm, k, "", &fx);
        char grid[160];
        snprintf(grid, sizeof grid, ", \"grid\": {\"mode\": \"adaptive\", \"target_rel_std\": %.6g, \"max_points\": 1000, "
                 "\"max_minutes\": 600}", fx.worst_rel);
        run(sm, k, grid, &ad);
        const outcome *o[2] = {&fx, &ad};
        for (int g = 0; g < 2; g++) {
            char w[64];
            snprintf(w, sizeof w, "%.5f +- %.2g%s", o[g]->width, o[g]->width_std, o[g]->nodes ? " +nodes" : "");
            printf("%-16s %-8s %6ld %9.0f %9.2f %8.2f %6.2f %7.2f  %-8s %-22s %+8.2f %6.3g\n", g ? "" : sm->name,
                   g ? "adaptive" : "fixed", o[g]->points, o[g]->travel_deg, o[g]->scan_min, o[g]->choose_s,
                   o[g]->idle_s, o[g]->fit_s, o[g]->model, w, (o[g]->width - sm->truth) / o[g]->width_std,
                   o[g]->rms);
        }
        double pr = (double)fx.points / (double)ad.points, tr = 1 - ad.scan_min / fx.scan_min;
        printf("%-16s ratios: %.2fx fewer points, %.0f %% less scan time; worst rel std %.3g (fixed) %.3g "
               "(adaptive); coarse pass %ld points, %ld readings of a place read before; %s\n",
               "", pr, 100 * tr, fx.worst_rel, ad.worst_rel, ad.coarse, ad.again, ad.reason);
        ok_points &= pr >= 2;
        ok_time &= tr >= 0.4;
        ok_bias &= fabs(ad.width - sm->truth) <= 2 * ad.width_std;
    }
    printf("goal: >= 2x fewer points %s, >= 40 %% less scan time %s, adaptive width within 2 std of the truth %s\n",
           ok_points ? "met" : "NOT met", ok_time ? "met" : "NOT met", ok_bias ? "met" : "NOT met");
    char cmd[96];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    if (system(cmd))
        fprintf(stderr, "bench_adaptive: could not remove %s\n", dir);
    return 0;
}
