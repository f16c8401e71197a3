/* mock_detector.c - the mock power meter: the simulator's plate times the
 * instrument's throughput, dark, noise, ranges, faults. */
#include "mock_detector.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define DEG (M_PI / 180.0)
#define RANGE_MIN 1e-9
#define RANGE_MAX 1e-2

static double normal(unsigned long long *x)
{
    double u[2];
    for (int k = 0; k < 2; k++) {
        *x ^= *x << 13;
        *x ^= *x >> 7;
        *x ^= *x << 17;
        u[k] = ((*x >> 11) + 0.5) * (1.0 / 9007199254740992.0);
    }
    return sqrt(-2.0 * log(u[0])) * cos(2.0 * M_PI * u[1]);
}

static int fault(mock_detector *m, char *err, size_t errlen)
{
    if (m->unplug_after > 0 && m->reads >= m->unplug_after) {
        snprintf(err, errlen, "mock detector: device unplugged");
        return -1;
    }
    return 0;
}

/* The kept plan of incidence ti (built on first use: points at +-89.9
 * deg on both sides, so that its air grid serves every angle; the sample
 * is fixed at open); NULL with a message. */
static const sim_plan *plan_for(mock_detector *m, double ti, char *err, size_t errlen)
{
    for (int k = 0; k < m->n_plans; k++)
        if (m->plan_ti[k] == ti)
            return m->plan[k];
    if (m->n_plans == MOCK_PLANS) { /* more incidences than a request has: start again */
        for (int k = 0; k < m->n_plans; k++)
            sim_plan_free(m->plan[k]);
        m->n_plans = 0;
    }
    sim_point edge[4];
    for (int k = 0; k < 4; k++)
        edge[k] = (sim_point){(sim_side)(k / 2), ti, (k % 2 ? 89.9 : -89.9) * DEG, 0.0};
    sim_fast_opts o = {0};
    o.scale = m->engine_scale; /* above 1: readings a fit at the default resolution did not make */
    sim_plan *p;
    if (sim_plan_new(&m->sample, edge, 4, &o, &p, err, errlen))
        return NULL;
    m->plan[m->n_plans] = p;
    m->plan_ti[m->n_plans++] = ti;
    return p;
}

static double expected(mock_detector *m, sim_point p, char *err, size_t errlen, int *rc)
{
    sim_plan *at = NULL;
    double bsdf = 0.0;
    const sim_plan *base = plan_for(m, p.theta_i, err, errlen);
    *rc = !base || sim_plan_points(base, &p, 1, &at, err, errlen) ||
                  sim_plan_eval(at, &m->sample.ndf, &bsdf, NULL, err, errlen)
              ? -1
              : 0;
    sim_plan_free(at);
    if (*rc)
        return 0.0;
    double omega = 2.0 * M_PI * (1.0 - cos(m->sample.detector));
    return m->beam_w * bsdf * cos(p.theta_s) * omega;
}

/* The power reaching the detector where the mock lab's stages put it. */
static double followed(mock_detector *m, char *err, size_t errlen, int *rc)
{
    double ti, a;
    int beam;
    *rc = m->geometry(m->geometry_ctx, &ti, &a, &beam, err, errlen);
    if (*rc || !beam)
        return 0.0;
    if (fabs(ti - m->clear_deg) < 0.05) /* the reference: the beam itself */
        return fabs(a) <= m->sample.detector / DEG ? m->beam_w : 0.0;
    sim_point p = {SIM_SIDE_T, fabs(ti) * DEG, (ti - a) * DEG, 0};
    if (fabs(ti - a) >= 90) {
        double ts = a - ti + 180;
        while (ts > 180)
            ts -= 360;
        while (ts <= -180)
            ts += 360;
        p = (sim_point){SIM_SIDE_R, fabs(ti) * DEG, ts * DEG, 0};
    }
    if (fabs(p.theta_s) >= 89.9 * DEG || p.theta_i >= 89.9 * DEG)
        return 0.0; /* grazing: nothing reaches the detector */
    return expected(m, p, err, errlen, rc);
}

static int md_identify(void *hw, char *idn, size_t len, char *err, size_t errlen)
{
    mock_detector *m = hw;
    if (fault(m, err, errlen))
        return -1;
    snprintf(idn, len, "goniolab,mock power meter,0001,1.0");
    return 0;
}

static int md_wavelength(void *hw, double nm, char *err, size_t errlen)
{
    mock_detector *m = hw;
    m->wavelength = nm;
    return fault(m, err, errlen);
}

static int md_averaging(void *hw, int count, char *err, size_t errlen)
{
    mock_detector *m = hw;
    m->averaging = count;
    return fault(m, err, errlen);
}

static int md_range(void *hw, double w, char *err, size_t errlen)
{
    mock_detector *m = hw;
    if (w > 0) { /* the next decade at or above w */
        double r = RANGE_MIN;
        while (r < w * (1 - 1e-12) && r < RANGE_MAX)
            r *= 10;
        w = r;
    }
    m->range_w = w;
    return fault(m, err, errlen);
}

static int md_zero(void *hw, char *err, size_t errlen)
{
    mock_detector *m = hw;
    if (fault(m, err, errlen))
        return -1;
    m->zero_w = m->dark_w; /* with the beam blocked: the dark offset */
    return 0;
}

