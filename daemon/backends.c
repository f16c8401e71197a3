/* backends.c - the table of instrument backends (see backends.h). */
#include "backends.h"

#include <stdio.h>
#include <string.h>

#include "mock_detector.h"
#include "mock_io.h"
#include "mock_stage.h"

static const gd_backend backends[] = {
    {GD_KIND_STAGE, "mock", 1, mock_stage_open, NULL, NULL},
    {GD_KIND_STAGE, "modbus", 0, drv_stage_modbus_open, NULL, NULL},
    {GD_KIND_DETECTOR, "mock", 1, NULL, mock_detector_open, NULL},
    {GD_KIND_DETECTOR, "usbtmc", 0, NULL, drv_detector_usbtmc_open, NULL},
    {GD_KIND_IO, "mock", 1, NULL, NULL, mock_io_open},
    {GD_KIND_IO, "gpiod", 0, NULL, NULL, drv_io_gpiod_open},
};
enum { N_BACKENDS = sizeof backends / sizeof backends[0] };

int gd_part_kind_of(const char *section, gd_part_kind *kind)
{
    if (!strncmp(section, "stage.", 6))
        *kind = GD_KIND_STAGE;
    else if (!strcmp(section, "detector"))
        *kind = GD_KIND_DETECTOR;
    else if (!strcmp(section, "io"))
        *kind = GD_KIND_IO;
    else
        return -1;
    return 0;
}

const char *gd_part_kind_name(gd_part_kind kind)
{
    switch (kind) {
    case GD_KIND_STAGE:
        return "stage";
    case GD_KIND_DETECTOR:
        return "detector";
    case GD_KIND_IO:
        return "io";
    }
    return "?";
}

const gd_backend *gd_backend_find(gd_part_kind kind, const char *name)
{
    for (int i = 0; i < N_BACKENDS; i++)
        if (backends[i].kind == kind && !strcmp(backends[i].name, name))
            return &backends[i];
    return NULL;
}

void gd_backend_names(gd_part_kind kind, char *out, size_t cap)
{
    size_t at = 0;
    if (cap)
        out[0] = '\0';
    for (int i = 0; i < N_BACKENDS && at < cap; i++)
        if (backends[i].kind == kind) {
            int n = snprintf(out + at, cap - at, "%s%s", at ? " or " : "", backends[i].name);
            at += n > 0 ? (size_t)n : 0;
        }
}
