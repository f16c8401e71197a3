/* sim_plan.h - the fast engine as a plan and an evaluation (internal to sim/).
 *
 * A plan holds everything that does not depend on the density: the glass
 * and air grids, the facet-space quadratures of every kernel row with the
 * geometry folded in (so a row is a sum over tilt rings of D(ring) times a
 * stored block), the seed quadratures, and per point its detector and
 * beam nodes. An evaluation takes one density: D on the rings, G1 on the
 * grids, the kernel assembled, one LU per azimuthal mode, and per
 * incidence one solve; the points read the solution. */
#ifndef SIM_PLAN_H
#define SIM_PLAN_H

#include "plate.h"
#include "quad.h"

#define PLAN_NMAX 512 /* glass or air nodes */
#define PLAN_MODES 256 /* azimuthal modes at most (M + 1) */
#define PLAN_TAIL 1e-12 /* tilt panels where D is below this of its peak get 2 rings */
#define PLAN_PANELS 96
#define PLAN_RINGS 1024
#define PLAN_THREADS 16 /* the most a plan's rows are built on */
/* Lobes narrower (tilt scale) go to the path-series engine, which splats
 * them onto its grid; from here on the plan is the more accurate of the
 * two (cauchy gamma 1.77 deg: 0.04 % of peak against 3.6 %; gauss sigma
 * 1 deg: 0.32 % against 0.72 %, measured against x2 and mc) */
#define PLAN_NARROWEST (0.9 * M_PI / 180.0)
/* A rough front's (as plan_lobe_scale): measured against the reference
 * solver, alpha 0.3 (2.8 deg here) and 0.2 (1.9 deg) 0.1 to 0.5 % of peak
 * in 10 to 30 ms against the path series' 0.6 to 0.9 % in 100 to 150 ms;
 * alpha 0.1 (0.95 deg) 1 to 4 % against 0.25 % */
#define PLAN_NARROWEST_FRONT (1.5 * M_PI / 180.0)
/* Glass fields narrower (sim/plan.c field_scale) need more glass nodes:
 * a rough back's in a band at the critical angle, a rough front's
 * everywhere. */
#define PLAN_BAND_FROM (3.0 * M_PI / 180.0)

/* A grid of polar angles in panels, each Gauss-Legendre through a map
 * flat at the panel's kinked ends (a square-root kink there is smooth in
 * the panel variable); fields on it are interpolated by 4 points of a
 * panel, or across a panel end where the field is smooth. */
typedef struct {
    int n, np;
    double th[PLAN_NMAX], mu[PLAN_NMAX], s[PLAN_NMAX]; /* angle, cosine, panel variable */
    double w[PLAN_NMAX];                               /* quadrature weight in mu (d omega = 2 pi ... dmu) */
    double pa[PLAN_PANELS], pb[PLAN_PANELS];
    int kind[PLAN_PANELS];   /* which ends are kinks (plan_grid.c) */
    int joined[PLAN_PANELS]; /* 1: the field is smooth across the panel's upper end */
    int pstart[PLAN_PANELS + 1];
} plan_grid;

/* Kernel or exit row storage: per (row, ring) a block of modes x nodes
 * [j0, j0 + len). */
typedef struct {
    double t, ct;  /* the ring's tilt, its cosine */
    int j0, len;
    size_t off;    /* mode m's len values at its store + m * that store's stride + off */
} plan_block;

typedef struct {
    int nb;        /* rings */
    plan_block *b;
    size_t q0;     /* its first block's place among every row's, in row order */
} plan_row;

typedef struct {
    double ti;
    int n_pts;     /* points of this incidence */
    sim_vec wi;    /* the central beam's first arrival at the rough face (Walter's wi) */
    double e0;     /* irradiance arriving there per unit incident */
    size_t seed0;  /* its seed nodes: seed_at[seed0 + j] .. per glass node j */
} plan_inc;

/* A closed-form BSDF value as the density sees it: c D(th) G2(ta, tb)
 * (ta, tb the polar angles of the two directions; c the geometry, the
 * weights and whatever multiplies it; G2 as sim_ndf_g2). */
typedef struct {
    double th, ta, tb, c;
    double ca, cb, ct; /* cos ta, cos tb, cos th */
    int same;          /* both directions on one side (reflection): correlated shadowing's form */
} plan_term;

/* How a point reads the multiply scattered light, and its closed forms. */
typedef struct {
    size_t t0, nt;       /* its first-order terms */
    int glass;           /* 1: leaves through the polished face (glass grid), 0: the rough face (air grid) */
    int j0;              /* interpolation on that grid */
    double lw[4], phi, exit;
    double pole;         /* >= 0: inside the grid's first node, sin th / sin th_1 (modes m > 0 go like its power) */
    double delta;        /* the polished face's delta, density-free */
    sim_vec leave;       /* leaving through the rough face: the centre direction there (local; z 0: not) */
} plan_pt;

