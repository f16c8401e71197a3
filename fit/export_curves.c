/* export_curves.c - measured and fitted curves side by side as CSV. */
#include <math.h>

#include "export.h"

#define DEG (M_PI / 180.0)

void fit_export_curves(const fit_obs *obs, size_t n, const fit_result *res, fit_buf *out)
{
    fit_buf_printf(out, "side,theta_i,theta_s,measured,simulated,std\n");
    for (size_t i = 0; i < n && res->sim; i++) {
        const fit_obs *o = &obs[i];
        fit_buf_printf(out, "%c,%.10g,%.10g,%.9g,%.9g,", o->p.side == SIM_SIDE_T ? 'T' : 'R', o->p.theta_i / DEG,
                       o->p.theta_s / DEG, o->value, res->sim[i]);
        if (o->std > 0)
            fit_buf_printf(out, "%.6g", o->std);
        fit_buf_printf(out, "\n");
    }
}
