/* sim.h - the plate simulator's public interface.
 *
 * A scene (sample, rough surface, instrument, plan) goes in; the predicted
 * BSDF of the whole plate at exactly the planned points comes out, averaged
 * over the detector aperture and the beam divergence as the instrument sees
 * it. The library does no I/O and keeps no global state. Angles are radians
 * here; the CLI converts from degrees. */
#ifndef SIM_SIM_H
#define SIM_SIM_H

#include <stddef.h>

#define SIM_ERRLEN 256
#define SIM_HYBRID_MAX 16

/* The density families; sim/family.h's table says each one's name,
 * parameters, ranges and rules. */
typedef enum {
    SIM_NDF_GAUSS,    /* D ~ exp(-(th-th0)^2 / (2 w^2)), w = sigma */
    SIM_NDF_CAUCHY,   /* D ~ 1 / (1 + ((th-th0)/w)^2), w = gamma */
    SIM_NDF_BECKMANN, /* slope-space alpha = w */
    SIM_NDF_GGX,      /* slope-space alpha = w */
} sim_ndf_family;

/* A microfacet normal density. A hybrid is the base multiplied by
 * exp(c(th)), c the monotone interpolation of node_logmul at node_tilt
 * (increasing), c = 0 at and beyond the last node. n_nodes = 0: pure base. */
typedef struct {
    sim_ndf_family family;
    double width;  /* sigma or gamma in rad (gauss, cauchy); alpha (beckmann, ggx) */
    double theta0; /* rad, gauss and cauchy only */
    int n_nodes;
    double node_tilt[SIM_HYBRID_MAX];   /* rad */
    double node_logmul[SIM_HYBRID_MAX]; /* natural log of the multiplier; last is 0 */
} sim_ndf_spec;

typedef enum { SIM_ROUGH_BACK = 0, SIM_ROUGH_FRONT = 1 } sim_rough_face;
typedef enum { SIM_SIDE_T = 0, SIM_SIDE_R = 1 } sim_side;
typedef enum { SIM_ENGINE_FAST = 0, SIM_ENGINE_MC = 1 } sim_engine;
typedef enum { SIM_SCATTER_SINGLE = 0, SIM_SCATTER_MULTIPLE = 1 } sim_scattering;
/* Height-correlated: 1 / (1 + L(i) + L(o)) for reflection and the Beta
 * function B(1 + L(i), 1 + L(o)) for transmission (Heitz 2014), what the
 * random walk's first order is; separable: 1 / ((1 + L(i)) (1 + L(o))),
 * which ignores that a high facet is unmasked for both directions: lower
 * than the correlated form for reflection (both on one side), higher for
 * transmission (high is seen from above, low from below). */
typedef enum { SIM_SHADOW_OFF = 0, SIM_SHADOW_SEPARABLE = 1, SIM_SHADOW_CORRELATED = 2 } sim_shadowing;

typedef struct {
    double n;          /* refractive index of the plate (> 1) */
    double thickness;  /* mm */
    double absorption; /* bulk absorption coefficient, 1/mm */
    sim_rough_face rough;
    sim_ndf_spec ndf;
    int shadowing;     /* a sim_shadowing: Smith's masking-shadowing of a facet, off, separable G1(i) G1(o)
                        * (the default), or height-correlated */
    int scattering;    /* SIM_SCATTER_SINGLE, or SIM_SCATTER_MULTIPLE: every order between facets (the mc
                        * engine's random walk, sim/walk.h; the fast engine's model of it, sim/ms.h),
                        * whose first order is the correlated form: it needs shadowing
                        * SIM_SHADOW_CORRELATED */
    double detector;   /* angular radius of the detector, rad (0 = point) */
    double divergence; /* half-angle of the beam cone, rad */
} sim_scene;

/* One predicted point. phi rotates the detector out of the plane of
 * incidence (0 for everything an in-plane goniometer measures). */
typedef struct {
    sim_side side;
    double theta_i; /* rad, [0, pi/2) */
    double theta_s; /* rad, (-pi/2, pi/2), signed as in DESIGN.md section 3 */
    double phi;     /* rad */
} sim_point;

/* The rule codes of a detector aperture or beam cone (sim_fast_opts's
 * det_rule and beam_rule): the centre alone, a degree-5 rule of 7 nodes,
 * or k rings of Gauss-Legendre in area (code 10 k); 0 chooses. */
enum { SIM_CAP_AUTO = 0, SIM_CAP_CENTRE = 1, SIM_CAP_DEG5 = 7 };
#define SIM_CAP_RINGS(k) (10 * (k))

/* Whether the path-series engine splats a lobe onto the glass grid (which
 * keeps a narrow lobe's energy) or samples it at the nodes. */
typedef enum { SIM_SPLAT_OFF = -1, SIM_SPLAT_AUTO = 0, SIM_SPLAT_ON = 1 } sim_splat;

/* Resolution of the fast engine; 0 in a field means "choose from the scene".
 * Fixing it keeps the model smooth in the ndf parameters (a fit does). */
