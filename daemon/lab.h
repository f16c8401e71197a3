/* lab.h - the instrument as the scan engine sees it: the sample stage, the
 * detector arm, the detector and the safety io, each opened from its
 * config section with the driver named there (real or mock). In a mock
 * lab the mock detector follows the mock stages and the shutter, so its
 * readings are the virtual sample's wherever the scan puts the stages. */
#ifndef GD_LAB_H
#define GD_LAB_H

#include "config.h"
#include "daemon.h"
#include "detector.h"
#include "io.h"
#include "stage.h"

/* Where the parts' notes (retries, notices) go: part is GD_PART_*. */
typedef void (*gd_lab_note_fn)(void *ctx, int part, drv_note_kind kind, const char *msg);

typedef struct gd_lab gd_lab;
typedef struct {
    gd_lab *lab;
    int part;
} gd_lab_part_ctx;

struct gd_lab {
    drv_stage sample, arm;
    drv_detector det;
    drv_io io;
    int opened;          /* bit per part, for closing what was opened */
    int mock[GD_PARTS];  /* the part runs on a built-in mock driver */
    int shutter_open, source_on;
    double clear_deg;    /* sample stage angle for the reference */
    double omega_sr;     /* detector solid angle, pi r^2 / L^2 */
    gd_lab_note_fn note;
    void *note_ctx;
    gd_lab_part_ctx part_ctx[GD_PARTS];
};

/* Open every part; the drivers' notes go to note (may be NULL). 0, or -1
 * with the failing part named. */
int gd_lab_open(gd_lab *lab, const gd_config *c, gd_lab_note_fn note, void *note_ctx, char *err, size_t errlen);

/* A scan's measurement segment begins (its start or a resume); a mock
 * detector starts the noise of that segment (see mock_detector_reseed). */
void gd_lab_segment(gd_lab *lab, long scan, int segment);

/* The shutter (opening also turns the source on; closing leaves it on so
 * the lamp stays stable between points). 0 or -1. */
int gd_lab_shutter(gd_lab *lab, int open, char *err, size_t errlen);

/* Everything safe: shutter closed, source off, stages stopped (best effort,
 * errors ignored: called on the way out of a failure). */
void gd_lab_safe(gd_lab *lab);

void gd_lab_close(gd_lab *lab);

#endif
