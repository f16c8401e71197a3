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

/* name into o->dir, whole or not at all: a temporary file, synced, then
 * renamed over the name (--force) or linked to it, which fails on a file
 * that is there, even one made meanwhile. */
static int write_file(void *ctx, const char *name, const char *content, size_t len)
{
    out_dir *o = ctx;
    if (!plain_name(name)) {
        snprintf(o->err, sizeof o->err, "the database names a file '%.100s', not a plain file name: not written",
                 name ? name : "");
        return -1;
    }
    char path[1100], tmp[1120];
    if ((size_t)snprintf(path, sizeof path, "%s/%s", o->dir, name) >= sizeof path) {
        snprintf(o->err, sizeof o->err, "the output path for %s is longer than %zu characters", name, sizeof path - 1);
        return -1;
    }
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
    bad |= fflush(f) != 0 || fsync(fileno(f)) != 0;
    bad |= fclose(f) != 0;
    if (!bad && !o->force && link(tmp, path)) {
        snprintf(o->err, sizeof o->err, errno == EEXIST ? "%s exists (--force writes over it)" : "cannot write %s: %s",
                 path, strerror(errno));
        unlink(tmp);
        return -1;
    }
    if (bad || (o->force ? rename(tmp, path) : unlink(tmp))) {
        snprintf(o->err, sizeof o->err, "cannot write %s: %s", path, strerror(errno));
        unlink(tmp);
        return -1;
    }
    printf("%s\n", path);
    o->written++;
    return 0;
}

/* The latest fit's JSON, scanID-fit.json; its id into *fit, and whether
 * it has a result (a fit refused its input: none, and no curves or
 * files). 0, 1 (no fit), -1 (o->err). */
static int write_fit(gd_store *s, long id, out_dir *o, long *fit_id, int *has_result)
{
    json_t *fit;
    int rc = gd_store_fit_json(s, id, &fit, o->err, sizeof o->err);
    if (rc)
        return rc;
    *fit_id = (long)json_integer_value(json_object_get(fit, "id"));
    *has_result = json_is_object(json_object_get(fit, "result"));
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

/* csv as scanID-WHAT.csv: 0, or -1 (o->err). */
static int write_csv(const char *csv, size_t len, long id, const char *what, out_dir *o)
{
    char name[64];
    snprintf(name, sizeof name, "scan%ld-%s.csv", id, what);
    return write_file(o, name, csv, len);
}

/* Exit status: 0, 1 a file not written (o->err), 2 the database could not
 * be read as asked (the message printed). One read transaction: a goniod
 * storing a refit meanwhile does not mix two fits' files. */
static int export_scan(gd_store *s, long id, out_dir *o, const char *db)
{
    char *csv = NULL;
    size_t len;
    long fit = 0;
    int has_result = 0, rc = gd_store_query(s, "BEGIN", NULL, NULL, o->err, sizeof o->err);
    if (rc == 0)
        rc = gd_store_points_csv(s, id, &csv, &len, o->err, sizeof o->err);
    if (rc == 1)
        fprintf(stderr, "gonio export: no scan %ld in %s\n", id, db);
    else if (rc)
        fprintf(stderr, "gonio export: %s: %s\n", db, o->err);
    if (rc)
        return 2;
    rc = write_csv(csv, len, id, "points", o);
    free(csv);
    if (rc)
        return 1;
    if ((rc = write_fit(s, id, o, &fit, &has_result)) == 1) {
        fprintf(stderr, "gonio export: scan %ld has no fit: its points only\n", id);
        return 0;
    }
    if (rc)
        return 1;
    if (!has_result) {
        fprintf(stderr, "gonio export: scan %ld's latest fit has no result (see its message): no curves or BSDF files\n",
                id);
        return 0;
    }
    if ((rc = gd_store_curves_csv(s, id, fit, &csv, &len, o->err, sizeof o->err)) == 0) {
        rc = write_csv(csv, len, id, "curves", o);
        free(csv);
        if (rc)
            return 1;
    } else if (rc < 0) {
        fprintf(stderr, "gonio export: %s: %s\n", db, o->err);
        return 2;
    }
    return gd_store_exports_each(s, id, fit, write_file, o, o->err, sizeof o->err) ? 1 : 0;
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
    if (!id_text || !db || errno || *end || id <= 0 || !*o.dir) {
        fprintf(stderr, "gonio export: %s\n%s",
                !id_text ? "the scan's ID is missing"
                : !db    ? "--db FILE is missing"
                : !*o.dir ? "--out needs a directory"
                          : "ID must be a scan number above 0",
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
