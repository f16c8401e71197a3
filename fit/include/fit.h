/* fit.h - reconstruction: the rough face's normal density from a measured
 * plate BTDF/BRDF.
 *
 * The plate's internal reflections are always in the measurement, so the
 * density is found by fitting the whole-plate simulator (sim/) to the
 * measured points with GSL's nonlinear least squares: analytic bases first
 * (each with a bounded, smooth parameterisation), then a hybrid correction
 * table near tilt 0 while the Bayesian information criterion says the extra
 * parameters pay. The library does no I/O; angles are radians. */
#ifndef FIT_FIT_H
#define FIT_FIT_H

#include <stdatomic.h>
#include <stddef.h>

#include "sim.h"

#define FIT_ERRLEN 256
#define FIT_CURVE_MAX 64
/* the most parameters a fit can have: width, theta0, SIM_HYBRID_MAX - 1
 * free table nodes and a scale per incidence (FIT_CURVE_MAX of them) */
#define FIT_PARAM_MAX (2 + (SIM_HYBRID_MAX - 1) + FIT_CURVE_MAX)

/* One measured point; std <= 0 means "not given". */
typedef struct {
    sim_point p;
    double value; /* BSDF, 1/sr */
    double std;
} fit_obs;

/* The one rule for readings below zero, used by every caller of fit_run
 * (gonio fit's CSV reader, goniod's fit job). A reading is the signal
 * minus the dark, so near zero noise makes some negative: one below zero
 * by at most FIT_NOISE_STD times its std is 0 within its error and is
 * fitted as 0; one further below, below zero with no std (std <= 0), or
 * not finite (value or std) is an error in the data. */
#define FIT_NOISE_STD 5.0
typedef enum {
    FIT_READING_OK,    /* >= 0: fitted as it is */
    FIT_READING_NOISE, /* below zero within FIT_NOISE_STD std: fitted as 0 */
    FIT_READING_BAD,   /* an error in the data: not to be fitted */
} fit_reading_kind;

/* Classify one reading; for OK and NOISE *used (may be NULL) is the value
 * the fit takes, for BAD it is left alone. Never fails. */
fit_reading_kind fit_reading(double value, double std, double *used);

/* The rule over a set of observations that cannot be refused (a stored
 * scan): NOISE readings become 0, BAD ones are removed (the others keep
 * their order) and *n shrinks. Returns how many were removed. Never
 * fails. */
size_t fit_obs_apply_reading_rule(fit_obs *obs, size_t *n);

typedef enum { FIT_MODEL_AUTO = -1 } fit_model_auto; /* else a sim_ndf_family */
typedef enum { FIT_RESID_LINEAR, FIT_RESID_LOG } fit_residual;
typedef enum { FIT_SCALE_NONE, FIT_SCALE_GLOBAL, FIT_SCALE_PER_INCIDENCE } fit_scale;
#define FIT_HYBRID_AUTO (-1)

typedef struct {
    int model;             /* FIT_MODEL_AUTO (every family of sim/family.h's table, the lowest BIC kept) or
                            * a sim_ndf_family */
    int hybrid;            /* FIT_HYBRID_AUTO, 0 (off) or a fixed number of nodes */
    fit_residual residual;
    fit_scale scale;       /* data in relative units: a free factor per incidence or global */
    int theta0;            /* 1: fit theta0 too (gauss, cauchy) */
    int max_iter;          /* per least-squares run; 0: 60 */
    double start_width;    /* > 0: start every base here (rad or alpha) instead of at the lobe guess */
    const sim_ndf_spec *warm; /* NULL, or an earlier fit of these data (a running estimate): its family's
                            * base starts at its width, the others at their lobe guess (start_width wins) */
    int threads;           /* Jacobian columns simulated at once: 0 = the CPUs this process may run on
                            * (fit_machine_threads); never more than the fit has parameters */
    sim_fast_opts fast;    /* 0 fields: chosen once from the initial guess, then fixed */
    int check_engine;      /* 1: after the fit, its density once more at twice the resolution on the same
                            * points (fit_result.engine_error; costs about a second on the standard plan) */
    int fixed_engine;      /* 1: never the engine step; 0: when check_engine finds that the default
                            * resolution's error would move a parameter by more than its std
                            * (fit_result.engine_shift > 1), the kept family is fitted again at twice the
                            * resolution, its hybrid refinement included, and checked again there */
    int step_only;         /* 1: the check only decides the engine step: a stepped fit is not checked
                            * again at x4 (engine_error and engine_shift NAN; an adaptive scan's round
                            * fits need the step, not the error) */
    const struct fit_check_plan *check_plan; /* optional: the check's plan built beforehand
                            * (fit_check_plan_new, from a running estimate), used when it suits the fitted
                            * density and resolution; else the check builds its own */
    /* optional: told the rms of every model evaluation (trial steps and
     * Jacobian columns too), from the fit's threads at once: for progress
     * displays, so it must be thread-safe and quick */
    void (*progress)(void *ctx, double rms);
    void *progress_ctx;
    /* optional: told after every least-squares iteration the fit's running
     * count of them (all runs: bases, refinement, resolution passes; the
     * final count is fit_result.iterations) and the rms at the iterate,
     * from the fit's own thread; ctx is progress_ctx */
    void (*iteration)(void *ctx, int iterations, double rms);
    /* optional: a flag another thread may raise to stop the fit (a daemon
     * shutting down); no model evaluation starts after it is seen, and
     * fit_run returns -1 with the message "cancelled" */
    const atomic_int *cancel;
    /* FIT_SCATTER_SCENE: the scene's scattering and shadowing; FIT_SCATTER_AUTO: the face fitted with
     * single scattering (the scene's shadowing) and with multiple scattering (correlated shadowing,
     * which it takes), the one the BIC prefers kept (the same parameters either way: the lower chi2) */
    int scattering;
} fit_opts;

