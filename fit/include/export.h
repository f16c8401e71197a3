/* export.h - the fitted rough face alone (not the plate) as BSDF tables that
 * optical design software imports, and the in-plane curves as CSV.
 *
 * Directions, for light arriving from the air side ("air", the face's
 * outside) or from the glass side ("glass"): the incident direction lies at
 * azimuth 0 on the arriving side; reflection stays on that side and
 * transmission crosses. Tables are in specular coordinates: the radial
 * angle r from the specular direction (the mirror direction for BRDF, the
 * refracted one for BTDF, grazing where light cannot refract) and the
 * azimuth a about it, a = 0 pointing from the specular direction toward the
 * face normal on that side and increasing counter-clockwise seen from
 * outside the face; the in-plane half is a in [0, 180] (bilateral symmetry).
 * All contents go into buffers; the caller writes the files. */
#ifndef FIT_EXPORT_H
#define FIT_EXPORT_H

#include "buf.h"
#include "fit.h"
#include "geom.h"
#include "rough.h"

typedef struct {
    sim_ndf ndf;
    sim_rough rough;
    double width; /* the narrowest lobe of the face, rad, for grading grids */
    struct sim_ms_s *ms; /* fit_face_multiple's: the multiply scattered lobe (NULL: single scattering) */
} fit_face;

typedef enum { FIT_FROM_AIR = 0, FIT_FROM_GLASS = 1 } fit_from;
typedef enum { FIT_BRDF = 0, FIT_BTDF = 1 } fit_scatter;

/* Prepare the face of index n with density spec in place (it points into
 * itself: do not copy it). 0, or -1 with a message: n outside (1, 5]
 * (sim_scene_check's range), or sim_ndf_init's (a family not in the
 * table, a parameter out of range, a density that cannot be normalised). */
int fit_face_init(fit_face *f, const sim_ndf_spec *spec, double n, int shadowing, char *err, size_t errlen);
/* Give the face its multiply scattered lobe (sim/ms.h) on top of single
 * scattering: its BSDF, tables and TIS then have it, as a fit with
 * multiple scattering modelled it. 0, or -1 with a message (shadowing off,
 * out of memory). */
int fit_face_multiple(fit_face *f, char *err, size_t errlen);
/* The face a fit result models: its density, its shadowing and, when it
 * was fitted with multiple scattering, the lobe (fit_face_init and
 * fit_face_multiple). Fails as they do (f then needs no free). */
int fit_face_of(fit_face *f, const fit_result *r, double n, char *err, size_t errlen);
/* "scattering single, shadowing separable" and so on: what the face
 * models, for the files' headers. Never fails. */
const char *fit_face_model(const fit_face *f, char *buf, size_t len);
/* Never fails (safe after a failed fit_face_init). */
void fit_face_free(fit_face *f);

/* The specular direction for incidence ti (rad) and the offset of its polar
 * angle from ti (negative when refraction bends toward the normal). Never
 * fails: beyond the critical angle the specular direction is grazing. */
double fit_specular_offset(const fit_face *f, fit_from from, fit_scatter type, double ti);

/* The outgoing direction at (r, a) about the specular direction, in the
 * face frame (+z into the air); the incident light arrives along
 * fit_incident(from, ti). Neither fails. */
sim_vec fit_outgoing(const fit_face *f, fit_from from, fit_scatter type, double ti, double r, double a);
sim_vec fit_incident(fit_from from, double ti);

/* The specular frame of one incidence, worked out once for the many
 * directions of a table or a TIS: the specular direction s, u from it
 * toward the normal, v = s x u, the incident direction, and whether the
 * light goes out on the air side. fit_frame_dir is the direction at
 * (r, a) from their cosines and sines (what fit_outgoing returns);
 * fit_frame_bsdf the face's BSDF toward it (as fit_face_bsdf). Cannot
 * fail. */
typedef struct {
    sim_vec s, u, v, wi;
    int up;
} fit_frame;
void fit_face_frame(const fit_face *f, fit_from from, fit_scatter type, double ti, fit_frame *fr);
sim_vec fit_frame_dir(const fit_frame *fr, double cr, double sr, double ca, double sa);
double fit_frame_bsdf(const fit_face *f, const fit_frame *fr, sim_vec wo);