typedef struct {
    int n_mu;      /* glass directions per half-range, split at the critical angle */
    int n_phi;     /* azimuth samples on [0, pi] for the Fourier kernels */
    int n_out;     /* output polar-angle grid for multiply scattered light */
    int n_tilt;    /* facet-tilt nodes per panel for the last scattering */
    int det_rule;  /* detector aperture rule: SIM_CAP_CENTRE, SIM_CAP_DEG5 or SIM_CAP_RINGS(k) */
    int beam_rule; /* beam cone rule, same coding */
    double tol;    /* energy left when path orders stop (default 1e-6) */
    sim_splat splat; /* the path-series engine: splat (narrow lobes) or sample; auto by the lobe */
    int n_psi;     /* facet azimuth nodes per ring over [0, pi] */
    int orders;    /* 1: the first scattering alone, in closed form (a quick approximation: a fit's
                    * start; with multiple scattering its lobe left out too); 0: every path order */
    double scale;  /* > 0: every count of the defaults times this (a resolution ladder, a fit's
                    * coarse pass), before the non-zero counts above; 0: 1 */
    int threads;   /* a plan's rows built on this many threads (0: one), its seeds and points on
                    * one more beside them; the plan is the same */
} sim_fast_opts;

typedef struct {
    sim_engine engine;
    sim_fast_opts fast;
    long samples;       /* mc: photons per incidence (default 200000) */
    unsigned long seed; /* mc */
} sim_opts;

/* Energy bookkeeping of one incidence, as fractions of the incident power. */
typedef struct {
    double theta_i;
    double r, t, absorbed, lost; /* lost: single-scattering loss of the face */
    int orders;                  /* path orders followed */
} sim_energy;

typedef struct {
    size_t n;
    double *bsdf; /* 1/sr, not cosine-weighted, one per point */
    double *std;  /* mc: standard error per point; fast: NULL */
    size_t n_energy;
    sim_energy *energy; /* one per distinct incidence, in plan order */
} sim_result;

/* Check a scene for values outside their physical range. Returns 0, or -1
 * with a one-line message naming the offending setting (n, thickness,
 * absorption, rough face, detector, divergence); the ndf is not checked
 * here (sim_ndf_init does). */
int sim_scene_check(const sim_scene *s, char *err, size_t errlen);

/* Check points for angles outside their range (incidence [0, 90),
 * scattering (-90, 90), phi finite, side T or R). Returns 0, or -1 with
 * "point N: ..." (N from 1). */
int sim_points_check(const sim_point *p, size_t n, char *err, size_t errlen);

/* Predict the plate's BSDF at the n points. Fills res (free with
 * sim_result_free). Returns 0, or -1 with a message (res then empty): the
 * scene (sim_scene_check's message), a point out of range ("point N:
 * ..."), the density (sim_ndf_init's), more than 64 incidences (fast
 * engine), a resolution too fine for the engine's grids, a path series
 * that diverges or does not converge (without shadowing the message says
 * to turn it on), out of memory, or an internal error naming a point; never
 * NaN values. */
int sim_run(const sim_scene *s, const sim_opts *o, const sim_point *pts, size_t n,
            sim_result *res, char *err, size_t errlen);

/* Frees and empties res (safe twice). Never fails. */
void sim_result_free(sim_result *res);

/* The fast engine's resolution for this scene (the defaults sim_run uses).
 * Never fails. */
sim_fast_opts sim_fast_defaults(const sim_scene *s);

/* The resolution sim_run uses with user's settings: the defaults, with
 * user's non-zero fields on top. Never fails. */
sim_fast_opts sim_fast_resolve(const sim_scene *s, const sim_fast_opts *user);

/* The fast engine as a plan (everything that does not depend on the
 * density: grids, facet quadratures of every kernel row, the points'
 * detector and beam nodes) and an evaluation of one density. The scene's
 * own ndf sets the tilt range and grading of the plan's quadratures: a
 * density far from it loses accuracy. Returns 0 with *out, or -1 with a
 * message (*out NULL): the scene (sim_scene_check's message; multiple
 * scattering of a lobe narrow enough for the path-series engine, which
 * does not model it), a point out
 * of range (sim_points_check's), more than 64 incidences, the scene's density
 * (sim_ndf_init's; a plan of the path-series engine or of the first
 * scattering alone tells it at evaluation), a resolution too fine for the
 * engine's grids, or out of memory. */
typedef struct sim_plan sim_plan;
int sim_plan_new(const sim_scene *s, const sim_point *pts, size_t n, const sim_fast_opts *res, sim_plan **out,
                 char *err, size_t errlen);
/* bsdf[n] in the caller's point order; energy (NULL, or one per distinct
 * incidence, in increasing incidence) gets the equivalent path orders.
 * Returns 0, or -1 with a message (bsdf and energy untouched): the density
 * (sim_ndf_init's), a path series that diverges (spectral radius >= 1, or
 * at an incidence for the path-series engine; without shadowing the
 * message says to turn it on), out of memory, or an internal error (a
 * plan of sim_run's one-evaluation path given another density). */
