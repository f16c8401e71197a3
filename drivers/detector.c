/* detector.c - the checks every detector backend shares. */
#include "detector.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

int drv_detector_identify(drv_detector *d, char *idn, size_t idnlen, char *err, size_t errlen)
{
    return d->ops->identify(d->hw, idn, idnlen, err, errlen);
}

int drv_detector_wavelength(drv_detector *d, double nm, char *err, size_t errlen)
{
    if (!(nm >= 200 && nm <= 2500)) {
        snprintf(err, errlen, "wavelength %g nm outside [200, 2500]", nm);
        return -1;
    }
    return d->ops->set_wavelength(d->hw, nm, err, errlen);
}

int drv_detector_averaging(drv_detector *d, int count, char *err, size_t errlen)
{
    if (count < 1 || count > 100000) {
        snprintf(err, errlen, "averaging count %d outside [1, 100000]", count);
        return -1;
    }
    return d->ops->set_averaging(d->hw, count, err, errlen);
}

int drv_detector_range(drv_detector *d, double watts, char *err, size_t errlen)
{
    if (!(watts >= 0) || !isfinite(watts)) {
        snprintf(err, errlen, "range %g W: use a power > 0, or 0 for auto", watts);
        return -1;
    }
    return d->ops->set_range(d->hw, watts, err, errlen);
}

int drv_detector_zero(drv_detector *d, char *err, size_t errlen)
{
    return d->ops->zero(d->hw, err, errlen);
}

int drv_detector_read(drv_detector *d, drv_reading *r, char *err, size_t errlen)
{
    if (d->ops->read(d->hw, r, err, errlen))
        return -1;
    if (!isfinite(r->value) || !isfinite(r->std) || r->std < 0) {
        snprintf(err, errlen, "detector returned an invalid reading (%g +- %g)", r->value, r->std);
        return -1;
    }
    return 0;
}

void drv_detector_close(drv_detector *d)
{
    if (d->ops && d->ops->close)
        d->ops->close(d->hw);
    memset(d, 0, sizeof *d);
}
