/* export_zemax.c - the rough face as a Zemax OpticStudio tabular BSDF file
 * (the Radiant Imaging BSDF data interchange format): PlaneSymmetrical,
 * Monochrome, one block per incidence with its TIS line, rows per azimuth
 * and columns per radial angle, both about the specular direction, the
 * radial angle out to 180 deg so that the table holds the whole hemisphere
 * its TIS line integrates. Zemax's AngleOfIncidence is the specular
 * (reflected or refracted) angle, so a BTDF lists the refracted angles,
 * and light from the glass beyond the critical angle, which has no
 * refracted direction, is left out. The format knows only "Source
 * Measured"; a comment says the data are a fitted model. */
#include <math.h>

#include "export.h"

#define DEG (M_PI / 180.0)

static void list(fit_buf *out, const char *key, const double *v, int n)
{
    fit_buf_printf(out, "%s %d\n", key, n);
    for (int k = 0; k < n; k++)
        fit_buf_printf(out, "%s%.12g", k ? "\t" : "", v[k] / DEG);
    fit_buf_printf(out, "\n");
}

void fit_export_zemax(const fit_face *f, fit_from from, fit_scatter type, const char *date, fit_buf *out)
{
    double inc[FIT_GRID_MAX], spec[FIT_GRID_MAX];
    int ng = fit_grid_incidence(f, from, inc), ni = 0;
    for (int i = 0; i < ng; i++) {
        double off = fit_specular_offset(f, from, type, inc[i]);
        if (inc[i] + off < 0.5 * M_PI - 1e-9) {
            inc[ni] = inc[i];
            spec[ni++] = inc[i] + off;
        }
    }
    fit_table t;
    if (fit_table_build(f, from, type, inc, ni, M_PI, &t)) {
        out->oom = 1;
        return;
    }
    fit_buf_printf(out, "# goniolab %s: the fitted rough face alone, light from the %s side (%s)\n",
                   date, from == FIT_FROM_AIR ? "air" : "glass", type == FIT_BRDF ? "reflection" : "transmission");
    char model[96];
    fit_buf_printf(out, "# generated from the fitted microfacet model (%s), not measured directly\n",
                   fit_face_model(f, model, sizeof model));
    fit_buf_printf(out, "Source Measured\nSymmetry PlaneSymmetrical\nSpectralContent Monochrome\nScatterType %s\n",
                   type == FIT_BRDF ? "BRDF" : "BTDF");
    fit_buf_printf(out, "SampleRotation 1\n0\n");
    list(out, "AngleOfIncidence", spec, ni);
    list(out, "ScatterAzimuth", t.az, t.na);
    list(out, "ScatterRadial", t.rad, t.nr);
    fit_buf_printf(out, "\nMonochrome\nDataBegin\n");
    for (int i = 0; i < ni; i++) {
        fit_buf_printf(out, "TIS %.9g\n", fit_face_tis(f, from, type, inc[i]));
        for (int a = 0; a < t.na; a++)
            for (int r = 0; r < t.nr; r++)
                fit_buf_value(out, t.v[((size_t)i * t.na + a) * t.nr + r], r + 1 < t.nr ? '\t' : '\n');
    }
    fit_buf_printf(out, "DataEnd\n");
    fit_table_free(&t);
}
