/* lab.c - the instrument opened from the config (see lab.h). */
#include "lab.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "mock/mock_detector.h"
#include "mock/mock_io.h"
#include "mock/mock_stage.h"

enum { SAMPLE = 1, ARM = 2, DET = 4, IO = 8 };

/* The mock detector's view of the lab: stage angles and the beam. */
static int geometry(void *ctx, double *ti, double *arm, int *beam, char *err, size_t errlen)
{
    gd_lab *lab = ctx;
    *beam = lab->shutter_open && lab->source_on;
    return drv_stage_position(&lab->sample, ti, err, errlen) || drv_stage_position(&lab->arm, arm, err, errlen)
               ? -1
               : 0;
}

static int named(const gd_part *p, int rc, char *err, size_t errlen)
{
    if (rc) {
        char inner[DRV_ERRLEN * 2];
        snprintf(inner, sizeof inner, "%s", err);
        snprintf(err, errlen, "[%s] (%s): %s", p->name, p->driver, inner);
    }
    return rc;
}

int gd_lab_open(gd_lab *lab, const gd_config *c, char *err, size_t errlen)
{
    memset(lab, 0, sizeof *lab);
    lab->clear_deg = c->reference_sample_deg;
    double r = c->detector_radius_mm, L = c->detector_distance_mm;
    lab->omega_sr = M_PI * r * r / (L * L);
    const gd_part *ps = &c->stage_sample, *pa = &c->stage_detector, *pd = &c->detector, *pi = &c->io;
    int mock = !strcmp(ps->driver, "mock");
    if (named(ps, mock ? mock_stage_open(&ps->kv, &lab->sample, err, errlen)
                       : drv_stage_modbus_open(&ps->kv, &lab->sample, err, errlen), err, errlen))
        goto fail;
    lab->opened |= SAMPLE;
    mock = !strcmp(pa->driver, "mock");
    if (named(pa, mock ? mock_stage_open(&pa->kv, &lab->arm, err, errlen)
                       : drv_stage_modbus_open(&pa->kv, &lab->arm, err, errlen), err, errlen))
        goto fail;
    lab->opened |= ARM;
    mock = !strcmp(pd->driver, "mock");
    if (named(pd, mock ? mock_detector_open(&pd->kv, &lab->det, err, errlen)
                       : drv_detector_usbtmc_open(&pd->kv, &lab->det, err, errlen), err, errlen))
        goto fail;
    lab->opened |= DET;
    if (mock)
        mock_detector_follow(&lab->det, geometry, lab, lab->clear_deg);
    mock = !strcmp(pi->driver, "mock");
    if (named(pi, mock ? mock_io_open(&pi->kv, &lab->io, err, errlen) : drv_io_gpiod_open(&pi->kv, &lab->io, err, errlen),
              err, errlen))
        goto fail;
    lab->opened |= IO;
    return 0;
fail:
    gd_lab_close(lab);
    return -1;
}

int gd_lab_shutter(gd_lab *lab, int open, char *err, size_t errlen)
{
    if (!open) {
        lab->shutter_open = 0; /* counted closed even if the line failed: never trust it open */
        return drv_io_shutter_close(&lab->io, err, errlen);
    }
    if (!lab->source_on) {
        if (drv_io_source(&lab->io, 1, err, errlen))
            return -1;
        lab->source_on = 1;
    }
    if (drv_io_shutter_open(&lab->io, err, errlen))
        return -1;
    lab->shutter_open = 1;
    return 0;
}

void gd_lab_safe(gd_lab *lab)
{
    char e[DRV_ERRLEN];
    if (lab->opened & IO) {
        gd_lab_shutter(lab, 0, e, sizeof e);
        drv_io_source(&lab->io, 0, e, sizeof e);
        lab->source_on = 0;
    }
    if (lab->opened & SAMPLE)
        drv_stage_stop(&lab->sample, e, sizeof e);
    if (lab->opened & ARM)
        drv_stage_stop(&lab->arm, e, sizeof e);
}

void gd_lab_close(gd_lab *lab)
{
    gd_lab_safe(lab);
    if (lab->opened & IO)
        drv_io_close(&lab->io);
    if (lab->opened & DET)
        drv_detector_close(&lab->det);
    if (lab->opened & ARM)
        drv_stage_close(&lab->arm);
    if (lab->opened & SAMPLE)
        drv_stage_close(&lab->sample);
    lab->opened = 0;
}
