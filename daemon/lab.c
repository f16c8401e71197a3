/* lab.c - the instrument opened from the config (see lab.h). */
#include "lab.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "backends.h"
#include "mock_detector.h"

enum { SAMPLE = 1, ARM = 2, DET = 4, IO = 8 };

const char *const gd_lab_part_names[GD_PARTS] = {"stage.sample", "stage.detector", "detector", "io"};

/* Where a stage is, from its backend: not through the driver, whose
 * drv_stage_position would also refresh the position it keeps, as no real
 * detector's light does (and hide a scan that trusts a stale one). */
static int stage_angle(const drv_stage *st, double *deg, char *err, size_t errlen)
{
    long steps;
    if (st->ops->read_steps(st->hw, &steps, err, errlen))
        return -1;
    *deg = steps / st->p.steps_per_deg;
    return 0;
}

/* The mock detector's view of the lab: stage angles and the beam. */
static int geometry(void *ctx, double *ti, double *arm, int *beam, char *err, size_t errlen)
{
    gd_lab *lab = ctx;
    *beam = lab->shutter_open && lab->source_on;
    return stage_angle(&lab->sample, ti, err, errlen) || stage_angle(&lab->arm, arm, err, errlen) ? -1 : 0;
}

static int named(const gd_part *p, int rc, char *err, size_t errlen)
{
    if (rc) {
        char inner[GD_ERRLEN];
        snprintf(inner, sizeof inner, "%s", err);
        snprintf(err, errlen, "[%s] (%s): %s", p->name, p->driver, inner);
    }
    return rc;
}

/* The drivers' notes, with the part they came from. */
static void on_note(void *ctx, drv_note_kind kind, const char *msg)
{
    gd_lab_part_ctx *p = ctx;
    if (p->lab->note)
        p->lab->note(p->lab->note_ctx, p->part, kind, msg);
}

/* A part's settings with the note hook set (the config's own are const). */
static drv_kv settings(gd_lab *lab, const gd_part *p, int part)
{
    drv_kv kv = p->kv;
    lab->part_ctx[part] = (gd_lab_part_ctx){lab, part};
    kv.note = on_note;
    kv.note_ctx = &lab->part_ctx[part];
    return kv;
}

/* The backend of part p (the config has checked that there is one). */
static const gd_backend *backend(gd_lab *lab, const gd_part *p, int part, char *err, size_t errlen)
{
    gd_part_kind kind;
    const gd_backend *b = gd_part_kind_of(p->name, &kind) ? NULL : gd_backend_find(kind, p->driver);
    if (!b)
        snprintf(err, errlen, "[%s]: no driver '%s'", p->name, p->driver);
    else
        lab->mock[part] = b->mock;
    return b;
}

int gd_lab_open(gd_lab *lab, const gd_config *c, gd_lab_note_fn note, void *note_ctx, char *err, size_t errlen)
{
    memset(lab, 0, sizeof *lab);
    lab->note = note;
    lab->note_ctx = note_ctx;
    lab->clear_deg = c->reference_sample_deg;
    double r = c->detector_radius_mm, L = c->detector_distance_mm;
    lab->omega_sr = M_PI * r * r / (L * L);
    const gd_part *ps = &c->stage_sample, *pa = &c->stage_detector, *pd = &c->detector, *pi = &c->io;
    const gd_backend *b;
    drv_kv kv = settings(lab, ps, GD_PART_SAMPLE);
    if (!(b = backend(lab, ps, GD_PART_SAMPLE, err, errlen)) ||
        named(ps, b->stage(&kv, &lab->sample, err, errlen), err, errlen))
        goto fail;
    lab->opened |= SAMPLE;
    kv = settings(lab, pa, GD_PART_ARM);
    if (!(b = backend(lab, pa, GD_PART_ARM, err, errlen)) ||
        named(pa, b->stage(&kv, &lab->arm, err, errlen), err, errlen))
        goto fail;
    lab->opened |= ARM;
    kv = settings(lab, pd, GD_PART_DETECTOR);
    if (!(b = backend(lab, pd, GD_PART_DETECTOR, err, errlen)) ||
        named(pd, b->detector(&kv, &lab->det, err, errlen), err, errlen))
        goto fail;
    lab->opened |= DET;
    if (lab->mock[GD_PART_DETECTOR])
        mock_detector_follow(&lab->det, geometry, lab, lab->clear_deg);
    kv = settings(lab, pi, GD_PART_IO);
    if (!(b = backend(lab, pi, GD_PART_IO, err, errlen)) || named(pi, b->io(&kv, &lab->io, err, errlen), err, errlen))
        goto fail;
    lab->opened |= IO;
    return 0;
fail:
    gd_lab_close(lab);
    return -1;
}

void gd_lab_segment(gd_lab *lab, long scan, int segment)
{
    if (lab->mock[GD_PART_DETECTOR])
        mock_detector_reseed(&lab->det, (unsigned long long)scan, (unsigned long long)segment);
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