enum { FIT_SCATTER_SCENE = 0, FIT_SCATTER_AUTO = 1 };

typedef enum {
    FIT_CONVERGED = 0,
    FIT_AT_BOUND,   /* converged, but a parameter sits at the edge of its range */
    FIT_MAX_ITER,   /* stopped by the iteration limit */
    FIT_FAILED,     /* no usable result; message says why */
} fit_status;

typedef struct {
    char name[24]; /* sigma, gamma, alpha, theta0 (deg for angles), scale, scale@30, node@0.5 */
    double value, std;
} fit_param;

typedef struct {
    sim_side side;
    double theta_i;
    double rms; /* of the normalised residuals, as the fit weighs them */
    int n;
} fit_curve_rms;

/* One model the fit weighed: a family's base, or a hybrid table of it. */
typedef struct {
    char model[16];  /* family name */
    int nodes;       /* free table nodes (0: the pure base) */
    int ok;          /* 0: its fit failed */
    double chi2, bic;
    int kept;
    int screened;    /* an auto fit left it out: FIT_SCREEN_FIRST after its first-order start (chi2, bic
                        are that fit's: chi2 is first_chi2), FIT_SCREEN_COARSE after the coarse pass (chi2,
                        bic are that pass's) */
    double first_chi2; /* its first-order start's chi2 (NAN: that fit failed) */
} fit_tried;

enum { FIT_SCREEN_FIRST = 1, FIT_SCREEN_COARSE = 2 };

#define FIT_TRIED_MAX 8

typedef struct {
    fit_status status;
    char message[FIT_ERRLEN];
    sim_ndf_spec ndf;       /* the fitted density (hybrid table included) */
    char model[16];         /* the base's name in the family table ("gauss", "cauchy", ...) */
    int n_params;
    fit_param params[FIT_PARAM_MAX];
    double rms;             /* over all points, normalised residuals */
    int n_curves;
    fit_curve_rms curves[FIT_CURVE_MAX];
    int hybrid_nodes;       /* free table nodes kept (0: pure base) */
    char hybrid_reason[FIT_ERRLEN];
    char model_reason[FIT_ERRLEN]; /* why this family: each family's chi2 and BIC */
    int n_families, n_tables;
    fit_tried families[FIT_TRIED_MAX]; /* every base fitted, in the order tried */
    fit_tried tables[FIT_TRIED_MAX];   /* the refinement: the kept base, then each table tried */
    double runs_z;          /* the runs test of the base's residuals in the lobe cores (NAN: not run) */
    sim_fast_opts engine;   /* the resolution the result was fitted at */
    int engine_stepped;     /* 1: fitted again at twice the default resolution (fit_opts.fixed_engine) */
    double stepped_from;    /* then: the default's engine_shift that asked for it (else NAN) */
    char engine_reason[FIT_ERRLEN]; /* why this resolution, in words (check_engine) */
    double engine_error;    /* check_engine: the largest difference between the fitted simulation and the
                             * same at twice the resolution, in units of each curve's peak (what the
                             * engine's error is on this scene, in the ladder's estimate); NAN: unchecked */
    double engine_shift;    /* check_engine: how far that step would move the fit (linearised), as the
                             * largest shift of a density parameter (scales not counted) in units of its
                             * std at the data's weights; NAN: unchecked, a point without std, log
                             * residuals, a shift that could not be computed, or a stepped fit under
                             * step_only */
    char shift_param[24];   /* the parameter it moves most */
    double check_ms;        /* its time, not in time_ms */
    int check_ahead;        /* 1: the check ran on fit_opts.check_plan (built ahead of the fit) */
    int iterations, evaluations; /* least-squares iterations and model evaluations, all runs */
    double time_ms;
    size_t n_obs;
    double *sim;            /* the fitted simulation at each point, in input order (scales applied) */
    double *scale;          /* the factor applied at each point (1 without scales) */
    int scattering, shadowing; /* the face's model the result has (sim_scattering, sim_shadowing) */
    int scatter_tried;      /* FIT_SCATTER_AUTO: 1, and each model's fit below ([0] single, [1] multiple;
                             * chi2 NAN: that fit failed) */
    double scatter_chi2[2], scatter_bic[2];
} fit_result;

