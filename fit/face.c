/* face.c - the fitted rough face on its own: the geometry of the export
 * tables (specular coordinates) and its BSDF there (its total integrated
 * scatter is in face_tis.c, the grids and the tables in grid.c). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "export.h"
#include "ms.h"

int fit_face_init(fit_face *f, const sim_ndf_spec *spec, double n, int shadowing, char *err, size_t errlen)
{
    memset(f, 0, sizeof *f);
    if (!(n > 1.0) || !(n <= 5.0)) { /* sim_scene_check's range: n = 1 has no critical angle, NaN none at all */
        snprintf(err, errlen, "n = %g out of range (1, 5]", n);
        return -1;
    }
    if (sim_ndf_init(&f->ndf, spec, shadowing, err, errlen))
        return -1;
    f->rough.ndf = &f->ndf;
    f->rough.n = n;
    /* reflection turns by twice the tilt, refraction inside the glass by
     * (n - 1) / n of it: grade for the narrower */
    f->width = f->ndf.tilt_scale * fmin(2.0, (n - 1.0) / n);
    return 0;
}

int fit_face_multiple(fit_face *f, char *err, size_t errlen)
{
    sim_ms *ms = malloc(sizeof *ms);
    if (!ms) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    if (sim_ms_init(ms, &f->ndf, f->rough.n, err, errlen)) {
        free(ms);
        return -1;
    }
    free(f->ms);
    f->ms = ms;
    return 0;
}

int fit_face_of(fit_face *f, const fit_result *r, double n, char *err, size_t errlen)
{
    if (fit_face_init(f, &r->ndf, n, r->shadowing, err, errlen))
        return -1;
    if (r->scattering == SIM_SCATTER_MULTIPLE && fit_face_multiple(f, err, errlen)) {
        fit_face_free(f);
        return -1;
    }
    return 0;
}

const char *fit_face_model(const fit_face *f, char *buf, size_t len)
{
    snprintf(buf, len, "scattering %s, shadowing %s", sim_scattering_name(f->ms ? SIM_SCATTER_MULTIPLE : SIM_SCATTER_SINGLE),
             sim_shadowing_name(f->ndf.shadowing));
    return buf;
}

void fit_face_free(fit_face *f)
{
    sim_ndf_free(&f->ndf);
    free(f->ms);
    f->ms = NULL;
}

sim_vec fit_incident(fit_from from, double ti)
{
    return sim_v(sin(ti), 0.0, from == FIT_FROM_AIR ? cos(ti) : -cos(ti));
}

/* Polar angle of the specular direction (from the normal on its side). */
static double specular_polar(const fit_face *f, fit_from from, fit_scatter type, double ti)
{
    if (type == FIT_BRDF)
        return ti;
    double n = f->rough.n, s = from == FIT_FROM_AIR ? sin(ti) / n : n * sin(ti);
    return s >= 1.0 ? 0.5 * M_PI : asin(s); /* beyond the critical angle: grazing */
}

double fit_specular_offset(const fit_face *f, fit_from from, fit_scatter type, double ti)
{
    return specular_polar(f, from, type, ti) - ti;
}

/* +1 when the outgoing light is on the air side. */
static int out_up(fit_from from, fit_scatter type)
{
    return (from == FIT_FROM_AIR) == (type == FIT_BRDF);
}

void fit_face_frame(const fit_face *f, fit_from from, fit_scatter type, double ti, fit_frame *fr)
{
    double ts = specular_polar(f, from, type, ti);
    fr->up = out_up(from, type);
    double z = fr->up ? 1.0 : -1.0;
    fr->s = sim_v(-sin(ts), 0.0, z * cos(ts));
    sim_vec nrm = sim_v(0.0, 0.0, z);
    /* u: from the specular direction toward the normal; at normal
     * incidence its limit, +x */
    sim_vec u = sim_add(nrm, sim_scale(fr->s, -sim_dot(nrm, fr->s)));
    fr->u = sim_norm(u) > 1e-12 ? sim_unit(u) : sim_v(1.0, 0.0, 0.0);
    fr->v = sim_cross(fr->s, fr->u);
    fr->wi = fit_incident(from, ti);
}

sim_vec fit_frame_dir(const fit_frame *fr, double cr, double sr, double ca, double sa)
{
    return sim_add(sim_scale(fr->s, cr), sim_add(sim_scale(fr->u, sr * ca), sim_scale(fr->v, sr * sa)));
}

double fit_frame_bsdf(const fit_face *f, const fit_frame *fr, sim_vec wo)
{
    if ((fr->up ? wo.z : -wo.z) <= 1e-12)
        return 0.0;
    return sim_rough_bsdf(&f->rough, fr->wi, wo) + (f->ms ? sim_ms_bsdf(f->ms, fr->wi, wo) : 0.0);
}

sim_vec fit_outgoing(const fit_face *f, fit_from from, fit_scatter type, double ti, double r, double a)
{
    fit_frame fr;
    fit_face_frame(f, from, type, ti, &fr);
    return fit_frame_dir(&fr, cos(r), sin(r), cos(a), sin(a));
}

double fit_face_bsdf(const fit_face *f, fit_from from, fit_scatter type, double ti, double r, double a)
{
    fit_frame fr;
    fit_face_frame(f, from, type, ti, &fr);
    return fit_frame_bsdf(f, &fr, fit_frame_dir(&fr, cos(r), sin(r), cos(a), sin(a)));
}

double fit_frame_table_value(const fit_face *f, const fit_frame *fr, sim_vec wo)
{
    double v = fit_frame_bsdf(f, fr, wo);
    return v < FIT_VALUE_MIN ? 0.0 : v;
}

double fit_face_table_value(const fit_face *f, fit_from from, fit_scatter type, double ti, double r, double a)
{
    fit_frame fr;
    fit_face_frame(f, from, type, ti, &fr);
    return fit_frame_table_value(f, &fr, fit_frame_dir(&fr, cos(r), sin(r), cos(a), sin(a)));
}