struct sim_plan {
    const sim_plan *base; /* sim_plan_points: rows, store, shape and gl are base's, not its own */
    int v1;              /* the path-series engine (engine_fast.c) does this scene: the plan keeps only its points */
    int first;           /* the first scattering only (res.orders 1): the points' terms, nothing else */
    sim_scene scene;     /* its ndf: the density the quadratures were adapted to */
    sim_fast_opts res, user; /* resolved, and as asked */
    double n, muc;
    plan_grid g;         /* glass polar angles */
    /* Cosines of the glass angles where the field's interpolation kinks
     * or jumps (g's unjoined panel ends, the critical angle among them):
     * a row splits its integrals where its generated direction crosses one. */
    double kmu[PLAN_PANELS];
    int nkmu;
    plan_grid a;         /* air polar angles (light leaving through the rough face) */
    int M;               /* highest azimuthal mode */
    plan_row *rows;      /* g.n kernel rows, then a.n exit rows */
    /* The rows' blocks, one store per thread that built them (rows t,
     * t + n_store, ...), each mode after mode: a mode's matrices are
     * assembled from n_store runs. Float: the evaluation is bound by
     * reading them. */
    float *store[PLAN_THREADS];
    size_t store_stride[PLAN_THREADS]; /* one mode's values in that store: its blocks' len, summed */
    int n_store;
    size_t n_blocks;     /* every row's blocks */
    int nseed;           /* seed azimuth nodes over [0, pi] */
    int n_inc;
    plan_inc inc[64];
    sim_point *pts;      /* the points, in plan order (sorted by incidence) */
    size_t *order;       /* plan position -> caller's index */
    size_t n_pts;
    sim_cap det, beam;
    sim_cap det_mid, beam_mid; /* build_caps: for points whose facets tilt within (mid_from, far_from) */
    sim_cap det_far, beam_far; /* ... and beyond far_from */
    double mid_from, far_from; /* a hybrid table's second and last node, or INFINITY: det and beam everywhere */
    int zone_rule[4];    /* the rule codes of det_mid, beam_mid, det_far, beam_far */
    sim_ndf shape;       /* the plan's density, prepared (tilt panels) */
    /* seed nodes: per incidence, per glass node, nodes in phi */
    size_t *seed_at;     /* n_inc * g.n + 1 offsets into seed */
    plan_term *seed;     /* ta = the incidence's wi, tb = the node */
    double *seed_c1;     /* cos of each seed node's azimuth */
    size_t n_seed;
    /* per point (plan order) */
    plan_pt *pt;
    plan_term *term;
    size_t n_term;
    int direct;          /* evaluated for the scene's own density only: A and T kept, not the rows */
    double *Ad, *Td;
    double G[PLAN_NMAX]; /* direct: G1 at the glass nodes */
    double *G2;          /* direct with correlated shadowing: plan_g2_new's */
    sim_gl_table *gl;    /* Gauss-Legendre rules on [0, 1] */
    int nbt;             /* the density's tilt panels: breaks */
    double bt[64];
    double dpeak;        /* D's largest value on the panels' nodes and ends */
};

/* ---- grids (plan_grid.c) ---- */

/* Where a panel ends: at a kink of the field (square-root behaviour, the
 * panel's nodes cluster there), at a jump (the panel just ends), or where
 * only the node density changes (the field is smooth across: its
 * interpolation may take nodes from both sides). */
typedef enum { PLAN_BREAK_KINK, PLAN_BREAK_JUMP, PLAN_BREAK_SOFT } plan_break_kind;
typedef struct {
    double th;
    plan_break_kind kind;
} plan_break;

/* A range of a grid with its own node density: total nodes per pi/2. */
typedef struct {
    double lo, hi, total;
} plan_band;

/* Panels between the sorted breaks in [lo, hi] (breaks outside ignored,
 * closer than min_gap merged), about total nodes over [0, pi/2] spread by
 * width, at least 4 per panel; a band, if one is given, ends in soft
 * breaks of its own and has band->total in its panels. 0, or -1 when the
 * grid would be too large. */
int plan_grid_build(plan_grid *g, double lo, double hi, const plan_break *breaks, int nbreaks, int total,
                    const plan_band *band);

/* 4-point Lagrange weights at polar angle th: in its panel's variable
 * within the panel's nodes, in the angle across a joined end (a panel's
 * outermost node is not its end: no extrapolation where the field goes
 * on smoothly); returns the first node. */
int plan_grid_weights(const plan_grid *g, double th, double *lw);

/* ---- facet geometry (plan_facet.c) ---- */

/* Walter's BSDF (rough.c) without D and the two G1. */
double plan_geo_factor(double n, sim_vec wi, sim_vec wo, sim_vec h);

/* Facet nodes seen from an in-plane output wo (wo.y = 0): on the rings
 * of the plan's tilt nodes, azimuth [0, pi] (mirror weight 2) split at
 * every kink of the integrand: facet-level total reflection (glass side)
 * or the facet's horizon (air side), the generated direction at the
 * polished face's critical cosine and at the glass horizon. */
typedef struct {
    sim_vec h;
    double w;
    int ring;
} plan_fnode;
int plan_facet_nodes(const sim_plan *p, sim_vec wo, const double *tilt, const double *tw, int rings, int kpsi,
                     plan_fnode *out, int max);

/* ---- build and evaluation (plan.c, plan_eval.c) ---- */

/* The glass field's lobe width as the tilt scale of a rough back's
 * equivalent (the defaults and the thresholds judge by it). */
double plan_lobe_scale(const sim_scene *s);

/* The scene is done by the path-series engine (a glass field under
 * PLAN_NARROWEST, a rough front's under PLAN_NARROWEST_FRONT). */
int plan_needs_v1(const sim_scene *s);

/* A plan for one evaluation of the scene's own density (sim_run): the
 * kernel is summed as the rows are built, nothing stored per ring. */
int sim_plan_direct(const sim_scene *s, const sim_point *pts, size_t n, const sim_fast_opts *res, sim_plan **out,
                    char *err, size_t errlen);

/* ---- shadowing (plan_eval.c) ---- */

/* The rows' shadowing against the glass nodes with correlated shadowing
 * (it does not factor into a row's G1 times a column's): G2[i * g.n + j]
 * of row i (a glass row: reflection, an air row: transmission) and glass
 * node j, from G1 at the glass nodes (G) and d's at the air nodes. A new
 * array (free it), or NULL when out of memory. */
double *plan_g2_new(const sim_plan *p, const sim_ndf *d, const double *G);

#endif
