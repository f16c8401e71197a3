/* backends.h - the one table of instrument backends: every driver a
 * config section may name (`driver = ...`), real or the built-in lab's
 * mock, with the open function of the part it drives. The config's check
 * and the lab's open both look a driver up here, so adding a driver is
 * one row in backends.c. */
#ifndef GD_BACKENDS_H
#define GD_BACKENDS_H

#include <stddef.h>

#include "detector.h"
#include "io.h"
#include "stage.h"

/* The kinds of part a backend drives (a config section's kind: both
 * [stage.*] sections are stages). */
typedef enum { GD_KIND_STAGE, GD_KIND_DETECTOR, GD_KIND_IO } gd_part_kind;

/* One backend. Exactly the open function of its kind is set; with the
 * settings' check_only flag it validates them without touching hardware
 * (the config's check), without it it opens the device. */
typedef struct {
    gd_part_kind kind;
    const char *name; /* as the config names it */
    int mock;         /* one of the built-in mock lab's (tests/mock/) */
    int (*stage)(const drv_kv *kv, drv_stage *st, char *err, size_t errlen);
    int (*detector)(const drv_kv *kv, drv_detector *d, char *err, size_t errlen);
    int (*io)(const drv_kv *kv, drv_io *io, char *err, size_t errlen);
} gd_backend;

/* The kind of the config section named section ("stage.sample" ->
 * stage). 0, or -1 when no part has that name. */
int gd_part_kind_of(const char *section, gd_part_kind *kind);

/* The part kind's name, for messages ("stage", "detector", "io"). */
const char *gd_part_kind_name(gd_part_kind kind);

/* The backend of that kind and name, or NULL when there is none. */
const gd_backend *gd_backend_find(gd_part_kind kind, const char *name);

/* The kind's backend names for a message, "mock or modbus" (cut to cap). */
void gd_backend_names(gd_part_kind kind, char *out, size_t cap);

#endif
