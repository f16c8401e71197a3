/* reading.c - the rule for readings below zero (fit.h): kept in one place
 * so that gonio fit and goniod's fit cannot drift apart again. */
#include <math.h>

#include "fit.h"

fit_reading_kind fit_reading(double value, double std, double *used)
{
    if (!isfinite(value) || !isfinite(std))
        return FIT_READING_BAD;
    if (value >= 0) {
        if (used)
            *used = value;
        return FIT_READING_OK;
    }
    /* the boundary itself (exactly FIT_NOISE_STD std below) is noise */
    if (std > 0 && value >= -FIT_NOISE_STD * std) {
        if (used)
            *used = 0.0;
        return FIT_READING_NOISE;
    }
    return FIT_READING_BAD;
}

size_t fit_obs_apply_reading_rule(fit_obs *obs, size_t *n)
{
    size_t m = 0;
    for (size_t i = 0; i < *n; i++) {
        fit_obs o = obs[i];
        if (fit_reading(o.value, o.std, &o.value) != FIT_READING_BAD)
            obs[m++] = o;
    }
    size_t removed = *n - m;
    *n = m;
    return removed;
}