/* BSDF of the face alone (1/sr) for that geometry; 0 outside the
 * hemisphere of the scatter type. Never fails. */
double fit_face_bsdf(const fit_face *f, fit_from from, fit_scatter type, double ti, double r, double a);

/* The value a table holds: the BSDF, and 0 below FIT_VALUE_MIN (1/sr; over
 * the whole hemisphere that carries less than 1e-8 of the light), which
 * keeps the far tails of narrow lobes short. The files print it with six
 * significant digits (printf's "%.6g", by fit_buf_value). */
#define FIT_VALUE_MIN 1e-9
/* Never fails. */
double fit_face_table_value(const fit_face *f, fit_from from, fit_scatter type, double ti, double r, double a);
/* The same toward wo in a frame (fit_face_frame). Cannot fail. */
double fit_frame_table_value(const fit_face *f, const fit_frame *fr, sim_vec wo);

/* Total integrated scatter: integral of BSDF |cos theta_o| over the
 * outgoing hemisphere, by its own quadrature over facet normals split at
 * the integrand's kinks (not the table's grid): within 1e-5 of it
 * (test_export measures 2e-6 against an adaptive cubature). Never fails. */
double fit_face_tis(const fit_face *f, fit_from from, fit_scatter type, double ti);

/* The tables' grids (rad), chosen so that a reader's linear interpolation
 * integrates to the model's TIS within 0.2 % in every block (grid.c says
 * how): incidences 0..85 by 5, 87, 89, 89.5, and from the glass the
 * critical angle and 0.5, 1, 2, 4 deg either side; radial angles 0..rmax
 * graded from the lobe width; azimuths 0..180 graded from the facet tilt.
 * Return the counts; arrays hold at least FIT_GRID_MAX. Never fail: a
 * grid that would be longer is cut at FIT_GRID_MAX. */
#define FIT_GRID_MAX 512
int fit_grid_incidence(const fit_face *f, fit_from from, double *v);
int fit_grid_radial(const fit_face *f, fit_from from, double rmax, double *v);
int fit_grid_azimuth(const fit_face *f, fit_from from, double *v);

/* One scatter type's table for light from one side: the grids and the
 * values (fit_face_table_value) at v[(i * na + a) * nr + r]. Radial nodes
 * that are 0, with both neighbours, in every row are left out: they change
 * no interpolated value. */
typedef struct {
    int ni, nr, na;
    double inc[FIT_GRID_MAX], rad[FIT_GRID_MAX], az[FIT_GRID_MAX];
    double *v;
} fit_table;

/* The table at incidences inc[0..ni) (rad; more than FIT_GRID_MAX are cut)
 * out to radial angle rmax. 0, or -1 when out of memory (nothing to free
 * then). */
int fit_table_build(const fit_face *f, fit_from from, fit_scatter type, const double *inc, int ni, double rmax,
                    fit_table *t);
/* Never fails (safe twice). */
void fit_table_free(fit_table *t);

/* SSDD (libbsdf's open format, version 0.2): a BRDF and a BTDF block for
 * light arriving from one side, monochrome, specular coordinate system,
 * SOURCE_TYPE generated. date is YYYY-MM-DD. Its one failure, out of
 * memory (for a table or the text), sets out->oom: the file is
 * incomplete. */
void fit_export_ssdd(const fit_face *f, fit_from from, const char *name, const char *date, fit_buf *out);

/* Zemax OpticStudio tabular BSDF: one file per side and scatter type,
 * PlaneSymmetrical, Monochrome, one TIS line per incidence block, radial
 * angles out to 180 deg. AngleOfIncidence is the specular angle, as Zemax
 * defines it (for BTDF the refracted angle). Its one failure, out of
 * memory, sets out->oom: the file is incomplete. */
void fit_export_zemax(const fit_face *f, fit_from from, fit_scatter type, const char *date, fit_buf *out);

/* The measured and simulated in-plane curves side by side, as CSV:
 * side,theta_i,theta_s,measured,simulated,std (degrees). Its one failure,
 * out of memory, sets out->oom; a result without a simulation (res->sim
 * NULL: a failed fit) gives the header line alone. */
void fit_export_curves(const fit_obs *obs, size_t n, const fit_result *res, fit_buf *out);

#endif
