/* mock_detector.h - the in-process mock power meter of a virtual sample.
 *
 * Its reading is the simulator's prediction for a plate with known
 * parameters at the geometry it is aimed at, times the beam power, cos ts
 * and the detector's solid angle, plus a dark offset (removed by zero) and
 * seeded noise; ranges step by decades from 1 nW to 10 mW (auto or fixed),
 * above the range the reading is flagged over-range and clipped. Faults:
 * unplugged after some readings, or every reading timing out. */
#ifndef MOCK_DETECTOR_H
#define MOCK_DETECTOR_H

#include "detector.h"
#include "sim.h"

#define MOCK_PLANS 16 /* incidences a request may have */

typedef struct {
    sim_scene sample;
    sim_point aim;
    double beam_w, dark_w, noise_rel, noise_floor_w;
    double engine_scale; /* the simulator's resolution for its readings (x1: the default) */
    double range_w; /* 0: auto */
    int averaging;
    double zero_w, wavelength;
    unsigned long long rng, seed;
    int unplug_after, reads; /* fault: fails from then on (0: never) */
    int timeout;             /* fault: every reading times out */
    /* where the light goes, when a mock lab couples us to its stages */
    int (*geometry)(void *ctx, double *ti_deg, double *arm_deg, int *beam, char *err, size_t errlen);
    void *geometry_ctx;
    double clear_deg;        /* sample stage angle at which the mount clears the beam */
    /* the simulator's plan of each incidence met (its rows for every
     * angle on both sides), moved to each reading's point
     * (sim_plan_points): a reading was a whole simulation, every kernel
     * row built for one point (70 ms; now about 5); kept, since an
     * adaptive scan goes back to an incidence and a fine plan takes
     * seconds (and memory: gauss 1 deg at engine_scale 3, 7.6 s and
     * 1.4 GB; at 1, a few MB) */
    sim_plan *plan[MOCK_PLANS];
    double plan_ti[MOCK_PLANS];
    int n_plans;
} mock_detector;

/* Settings: ndf (gauss:sigma=10), n, thickness, absorption (0), rough
 * (back|front), detector_deg (0.5), divergence_deg (0), beam_w (1e-3), dark_w (2e-9), noise_rel (0.005),
 * noise_floor_w (1e-11), seed, fault = none|unplug|timeout, unplug_after (10).
 * 0, or -1 with a message naming the bad setting (ndf: the parser's
 * message after the key), or out of memory. Its calls fail with the
 * injected faults ("mock detector: device unplugged" on every call once
 * unplug_after readings were taken, "... no answer within the timeout" on
 * every reading), a reading also with the simulator's or the geometry
 * function's message. */
int mock_detector_open(const drv_kv *kv, drv_detector *d, char *err, size_t errlen);

/* Point the mock at a geometry (the stages would). Never fails. */
void mock_detector_aim(drv_detector *d, sim_point p);

/* Follow a mock lab instead of being aimed: before each reading, fn tells
 * the sample stage angle ti, the detector arm angle a (DESIGN.md section 3)
 * and whether the beam is on (shutter open, source on). With the beam off
 * the meter reads its dark offset; with the sample stage at clear_deg (the
 * sample out of the beam) it reads the whole beam when a is within the
 * detector's radius of 0; otherwise the plate at (ti, a): T when
 * |ti - a| < 90, else R. Never fails; fn's failure (its message) fails the
 * reading. */
void mock_detector_follow(drv_detector *d,
                          int (*fn)(void *ctx, double *ti_deg, double *arm_deg, int *beam, char *err, size_t errlen),
                          void *ctx, double clear_deg);

/* Start the noise of a new measurement segment (a scan's start or a
 * resume): its stream depends on the seed, the scan and the segment, so a
 * resumed segment reads new noise, not a replay of the first segment's,
 * and the same scan and segment read the same noise in any process. Never
 * fails. */
void mock_detector_reseed(drv_detector *d, unsigned long long scan, unsigned long long segment);

/* The noiseless power it should read at p (W, dark removed). 0, or -1
 * with the simulator's message (a plan that cannot be built, a point it
 * cannot serve, an evaluation that fails) and *watts 0. */
int mock_detector_expected(drv_detector *d, sim_point p, double *watts, char *err, size_t errlen);

#endif
