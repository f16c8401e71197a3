/* export_ssdd.c - the rough face as an SSDD file (libbsdf's open tabular
 * format, version 0.2, doc/SsddFileFormatSpecification.md): a BRDF and a
 * BTDF block for light arriving from one side, monochrome, in the specular
 * coordinate system with bilateral symmetry; the BTDF's PARAM4 offsets put
 * each incidence's radial grid on its refracted direction. */
#include <math.h>

#include "export.h"

#define DEG (M_PI / 180.0)

static void list(fit_buf *out, const char *key, const double *v, int n, double unit)
{
    fit_buf_printf(out, "%s", key);
    for (int k = 0; k < n; k++)
        fit_buf_printf(out, " %.10g", v[k] / unit);
    fit_buf_printf(out, "\n");
}

static void block(const fit_face *f, fit_from from, fit_scatter type, const char *name, const char *date,
                  fit_buf *out)
{
    fit_table t; /* about 12 KB of grids, the values on the heap */
    double inc[FIT_GRID_MAX], off[FIT_GRID_MAX];
    int ni = fit_grid_incidence(f, from, inc);
    if (fit_table_build(f, from, type, inc, ni, M_PI, &t)) {
        out->oom = 1;
        return;
    }
    fit_buf_printf(out, "\nDATA_TYPE %s\nCOLOR_MODEL monochrome\nPARAM_TYPE specular_coordinate_system\n"
                        "REDUCTION_TYPE bilateral_symmetry\n", type == FIT_BRDF ? "brdf" : "btdf");
    list(out, "PARAM0_LIST", t.inc, t.ni, DEG);
    list(out, "PARAM2_LIST", t.rad, t.nr, DEG);
    list(out, "PARAM3_LIST", t.az, t.na, DEG);
    if (type == FIT_BTDF) {
        for (int i = 0; i < t.ni; i++)
            off[i] = fit_specular_offset(f, from, type, t.inc[i]);
        list(out, "PARAM4_LIST", off, t.ni, DEG);
    }
    fit_buf_printf(out, "NAME %s\nSOURCE_TYPE generated\nDEVICE goniolab (fitted microfacet model)\n"
                        "CREATION_DATE %s\nDATA ascii\n", name, date);
    /* index = p0 + N0 (N1 = 1) p2 ... : incidence varies fastest */
    for (int a = 0; a < t.na; a++) {
        fit_buf_printf(out, "# PARAM3: %g\n", t.az[a] / DEG);
        for (int r = 0; r < t.nr; r++)
            for (int i = 0; i < t.ni; i++)
                fit_buf_value(out, t.v[((size_t)i * t.na + a) * t.nr + r], '\n');
    }
    fit_table_free(&t);
}

void fit_export_ssdd(const fit_face *f, fit_from from, const char *name, const char *date, fit_buf *out)
{
    fit_buf_printf(out, "VERSION 0.2\nSOFTWARE goniolab\nDATE %s\n", date);
    char model[96];
    fit_buf_printf(out, "# the rough face alone, light arriving from the %s side; %s\n",
                   from == FIT_FROM_AIR ? "air" : "glass", fit_face_model(f, model, sizeof model));
    block(f, from, FIT_BRDF, name, date, out);
    block(f, from, FIT_BTDF, name, date, out);
}