/* Fit the scene's rough face to the observations. scene supplies the sample,
 * the instrument and shadowing; its ndf is ignored. Points of any order are
 * accepted; every value must be >= 0 (pass readings through fit_reading
 * first). Free res with fit_result_free. Deterministic. Returns 0 with res
 * filled (check res->status: a failed fit is a result too, FIT_FAILED with
 * the last family's failure in res->message), or -1 with a message (res
 * then empty) for unusable input: the scene (sim_scene_check's message),
 * fewer than 3 points, a point's angles out of range or its value or std
 * negative or not finite ("point N: ..."), an option out of range (naming
 * it), more than FIT_CURVE_MAX incidences; out of memory; the fitted
 * density's final simulation failing (the simulator's message); or a
 * raised o->cancel ("cancelled"). With o->scattering FIT_SCATTER_AUTO both
 * fits, kept as said at fit_opts (a model whose fit fails loses, and the
 * message says why; both failing: the single-scattering result), with the
 * work of both in iterations, evaluations and time_ms. */
int fit_run(const sim_scene *scene, const fit_obs *obs, size_t n, const fit_opts *o, fit_result *res,
            char *err, size_t errlen);

/* Frees and empties res (safe twice). Never fails. */
void fit_result_free(fit_result *res);

/* The engine's error on a fitted scene: res's density and scales at twice
 * res->engine's resolution on the observation points, against res->sim
 * (see engine_error; step, which may be NULL, gets each point's x2 value
 * times its scale minus res->sim, n values in obs's order), on pre's plan
 * when it suits (then at its resolution, fit_check_plan_new; *ahead,
 * which may be NULL, says which). 0 with *out set, or -1 with a message: no fitted
 * simulation to check (res->sim NULL, or not n points), more than
 * 2 * FIT_CURVE_MAX curves, out of memory, or sim_run's failure. */
int fit_engine_error(const sim_scene *scene, const fit_obs *obs, size_t n, const fit_result *res,
                     const struct fit_check_plan *pre, double *out, double *step, int *ahead, char *err,
                     size_t errlen);

/* The engine check's plan ahead of its fit: 2.2 times the counts of
 * resolution res (resolved, no 0 counts: what the fit is expected to
 * choose, sim_fast_resolve at a running estimate's density, say) on scene (its ndf sets the plan's
 * grading: that density), for any points at the incidences ti[k] (rad).
 * A plan is most of a check's time (0.5 s on the standard plan; on this
 * one, taking the fit's points, a few ms), and it depends on the points
 * only through their incidences, so it can be built while the last
 * incidence is measured. The check then compares with 2 to 2.2 times the
 * fit's resolution, where it builds exactly 2 itself: a finer reference
 * only brings the estimate nearer the true error. 0 with *out, or -1 with
 * a message (sim_plan_new's). */
typedef struct fit_check_plan fit_check_plan;
int fit_check_plan_new(const sim_scene *scene, const sim_fast_opts *res, const double *ti, int k,
                       fit_check_plan **out, char *err, size_t errlen);
/* 1 when the check of a fit with density ndf at resolution res on scene
 * would use pre (the same scene and rules, every count at least twice
 * res's, ndf within the plan's reach), else 0. Never fails. */
int fit_check_plan_suits(const fit_check_plan *pre, const sim_scene *scene, const sim_ndf_spec *ndf,
                         const sim_fast_opts *res);
/* NULL is nothing to free. Never fails. */
void fit_check_plan_free(fit_check_plan *pre);

/* The initial width guess (rad for gauss and cauchy, alpha for beckmann and
 * ggx) from the measured lobe widths, never a fixed constant. Returns 0,
 * or -1 with a message: no curve shows a lobe, family is not one of the
 * table's, or out of memory. */
int fit_guess_width(const sim_scene *scene, const fit_obs *obs, size_t n, sim_ndf_family family, double *width,
                    char *err, size_t errlen);

/* Text name of a status and of a family (the family table's name;
 * "unknown" for a value that is none). Never fail. */
const char *fit_status_name(fit_status s);
const char *fit_family_name(sim_ndf_family f);

/* The number of CPUs this process may run on (its affinity mask, else the
 * CPUs online), at least 1: what fit_opts.threads = 0 means. Never fails. */
int fit_machine_threads(void);

/* The result as a JSON object (model, params {name: {value, std}}, rms,
 * rms_by_curve, hybrid_nodes, iterations, time_ms, status, message, ndf).
 * Returns a malloc'd string, or NULL when out of memory (never a text with
 * parts left out). */
char *fit_result_json(const fit_result *res);

#endif
