/* cmd_export.c - `gonio export ID --db FILE [--out DIR] [--force]`: a
 * stored scan's files straight from goniod's database, without the daemon
 * (opened read-only: beside a running goniod, or none): its points CSV,
 * and of its latest fit the JSON, the curves CSV and the BSDF files. */
#define _XOPEN_SOURCE 700
#include <errno.h>
#include <jansson.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "commands.h"
#include "store.h"

static const char usage[] =
    "usage: gonio export ID --db FILE [--out DIR] [--force]\n"
    "  writes scanID-points.csv and, of the scan's latest fit, scanID-fit.json, scanID-curves.csv and its BSDF\n"
    "  files (the names the HTTP API gives them) into DIR (default: the current directory), reading FILE (goniod's\n"
    "  [daemon] database) without changing it; an existing file is left as it is unless --force\n";

typedef struct {
    const char *dir;
    int force, written;
    char err[CLI_ERRLEN];
} out_dir;

/* A name from the database written into the output directory: a plain
 * file name only (no directory, not hidden), whatever the file holds. */
static int plain_name(const char *name)
{
    return name && *name && *name != '.' && !strchr(name, '/') && strlen(name) < 256;
}

/* name into o->dir, whole or not at all (a temporary file renamed). */
static int write_file(void *ctx, const char *name, const char *content, size_t len)
{
    out_dir *o = ctx;
    if (!plain_name(name)) {
        snprintf(o->err, sizeof o->err, "the database names a file '%.100s', not a plain file name: not written",
                 name ? name : "");
        return -1;
    }
    char path[1100], tmp[1120];
    snprintf(path, sizeof path, "%s/%s", o->dir, name);
    if (!o->force && access(path, F_OK) == 0) {
        snprintf(o->err, sizeof o->err, "%s exists (--force writes over it)", path);
        return -1;
    }
    snprintf(tmp, sizeof tmp, "%s.XXXXXX", path);
    int fd = mkstemp(tmp);
    mode_t mask = umask(0);
    umask(mask);
    if (fd >= 0 && fchmod(fd, 0666 & ~mask)) { /* mkstemp's 0600 is for secrets; these are a lab's files */
        close(fd);
        unlink(tmp);
        fd = -1;
    }
    FILE *f = fd >= 0 ? fdopen(fd, "w") : NULL;
    if (!f) {
        snprintf(o->err, sizeof o->err, "cannot write %s: %s", path, strerror(errno));
        if (fd >= 0)
            close(fd), unlink(tmp);
        return -1;
    }
    int bad = fwrite(content, 1, len, f) != len;
    bad |= fclose(f) != 0;
    if (bad || rename(tmp, path)) {
        snprintf(o->err, sizeof o->err, "cannot write %s: %s", path, strerror(errno));
        unlink(tmp);
        return -1;
    }
    printf("%s\n", path);
    o->written++;
    return 0;
}

/* The fit's JSON, scanID-fit.json. 0, 1 (no fit), -1 (o->err). */
static int write_fit(gd_store *s, long id, out_dir *o)
{
    json_t *fit;
    int rc = gd_store_fit_json(s, id, &fit, o->err, sizeof o->err);
    if (rc)
        return rc;
    char *text = json_dumps(fit, JSON_INDENT(2));
    json_decref(fit);
    if (!text) {
        snprintf(o->err, sizeof o->err, "out of memory");
        return -1;
    }
    char name[64];
    snprintf(name, sizeof name, "scan%ld-fit.json", id);
    rc = write_file(o, name, text, strlen(text));
    free(text);
    return rc;
}

/* One CSV of the store (points or curves) as scanID-WHAT.csv: 0, 1 (none), -1. */
static int write_csv(gd_store *s, long id, const char *what,
                     int (*get)(gd_store *, long, char **, size_t *, char *, size_t), out_dir *o)
{
    char *csv, name[64];
    size_t len;
    int rc = get(s, id, &csv, &len, o->err, sizeof o->err);
    if (rc)
        return rc;
    snprintf(name, sizeof name, "scan%ld-%s.csv", id, what);
    rc = write_file(o, name, csv, len);
    free(csv);
    return rc;
}

static int export_scan(gd_store *s, long id, out_dir *o, const char *db)
{
    int rc = write_csv(s, id, "points", gd_store_points_csv, o);
    if (rc == 1) {
        fprintf(stderr, "gonio export: no scan %ld in %s\n", id, db);
        return 2;
    }
    if (rc)
        return 1;
    if ((rc = write_fit(s, id, o)) == 1) {
        fprintf(stderr, "gonio export: scan %ld has no fit: its points only\n", id);
        return 0;
    }
    if (rc || write_csv(s, id, "curves", gd_store_curves_csv, o) < 0 ||
        gd_store_exports_each(s, id, write_file, o, o->err, sizeof o->err))
        return 1;
    return 0;
}

int cmd_export(int argc, char **argv)
{
    const char *db = NULL, *id_text = NULL;
    out_dir o = {.dir = "."};
    for (int i = 0; i < argc; i++) {
        if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
            fputs(usage, stdout);
            return 0;
        }
        if ((!strcmp(argv[i], "--db") || !strcmp(argv[i], "--out")) && i + 1 < argc)
            *(argv[i][2] == 'd' ? &db : &o.dir) = argv[i + 1], i++;
        else if (!strcmp(argv[i], "--force"))
            o.force = 1;
        else if (argv[i][0] != '-' && !id_text)
            id_text = argv[i];
        else {
            fprintf(stderr, "gonio export: bad argument '%s'\n%s", argv[i], usage);
            return 2;
        }
    }
    char *end;
    errno = 0;
    long id = id_text ? strtol(id_text, &end, 10) : 0;
    if (!id_text || !db || errno || *end || id <= 0) {
        fprintf(stderr, "gonio export: %s\n%s",
                !id_text ? "the scan's ID is missing" : !db ? "--db FILE is missing" : "ID must be a scan number above 0",
                usage);
        return 2;
    }
    gd_store *s;
    char err[CLI_ERRLEN];
    if (gd_store_open_readonly(&s, db, err, sizeof err)) {
        fprintf(stderr, "gonio export: %s\n", err);
        return 2;
    }
    int rc = export_scan(s, id, &o, db);
    gd_store_close(s);
    if (rc == 1)
        fprintf(stderr, "gonio export: %s (%d files written)\n", o.err, o.written);
    return rc;
}
