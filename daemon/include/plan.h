/* plan.h - a scan request (JSON) and the measurement plan it becomes.
 *
 * The request names the sample, the incidences, per side an angle grid
 * (fine near the specular direction ts = ti, coarser elsewhere), averaging,
 * wavelength, operator and notes; anything left out takes the config's
 * [scan] defaults. The plan is every (incidence, side, ts) the instrument
 * can reach, with its detector arm angle (DESIGN.md section 3), outside the
 * blind zone and within the arm's soft limits, in serpentine order: the
 * sample stage steps through the incidences once, and at each the arm
 * sweeps all points of both sides in one direction, alternating.
 *
 * An adaptive request ("grid": {"mode": "adaptive", ...}) plans only a
 * coarse pass over the same grid (a few points across each lobe and its
 * wings); the plan then grows round by round as adaptive.h chooses. */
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

/* An adaptive grid's goal and caps (grid.mode "adaptive"); on = 0: the
 * fixed grid. */
typedef struct {
    int on;
    double target_rel_std; /* every fitted parameter's relative std (a node's: of its multiplier) */
    long max_points;       /* the plan's points, coarse pass included */
    double max_minutes;    /* the instrument's modelled time (adaptive.h), not pauses */
} gd_adaptive;

typedef struct {
    gd_sample sample;
    double incidence[16];
    int n_incidence;
    int sides[2];   /* measure T, R */
    gd_grid grid[2];
    gd_adaptive adaptive;
    int averaging;
    double wavelength_nm;
    char operator_[GD_TEXT];
    char notes[1024];
} gd_request;

/* Why a point is in the plan. */
typedef enum {
    GD_WHY_GRID,     /* the fixed grid */
    GD_WHY_COARSE,   /* an adaptive scan's first pass */
    GD_WHY_ADAPTIVE, /* chosen for its expected gain */
    GD_WHY_FALLBACK, /* the fixed grid near a lobe: the model did not describe the data */
} gd_why;

typedef struct {
    double ti_deg, ts_deg, arm_deg;
    sim_side side;
    gd_why why;
    int round;   /* 0: the first plan; k: the k-th round an adaptive scan added */
    double gain; /* adaptive: its expected progress toward the target (adaptive.h), summed over the parameters */
} gd_point;

/* Whether a and b are one place (side, incidence and angle): an adaptive
 * scan may read a place more than once. Never fails. */
int gd_point_same_place(const gd_point *a, const gd_point *b);

/* "grid", "coarse", "adaptive", "fallback" ("unknown" for none). Never
 * fails. */
const char *gd_why_name(gd_why w);

/* The gd_why of a name: 0, or -1 when it is none. */
int gd_why_parse(const char *name, gd_why *w);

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
 * not below to_deg; grid.mode not "fixed" or "adaptive", an adaptive
 * field (target_rel_std, max_points, max_minutes) on a fixed grid or
 * inside grid.T or grid.R, max_points not an integer, or an adaptive grid
 * while the config's fit_model is off (nothing would choose). */
int gd_request_parse(const char *json, const gd_config *c, gd_request *r, char *err, size_t errlen);

/* The request as JSON (all fields, defaults filled in): malloc'd, or NULL
 * when out of memory (never a text with a field left out). */
char *gd_request_json(const gd_request *r);

/* The arm angle for a point (wrapped to (-180, 180]). Never fails. */
double gd_arm_angle(sim_side side, double ti_deg, double ts_deg);

/* Build the plan for r (an adaptive request's: its coarse pass); arm_min/arm_max are the arm's soft limits, blind
 * the blind zone's half-width around |a| = 180. 0; -1 when no point is
 * left ("request: no point of the grid is reachable (blind zone ..., arm
 * limits ...)") or an adaptive request's max_points below its coarse pass,
 * the request's fault; -2 when out of memory, which is not.
 * p is empty on failure. */
int gd_plan_build(const gd_request *r, double arm_min, double arm_max, double blind, gd_plan *p, char *err,
                  size_t errlen);

/* The fixed grid of r whatever its mode (an adaptive scan's candidates
 * and fallback), as gd_plan_build. */
int gd_plan_grid(const gd_request *r, double arm_min, double arm_max, double blind, gd_plan *p, char *err,
                 size_t errlen);

/* The last round an adaptive plan grew by (0: only its first plan). Never
 * fails. */
int gd_plan_rounds(const gd_plan *p);

/* Frees the points and empties p (safe twice). Never fails. */
void gd_plan_free(gd_plan *p);

#endif
