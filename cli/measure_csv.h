/* measure_csv.h - measured points from CSV, the format `gonio sim` prints:
 * a header naming side,theta_i,theta_s,bsdf and optionally std (any
 * order), then one point per line, angles in degrees. */
#ifndef CLI_MEASURE_CSV_H
#define CLI_MEASURE_CSV_H

#include <stddef.h>

#include "fit.h"

/* Read path, keeping the sides listed in keep ("T", "R" or "T,R"). Rows
 * may come in any order; the points leave sorted by incidence, T before R,
 * then by scattering angle (gonio sim's order), so two files listing the
 * same points give the same array. Rejects, naming the line: missing or
 * unknown columns, a wrong field count, a side other than T or R, numbers
 * that do not parse or are not finite, incidence outside [0, 90),
 * scattering angle outside (-90, 90), a negative std, a bsdf that
 * fit_reading calls an error (below zero by more than FIT_NOISE_STD std;
 * less is noise and reads as 0), a point listed twice (same side, and
 * incidence and angle equal as parsed: the later line, naming the
 * earlier), an incidence left with no points, an empty file. 0 with *obs
 * (free) and *n, or -1 with a message. */
int measure_csv_read(const char *path, const char *keep, fit_obs **obs, size_t *n, char *err, size_t errlen);

#endif
