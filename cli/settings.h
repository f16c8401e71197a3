/* settings.h - scene settings from an INI file and command-line options.
 *
 * One table names every setting, its INI section and its default; the file
 * sets values (remembering file:line for messages), options override them,
 * and scene_build turns the strings into a checked scene, plan and engine
 * options, naming the setting and where it came from on any error. */
#ifndef CLI_SETTINGS_H
#define CLI_SETTINGS_H

#include <stddef.h>

#include "sim.h"

#define SET_MAX 32

typedef struct {
    char *value[SET_MAX];
    char origin[SET_MAX][160]; /* "--n" or "scene.ini:12" */
} settings;

typedef struct {
    sim_scene scene;
    sim_opts opts;
    sim_point *pts;
    size_t n;
    int scattering_auto; /* scattering = auto (gonio fit's choice; scene.scattering is then single) */
} scene_setup;

void settings_init(settings *st);
void settings_free(settings *st);

/* Index of the setting named key, or -1. */
int settings_find(const char *key);

/* Set key to value, recording where it came from. 0, or -1 unknown key,
 * -2 out of memory. */
int settings_set(settings *st, const char *key, const char *value, const char *origin);

/* Load an INI scene file. 0, or -1 with "file:line: message". */
int settings_load(settings *st, const char *path, char *err, size_t errlen);

/* Build scene, options and plan (incidences x sides x angles). 0 or -1. */
int scene_build(const settings *st, scene_setup *out, char *err, size_t errlen);
void scene_setup_free(scene_setup *s);

/* Parse a comma list of numbers (degrees) into at most max values. */
int parse_list(const char *s, double *v, int max, char *err, size_t errlen);

/* Parse a number, the whole string. 0 or -1. */
int parse_double(const char *s, double *out);

#endif
