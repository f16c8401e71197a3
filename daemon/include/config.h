/* config.h - goniod's configuration: one INI file (inih) with the daemon,
 * HTTP, geometry and scan-default sections and one section per instrument
 * part naming its driver (mock or real) and the driver's own settings.
 *
 * Loading checks everything before any hardware is touched: unknown
 * sections and keys, missing values and numbers out of range are reported
 * as "file:line: message"; the drivers' settings are checked by opening
 * each driver in check-only mode, and keys no driver reads are unknown. */
#ifndef GD_CONFIG_H
#define GD_CONFIG_H

#include "drv.h"

#define GD_PATH 512
#define GD_ERRLEN 512

/* One instrument part: [stage.sample], [stage.detector], [detector], [io]. */
typedef struct {
    const char *name;    /* the section name */
    char driver[16];     /* mock, modbus, usbtmc, gpiod */
    char origin[GD_PATH + 16]; /* where driver = was set */
    drv_kv kv;           /* every other key, with its file:line */
} gd_part;

typedef struct {
    /* scan defaults a request may override */
    double incidence[16];
    int n_incidence;
    double from_deg, to_deg;      /* detector range on each side (signed ts) */
    double near_step_deg, far_step_deg, near_width_deg; /* fine near the specular directions */
    int averaging;
    int reference_averaging;      /* for dark and reference: every point is divided by them */
    double wavelength_nm;
    /* what a point costs, for the adaptive grid's choice and its time cap
     * (adaptive.h): the stages' top speeds, a move's fixed overhead, one
     * averaged reading's time (a point takes averaging of them) */
    double arm_speed_deg_s, sample_speed_deg_s, move_s, reading_s;
} gd_scan_defaults;

typedef struct {
    char path[GD_PATH];           /* the file, or "(built-in mock lab)" */
    /* [daemon] */
    char database[GD_PATH];
    int log_level;                /* 0 error, 1 warning, 2 info, 3 debug */
    char fit_model[16];           /* auto, off, or a family of sim/family.h's table */
    char fit_hybrid[8];           /* auto, off, 2, 4, 8 */
    int fit_engine_check;         /* 1: each fit also estimates the engine's error on it (fit_opts.check_engine) */
    /* [http] */
    char http_address[64];
    int http_port;
    char token_file[GD_PATH];
    int read_requires_token;
    char http_allowed_hosts[512]; /* more Host names tokenless reads may name (comma list) */
    int http_max_connections;     /* open connections in all */
    int http_per_address;         /* open connections from one client address */
    int http_request_timeout_s;   /* to receive a whole request (headers and body) */
    /* [geometry] */
    double detector_radius_mm, detector_distance_mm, divergence_deg;
    double blind_zone_deg;        /* half-width of the blind zone around |a| = 180 */
    double reference_sample_deg;  /* sample stage angle that clears the beam for the reference */
    /* [scan] */
    gd_scan_defaults scan;
    /* the instrument */
    gd_part stage_sample, stage_detector, detector, io;
    /* storage of the strings the kv borrow */
    char **pool;
    int n_pool;
} gd_config;

/* Load and check path (text == NULL) or the given text (named path in
 * messages). 0, or -1 with "file:line: message" in err. On success free
 * with gd_config_free; on failure nothing is left to free. It fails on: a
 * path that is a directory or cannot be opened ("file: <errno text>"); a
 * line that is no key = value or [section] or is too long, a UTF-16 file,
 * a byte-order mark inside; an unknown section or key, a key set twice, a
 * value missing, too long, out of range or not of its kind (number,
 * integer, 0/1/yes/no, angle list, host list, IPv4 or IPv6 address), more
 * than DRV_KV_MAX keys in a part's section, out of memory; then from_deg
 * not below to_deg, an unknown fit_model (the message lists the family
 * table's names) or fit_hybrid, a part without a driver or with one not
 * of its kind, a driver refusing its settings (its message, the file
 * named), or a key no driver reads. */
int gd_config_load(gd_config *c, const char *path, const char *text, char *err, size_t errlen);

/* Frees what the config's parts borrow (safe twice). Never fails. */
void gd_config_free(gd_config *c);

/* fit_model and fit_hybrid values the config (and a refit request) takes:
 * auto, off or a family's name from sim/family.h's table; auto, off, 2, 4,
 * 8. 1 or 0. Never fail. */
int gd_config_fit_model_ok(const char *model);
int gd_config_fit_hybrid_ok(const char *hybrid);

/* The fit_model values in words, for messages ("auto, off or a family:
 * gauss, cauchy, ..." from the table) into buf; returns buf. Never fails
 * (a buffer too small cuts the list). */
const char *gd_config_fit_models(char *buf, size_t len);

/* The built-in mock lab (daemon/mocklab.ini, compiled in). */
extern const char gd_mocklab_ini[];

#endif
