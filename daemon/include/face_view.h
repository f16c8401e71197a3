/* face_view.h - the fitted face for the page: density, TIS and in-plane
 * BSDF of a scan's latest fit, as JSON (GET /api/v1/scans/{id}/face). */
#ifndef GD_FACE_VIEW_H
#define GD_FACE_VIEW_H

#include <jansson.h>

#include "config.h"
#include "store.h"

/* The face of scan id's latest fit on the scan's plate: {scan, fit, ndf,
 * n, density {tilt_deg[], D[] (1/sr), nodes [{tilt_deg, logmul, D}]},
 * tis {theta_i[], air-glass {brdf[], btdf[]}, glass-air {...}},
 * inplane {theta_deg[] (-90..90, signed as x = sin theta, the incident
 * light at +theta_i), curves {air-glass: [{theta_i, air[], glass[]}],
 * glass-air: [...]}}}: the BSDF (1/sr) toward the air and the glass side.
 * 0 with *out; 1 no such scan, no fit of it, or a latest fit without a
 * density (the message says which); -1 a database error, a stored
 * request or density that does not read, or out of memory. */
int gd_face_json(gd_store *s, const gd_config *c, long id, json_t **out, char *err, size_t errlen);

#endif