static int md_read(void *hw, drv_reading *r, char *err, size_t errlen)
{
    mock_detector *m = hw;
    if (fault(m, err, errlen))
        return -1;
    if (m->timeout) {
        snprintf(err, errlen, "mock detector: no answer within the timeout");
        return -1;
    }
    m->reads++;
    int rc;
    double p = m->geometry ? followed(m, err, errlen, &rc) : expected(m, m->aim, err, errlen, &rc);
    if (rc)
        return -1;
    double sd = (m->noise_rel * p + m->noise_floor_w) / sqrt((double)(m->averaging > 0 ? m->averaging : 1));
    double v = p + m->dark_w - m->zero_w + sd * normal(&m->rng);
    double top = m->range_w > 0 ? m->range_w : RANGE_MAX;
    r->over_range = v > top;
    r->value = r->over_range ? top : v;
    r->std = sd;
    return 0;
}

static void md_close(void *hw)
{
    mock_detector *m = hw;
    for (int k = 0; k < m->n_plans; k++)
        sim_plan_free(m->plan[k]);
    free(m);
}

static const drv_detector_hw mock_det_ops = {md_identify, md_wavelength, md_averaging, md_range,
                                             md_zero,     md_read,       md_close};

int mock_detector_open(const drv_kv *kv, drv_detector *d, char *err, size_t errlen)
{
    mock_detector *m = calloc(1, sizeof *m);
    if (!m) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    sim_scene_default(&m->sample);
    double det, div, seed;
    long unplug;
    char why[DRV_ERRLEN];
    const char *rough = drv_kv_str(kv, "rough", "back"), *f = drv_kv_str(kv, "fault", "none");
    if (sim_ndf_parse(drv_kv_str(kv, "ndf", "gauss:sigma=10"), &m->sample.ndf, why, sizeof why)) {
        drv_kv_error(kv, "ndf", err, errlen, why); /* the parser's message, after the key's name */
        goto fail;
    }
    if (drv_kv_double(kv, "n", 1.5, 1.0001, 4, &m->sample.n, err, errlen) ||
        drv_kv_double(kv, "thickness", 2, 0.001, 1000, &m->sample.thickness, err, errlen) ||
        drv_kv_double(kv, "detector_deg", 0.5, 0.01, 10, &det, err, errlen) ||
        drv_kv_double(kv, "divergence_deg", 0, 0, 5, &div, err, errlen) ||
        drv_kv_double(kv, "absorption", 0, 0, 100, &m->sample.absorption, err, errlen) ||
        drv_kv_double(kv, "beam_w", 1e-3, 1e-12, 1, &m->beam_w, err, errlen) ||
        drv_kv_double(kv, "dark_w", 2e-9, 0, 1e-3, &m->dark_w, err, errlen) ||
        drv_kv_double(kv, "noise_rel", 0.005, 0, 1, &m->noise_rel, err, errlen) ||
        drv_kv_double(kv, "noise_floor_w", 1e-11, 0, 1e-3, &m->noise_floor_w, err, errlen) ||
        drv_kv_double(kv, "seed", 1, 1, 1e15, &seed, err, errlen) ||
        drv_kv_double(kv, "engine_scale", 1, 1, 4, &m->engine_scale, err, errlen) ||
        drv_kv_int(kv, "unplug_after", 10, 1, 1000000, &unplug, err, errlen))
        goto fail;
    if (strcmp(rough, "back") && strcmp(rough, "front")) {
        drv_kv_error(kv, "rough", err, errlen, "(back or front)");
        goto fail;
    }
    m->sample.rough = !strcmp(rough, "front") ? SIM_ROUGH_FRONT : SIM_ROUGH_BACK;
    m->sample.detector = det * DEG;
    m->sample.divergence = div * DEG;
    if (!strcmp(f, "unplug"))
        m->unplug_after = (int)unplug;
    else if (!strcmp(f, "timeout"))
        m->timeout = 1;
    else if (strcmp(f, "none")) {
        drv_kv_error(kv, "fault", err, errlen, "(none, unplug, timeout)");
        goto fail;
    }
    if (kv->check_only) {
        free(m);
        return 0;
    }
    m->seed = (unsigned long long)seed;
    m->rng = m->seed * 0x9E3779B97F4A7C15ull | 1;
    m->averaging = 1;
    m->aim = (sim_point){SIM_SIDE_T, 0, 0, 0};
    d->ops = &mock_det_ops;
    d->hw = m;
    return 0;
fail:
    free(m);
    return -1;
}

void mock_detector_follow(drv_detector *d,
                          int (*fn)(void *ctx, double *ti_deg, double *arm_deg, int *beam, char *err, size_t errlen),
                          void *ctx, double clear_deg)
{
    mock_detector *m = d->hw;
    m->geometry = fn;
    m->geometry_ctx = ctx;
    m->clear_deg = clear_deg;
}

void mock_detector_reseed(drv_detector *d, unsigned long long scan, unsigned long long segment)
{
    mock_detector *m = d->hw;
    /* splitmix64 of the three: nearby scans and segments get unrelated streams */
    unsigned long long z = m->seed * 0x9E3779B97F4A7C15ull + scan * 0xBF58476D1CE4E5B9ull + segment * 0x94D049BB133111EBull;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    m->rng = (z ^ (z >> 31)) | 1;
}

void mock_detector_aim(drv_detector *d, sim_point p)
{
    ((mock_detector *)d->hw)->aim = p;
}

int mock_detector_expected(drv_detector *d, sim_point p, double *watts, char *err, size_t errlen)
{
    int rc;
    *watts = expected(d->hw, p, err, errlen, &rc);
    return rc;
}
