/* family.h - the one table of microfacet density families.
 *
 * Every place that names a family or needs to know one reads this table:
 * the ndf SPEC parser and writer, the density itself (sim/ndf.c), the fit's
 * parameters, bounds and starting width (fit/), gonio fit's --model,
 * goniod's fit_model and the refit API's model. A new family is one row in
 * sim/families.c plus its shape function, and an enum value in sim.h.
 * Angles are radians here; the text forms use degrees. */
#ifndef SIM_FAMILY_H
#define SIM_FAMILY_H

#include <stddef.h>

#include "sim.h"

/* What a family's width is: an angle (rad here, degrees in every text form)
 * or a slope-space roughness alpha (no unit). */
typedef enum { SIM_WIDTH_ANGLE, SIM_WIDTH_SLOPE } sim_width_unit;

typedef struct {
    sim_ndf_family id;
    const char *name;       /* in SPECs, --model, fit_model, the API and fit results */
    const char *width_name; /* its width parameter: sigma, gamma, alpha */
    sim_width_unit unit;
    double width_max;       /* a SPEC's width lies in (0, width_max] (rad or alpha) */
    double fit_min, fit_max; /* the fit moves the width within [fit_min, fit_max] (rad or alpha) */
    /* theta0 (the tilt of the lobe's peak) applies when > 0: a SPEC's theta0
     * lies in [0, 90) deg and the fit moves it within [0, theta0_fit_max]
     * (rad); 0: the family has no theta0 */
    double theta0_fit_max;
    /* the density's shape before normalisation at facet tilt th (cos_th =
     * cos th); finite and >= 0 for every width the SPEC range allows */
    double (*shape)(double th, double cos_th, double width, double theta0);
    /* the tilt beyond which the shape is below 1e-15 of its peak (for a
     * slope width, in slope space: D cos^4) (rad, may exceed pi/2), or
     * NULL: the shape reaches grazing */
    double (*support)(double width, double theta0);
    /* Smith's Lambda in closed form for a direction of slope tan_v > 0, or
     * NULL: computed numerically from the density (Heitz 2014) */
    double (*lambda)(double width, double tan_v);
    /* the typical facet tilt (rad) for a width: what resolution choices and
     * the hybrid table's span scale with (sim_ndf_tilt_scale) */
    double (*tilt_scale)(double width);
    /* the initial-guess rule: the width whose density falls to half its
     * peak at tilt hwhm (for a slope width, in slope space: D cos^4) (rad,
     * 0 < hwhm < pi/2); fit/ measures hwhm from the lobes (about half a
     * reflected lobe's half width, see fit/guess.c) */
    double (*guess)(double hwhm);
} sim_family;

/* The number of families and the i-th (0 <= i < count; NULL outside), in
 * the table's order (the order every list of names shows). Never fail. */
int sim_family_count(void);
const sim_family *sim_family_at(int i);

/* The family with this enum value, or NULL when id is none. Never fails. */
const sim_family *sim_family_of(sim_ndf_family id);

/* The family named exactly name (case-sensitive), or NULL (also for a NULL
 * name). Never fails. */
const sim_family *sim_family_find(const char *name);

/* The families' names, joined by sep ("gauss, cauchy, beckmann, ggx"),
 * into buf (always terminated, cut to len); returns buf. For messages that
 * refuse an unknown name and for usage texts. Never fails (len 0 leaves
 * buf untouched). */
const char *sim_family_list(char *buf, size_t len, const char *sep);

#endif
