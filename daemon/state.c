/* state.c - the states' names (see state.h). The names are the database's
 * text and the API's: changing one breaks every stored scan and client. */
#include "state.h"

#include <string.h>

static const char *const scan_names[] = {
    [GD_SCAN_IDLE] = "idle",
    [GD_SCAN_HOMING] = "homing",
    [GD_SCAN_REFERENCE] = "reference",
    [GD_SCAN_MEASURING] = "measuring",
    [GD_SCAN_PAUSED] = "paused",
    [GD_SCAN_FITTING] = "fitting",
    [GD_SCAN_DONE] = "done",
    [GD_SCAN_ABORTED] = "aborted",
    [GD_SCAN_FAILED] = "failed",
    [GD_SCAN_INTERRUPTED] = "interrupted",
};
_Static_assert(sizeof scan_names / sizeof scan_names[0] == GD_SCAN_STATES, "a scan state without a name");

static const char *const fit_names[] = {
    [GD_FIT_NONE] = "none",
    [GD_FIT_QUEUED] = "queued",
    [GD_FIT_RUNNING] = "running",
    [GD_FIT_DONE] = "done",
    [GD_FIT_FAILED] = "failed",
    [GD_FIT_CANCELLED] = "cancelled",
};
_Static_assert(sizeof fit_names / sizeof fit_names[0] == GD_FIT_STATES, "a fit state without a name");

/* An int that is no state (a bug, or memory overwritten) still prints. */
static const char *name_in(const char *const *names, int n, int i)
{
    return i >= 0 && i < n && names[i] ? names[i] : "invalid";
}

static int index_of(const char *const *names, int n, const char *name)
{
    for (int i = 0; name && i < n; i++)
        if (names[i] && !strcmp(names[i], name))
            return i;
    return -1;
}

const char *gd_scan_state_name(gd_scan_state s)
{
    return name_in(scan_names, GD_SCAN_STATES, (int)s);
}

int gd_scan_state_parse(const char *name, gd_scan_state *s)
{
    int i = index_of(scan_names, GD_SCAN_STATES, name);
    if (i < 0)
        return -1;
    *s = (gd_scan_state)i;
    return 0;
}

const char *gd_fit_state_name(gd_fit_state s)
{
    return name_in(fit_names, GD_FIT_STATES, (int)s);
}

int gd_fit_state_parse(const char *name, gd_fit_state *s)
{
    int i = index_of(fit_names, GD_FIT_STATES, name);
    if (i < 0)
        return -1;
    *s = (gd_fit_state)i;
    return 0;
}

/* No default in these: a new state does not build until it is placed. */
int gd_scan_state_live(gd_scan_state s)
{
    switch (s) {
    case GD_SCAN_HOMING:
    case GD_SCAN_REFERENCE:
    case GD_SCAN_MEASURING:
    case GD_SCAN_PAUSED:
        return 1;
    case GD_SCAN_IDLE:
    case GD_SCAN_FITTING:
    case GD_SCAN_DONE:
    case GD_SCAN_ABORTED:
    case GD_SCAN_FAILED:
    case GD_SCAN_INTERRUPTED:
        return 0;
    }
    return 0;
}

int gd_scan_state_finished(gd_scan_state s)
{
    switch (s) {
    case GD_SCAN_DONE:
    case GD_SCAN_ABORTED:
    case GD_SCAN_FAILED:
    case GD_SCAN_INTERRUPTED:
        return 1;
    case GD_SCAN_IDLE:
    case GD_SCAN_HOMING:
    case GD_SCAN_REFERENCE:
    case GD_SCAN_MEASURING:
    case GD_SCAN_PAUSED:
    case GD_SCAN_FITTING:
        return 0;
    }
    return 0;
}

int gd_scan_state_resumable(gd_scan_state s)
{
    switch (s) {
    case GD_SCAN_INTERRUPTED:
    case GD_SCAN_FAILED:
        return 1;
    case GD_SCAN_IDLE:
    case GD_SCAN_HOMING:
    case GD_SCAN_REFERENCE:
    case GD_SCAN_MEASURING:
    case GD_SCAN_PAUSED:
    case GD_SCAN_FITTING:
    case GD_SCAN_DONE:
    case GD_SCAN_ABORTED:
        return 0;
    }
    return 0;
}