int sim_plan_eval(const sim_plan *p, const sim_ndf_spec *ndf, double *bsdf, sim_energy *energy, char *err,
                  size_t errlen);
/* The same on this many threads (1 to 16; outside: the nearest), the same
 * values bit for bit: the azimuthal modes and then the points shared among
 * them (a path-series plan evaluates on one). A thread that cannot start
 * costs only time. Fails as sim_plan_eval. */
int sim_plan_eval_on(const sim_plan *p, int threads, const sim_ndf_spec *ndf, double *bsdf, sim_energy *energy,
                     char *err, size_t errlen);
/* Frees what the plan owns (a plan from sim_plan_points: its points, not
 * its base's rows). NULL is nothing to free. Never fails. */
void sim_plan_free(sim_plan *p);

/* A plan of other points on base's grids and rows (no row is built again:
 * a few milliseconds where a plan takes 100): every point's incidence
 * must be one of base's (the glass grid is split where each incidence's
 * seed turns totally reflecting), and light leaving through the rough
 * face no more oblique than base's points reached (its air grid ends
 * there: base points at +-89.9 deg on both sides serve any). Evaluates
 * exactly as a plan built for these points together with base's (a
 * path-series plan, which keeps only its points: as one of these). It
 * borrows base, which must outlive it. Returns 0 with *out, or -1 with a
 * message: a point out of range (sim_points_check's), a point base cannot serve ("point N: incidence ... is not one
 * of the plan's", "... exit angle ... beyond the plan's"), a base from
 * sim_run's one-evaluation path or itself borrowed (an internal error), or
 * out of memory. */
int sim_plan_points(const sim_plan *base, const sim_point *pts, size_t n, sim_plan **out, char *err,
                    size_t errlen);

/* 1 when density ndf is still within the plan's reach (the resolution
 * that would be chosen for it is nowhere finer than the plan's, and its
 * tilt scale within 25 % of the plan's own), else 0: build a new plan for
 * it. Never fails (an invalid density is sim_plan_eval's to refuse). */
int sim_plan_suits(const sim_plan *p, const sim_ndf_spec *ndf);

/* A hybrid density's log multiplier at tilt th (rad), as the density uses
 * it (0 beyond the table, and without one). Never fails. */
double sim_ndf_logmul(const sim_ndf_spec *s, double th);

/* Parse an ndf SPEC (angles in degrees) as documented in the README:
 * FAMILY:WIDTH=W[,theta0=D] with the family table's names, width
 * parameters and ranges (gauss:sigma=D[,theta0=D] | cauchy:gamma=D[,theta0=D]
 * | beckmann:alpha=A | ggx:alpha=A), or hybrid:BASE;T1:L1,T2:L2,...
 * Returns 0, or -1 with a message (*out untouched): an empty spec, an
 * unknown family (listing the table's), a parameter the family has not
 * (listing its own), an item not key=number, the width missing or a value
 * out of range (with the range), a hybrid without ;NODES, a node not
 * TILT:LOGMULT, nodes not increasing within [0, 90) deg or |log
 * multiplier| > 50, fewer than 2 or more than SIM_HYBRID_MAX nodes, or a
 * last log multiplier not 0. */
int sim_ndf_parse(const char *spec, sim_ndf_spec *out, char *err, size_t errlen);

/* The typical facet tilt of a density (rad): the family table's tilt_scale
 * (sigma or gamma, atan(alpha)), or narrower where a hybrid table changes
 * fast (node spacing over the change of log multiplier). Resolution choices
 * scale with it. A family not in the table: its width. Never fails. */
double sim_ndf_tilt_scale(const sim_ndf_spec *s);

/* The tilt over which log D changes by 1 (rad): the family's tilt scale,
 * or a hybrid table's node spacing over its change of log multiplier,
 * without sim_ndf_tilt_scale's floor at the spacing: a flat table over
 * fine nodes is no narrower than its base. The glass grid and the
 * azimuthal modes follow this one (the detector and beam rules, which see
 * the table's kink at normal, and the tilt panels the other). Never
 * fails. */
double sim_ndf_slope_scale(const sim_ndf_spec *s);

/* Write spec back in the same syntax (degrees). Never fails: cut to len
 * (terminated when len > 0); a family not in the table writes "unknown". */
void sim_ndf_format(const sim_ndf_spec *s, char *buf, size_t len);

/* Standard scene of the README (n 1.5, 2 mm, back rough, gauss 10 deg...).
 * Never fails. */
void sim_scene_default(sim_scene *s);

/* The names of a sim_shadowing ("off", "separable", "correlated") and of a
 * sim_scattering ("single", "multiple"), as the CLI and the files say them;
 * "unknown" for any other value. Never fail. */
const char *sim_shadowing_name(int shadowing);
const char *sim_scattering_name(int scattering);

#endif
