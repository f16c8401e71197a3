/* plan.h - a scan request (JSON) and the measurement plan it becomes.
 *
 * The request names the sample, the incidences, per side an angle grid
 * (fine near the specular direction ts = ti, coarser elsewhere), averaging,
 * wavelength, operator and notes; anything left out takes the config's
 * [scan] defaults. The plan is every (incidence, side, ts) the instrument
 * can reach, with its detector arm angle (DESIGN.md section 3), outside the
 * blind zone and within the arm's soft limits, in serpentine order: the
 * sample stage steps through the incidences once, and at each the arm
 * sweeps all points of both sides in one direction, alternating. */
#ifndef GD_PLAN_H
#define GD_PLAN_H

#include <stddef.h>

#include "config.h"
#include "sim.h"

#define GD_TEXT 256

typedef struct {
    double from_deg, to_deg, near_step_deg, far_step_deg, near_width_deg;
} gd_grid;

typedef struct {
    char name[GD_TEXT];
    double n, thickness_mm, absorption;
    sim_rough_face rough;
} gd_sample;

typedef struct {
    gd_sample sample;
    double incidence[16];
    int n_incidence;
    int sides[2];   /* measure T, R */
    gd_grid grid[2];
    int averaging;
    double wavelength_nm;
    char operator_[GD_TEXT];
    char notes[1024];
} gd_request;

typedef struct {
    double ti_deg, ts_deg, arm_deg;
    sim_side side;
} gd_point;

typedef struct {
    gd_point *pts;
    size_t n;
    size_t skipped_blind, skipped_reach; /* grid points never measured, and why */
    double travel_deg, naive_travel_deg; /* arm travel of this order and of a plain one */
} gd_plan;

/* Parse a request; defaults from c. 0, or -1 with a message naming the
 * field. Every message starts "request: ": the body is not JSON (its line
 * and jansson's text; a key twice too) or not an object; a field the
 * request does not know (in sample and grid too: "grid.T.step"); the
 * sample missing, or its name, n or thickness_mm, its rough not back or
 * front; a number that is not one or is out of its range, averaging not an
 * integer; a text that is no string, too long, or holds control
 * characters; incidences not 1 to 16 angles in [0, 89] or one repeated;
 * sides not T, R or both; a grid that is no object or whose from_deg is
 * not below to_deg. */
int gd_request_parse(const char *json, const gd_config *c, gd_request *r, char *err, size_t errlen);

/* The request as JSON (all fields, defaults filled in): malloc'd, or NULL
 * when out of memory (never a text with a field left out). */
char *gd_request_json(const gd_request *r);

/* The arm angle for a point (wrapped to (-180, 180]). Never fails. */
double gd_arm_angle(sim_side side, double ti_deg, double ts_deg);

/* Build the plan for r; arm_min/arm_max are the arm's soft limits, blind
 * the blind zone's half-width around |a| = 180. 0; -1 when no point is
 * left ("request: no point of the grid is reachable (blind zone ..., arm
 * limits ...)"), the request's fault; -2 when out of memory, which is not.
 * p is empty on failure. */
int gd_plan_build(const gd_request *r, double arm_min, double arm_max, double blind, gd_plan *p, char *err,
                  size_t errlen);

/* Frees the points and empties p (safe twice). Never fails. */
void gd_plan_free(gd_plan *p);

#endif
