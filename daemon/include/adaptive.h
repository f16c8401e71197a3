/* adaptive.h - the adaptive grid: which points an adaptive scan measures
 * next, given the points it has.
 *
 * After the coarse pass (plan.h) and after each round, the stored points
 * are fitted (the config's model and hybrid rule, from scratch: the choice
 * depends on the stored points only, so a resume after a kill chooses
 * exactly as an uninterrupted scan would have). The fitted parameters'
 * covariance C and each candidate's sensitivity j (the simulation's
 * derivative by each parameter, central differences on the fitted
 * density) give what a reading there would remove of each parameter's
 * variance, (C j)_k^2 / (s2 sigma^2 + j^T C j) (Sherman-Morrison, sigma the
 * noise model's std at the fitted value, s2 the fit's rms^2 as in its own
 * std), and so its progress: the share of its target precision each
 * parameter gains, capped at the target, summed; divided by the point's
 * cost in seconds (stage travel
 * from the previous point at the [scan] speeds, both stages at once, a
 * move's overhead, the
 * readings) it ranks the candidates: every angle of the grid's near step
 * over its whole range, on the sides asked, with fewer than GD_ADAPTIVE_READS
 * readings planned there (a place read again costs no travel). A round
 * takes the best, updates C as if measured, and repeats
 * up to GD_ADAPTIVE_ROUND points or until C meets the target (but at
 * least GD_ADAPTIVE_MIN_ROUND: the fit's std moves with the noise), then
 * is measured in sweeps (unless that would overrun max_minutes).
 *
 * The scan stops when every parameter's relative std (the fit's; a hybrid
 * node's: the std of its log multiplier, the multiplier's relative std)
 * is at most the target, or a cap is reached (max_points, or max_minutes
 * of modelled instrument time; the coarse pass must fit in max_points,
 * and a fallback round is cut to both), or no grid point is left. A fit
 * that does not describe the data (rms above GD_ADAPTIVE_FALLBACK_RMS) or fails does
 * not steer: the rest of the fixed grid within near_width_deg of each
 * lobe is measured instead; once it is, a model that describes the data
 * steers again, and one that still does not stops the scan, saying so. */
#ifndef GD_ADAPTIVE_H
#define GD_ADAPTIVE_H

#include <stdatomic.h>
#include <stddef.h>

#include "config.h"
#include "fit.h"
#include "plan.h"

#define GD_ADAPTIVE_ROUND 12
#define GD_ADAPTIVE_MIN_ROUND 4
#define GD_ADAPTIVE_READS 3 /* readings of one angle at most */
#define GD_ADAPTIVE_FALLBACK_RMS 3.0

typedef struct {
    gd_point *pts;         /* the next round (malloc'd), to measure in this order; NULL when stopped */
    size_t n;
    int stop;              /* 1: the scan is complete */
    int pending;           /* 1: chosen ahead, and the round being measured is expected to meet the target or
                            * the fit has nodes: decide again once it is read (no points, no stop) */
    char reason[GD_TEXT];  /* why it stopped, or what the round is for */
    int fallback;          /* the scan has fallen back (this round, an earlier one, or the stop) */
    int warning;           /* the reason is a warning, the model not steering: a fallback round or its stop */
    fit_result fit;        /* the fit the choice was made on (have_fit 0: none, it failed to run) */
    int have_fit;
    size_t n_used;         /* points it was fitted on */
    double worst_rel_std;  /* the largest relative std among its parameters (NAN: none) */
    char worst[24];        /* whose */
    double minutes;        /* the plan's modelled time so far */
    long predicted_total;  /* the points the target needs by 1/sqrt(N) from here, within the caps */
    char basis[GD_TEXT];   /* how predicted_total was estimated, in words */
} gd_adaptive_step;

/* What moving from point from (NULL: the arm at 0 and the sample at 0)
 * to point to and reading it costs, in seconds, by the config's cost
 * model: the readings, plus the longer of the two stages' moves (they
 * move at once). Never fails. */
double gd_point_seconds(const gd_config *c, const gd_request *r, const gd_point *from, const gd_point *to);

/* The modelled time of points pts[n] in order, from the start, seconds. */
double gd_plan_seconds(const gd_config *c, const gd_request *r, const gd_point *pts, size_t n);

/* The next step of adaptive scan r whose plan is plan, of which the first
 * measured points are read, and whose stored points are obs[n] (the
 * store's observations of those, in plan order; the fit's reading rule is
 * applied here). measured < plan->n chooses ahead, while the last round
 * is measured: its points count as if read with the noise the model
 * expects; when that would meet the target, or the fit has nodes, the
 * step is pending.
 * arm_min,
 * arm_max and blind as gd_plan_build's. Deterministic: the same inputs
 * give the same step, bit for bit. cancel (may be NULL) stops the fit.
 * 0 with *out filled (free with gd_adaptive_step_free); 1 cancelled; -1
 * with a message: out of memory, the simulator failing on the fitted
 * density (its message), or the grid failing to build (gd_plan_grid's). */
int gd_adaptive_next(const gd_config *c, const gd_request *r, const gd_plan *plan, size_t measured, const fit_obs *obs,
                     size_t n, double arm_min, double arm_max, double blind, const atomic_int *cancel,
                     gd_adaptive_step *out, char *err, size_t errlen);

/* Frees and empties s (safe twice). Never fails. */
void gd_adaptive_step_free(gd_adaptive_step *s);

#endif
